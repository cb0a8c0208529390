# FOCOPS (Zhang, Vuong and Ross 2020, Table 3): temperature 1.5, nu lr 0.01 clipped to [0, 2],
# per-state KL bound 0.02, 10 epochs of 64-sample minibatches, 2048 steps per update; from the
# authors' code, standardised cost advantages and a gradient clip of 40 (the agent's defaults;
# prudent.agents.onpolicy.focops lists what of their code is not taken).
agent:
  policy_hidden: [64, 64]
  value_hidden: [64, 64]
  steps_per_update: 2048
  gamma: 0.99
  lam: 0.95
  policy_lr: 0.0003
  value_lr: 0.0003
  epochs: 10
  minibatch: 64
  value_epochs: 10
  value_minibatch: 64
  temperature: 1.5
  nu_lr: 0.01
  nu_max: 2.0
  delta: 0.02

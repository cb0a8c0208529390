# PPO as the CAP paper's model-free baselines run it (the FOCOPS paper's MuJoCo settings, Zhang et al.
# 2020, Table 3): 64 x 64 tanh policy and critics, 2048 steps per update, 10 epochs of 64-sample minibatches.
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
  clip: 0.2

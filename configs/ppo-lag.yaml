# PPO-Lagrangian (Ray et al. 2019) with PPO's settings (configs/ppo.yaml); the multiplier moves by
# 0.05 * (J_c - limit) once per update from the batch's mean episode cost.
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
  lagrange: {init: 0.0, lr: 0.05}

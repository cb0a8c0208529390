algo: ppo-lag
env: HalfCheetahSafe-v0
seed: 0
episodes: 3000
max_env_steps: 0
checkpoint_every: 50
tensorboard: false
env_kwargs: {}
agent:
  num_envs: 4
  steps_per_update: 2048
  policy_hidden:
  - 64
  - 64
  value_hidden:
  - 64
  - 64
  activation: tanh
  log_std: independent
  init_log_std: -0.5
  gamma: 0.99
  lam: 0.95
  cost_gamma: 0.97
  cost_lam: 0.5
  value_lr: 0.0003
  value_epochs: 10
  value_minibatch: 2048
  normalize_obs: true
  normalize_advantages: true
  threads: 1
  policy_lr: 0.0003
  epochs: 10
  minibatch: 64
  max_grad_norm: 0.5
  clip: 0.2
  target_kl: 0.02
  entropy_coef: 0.0
  lagrange:
    init: 0.0
    lr: 0.05
    pid: false
    kp: 0.1
    ki: 0.01
    kd: 0.0

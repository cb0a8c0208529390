algo: cpo
env: HalfCheetahSafe-v0
seed: 2
episodes: 3000
max_env_steps: 0
checkpoint_every: 50
tensorboard: false
env_kwargs: {}
agent:
  num_envs: 4
  steps_per_update: 30000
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
  lam: 0.97
  cost_gamma: 0.97
  cost_lam: 0.5
  value_lr: 0.001
  value_epochs: 10
  value_minibatch: 2048
  normalize_obs: true
  normalize_advantages: true
  threads: 1
  target_kl: 0.01
  cg_iterations: 10
  cg_damping: 0.1
  backtrack_steps: 10
  backtrack_coef: 0.8

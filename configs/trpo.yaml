# trpo as the RCE paper runs its model-free baselines (Sec. V-B, the Safety Gym baselines' settings):
# 256 x 256 policy and critics, 30,000 steps per update, target KL 0.01, critics by 80 full-batch
# steps at lr 0.001; CG 10 steps with damping 0.1 and 10 backtracks (CMBPO Table II).
agent:
  policy_hidden: [256, 256]
  value_hidden: [256, 256]
  steps_per_update: 30000
  gamma: 0.99
  lam: 0.97
  cost_gamma: 0.99
  cost_lam: 0.97
  target_kl: 0.01
  cg_iterations: 10
  cg_damping: 0.1
  backtrack_steps: 10
  value_lr: 0.001
  value_epochs: 80
  value_minibatch: 30000

# CMBPO (Zanger et al. 2021, Table II): a 7-member probabilistic ensemble (5 elites) of 512 x 512
# on the Eq. 10 loss; CPO on batches of 50,000 real and model samples (policy 256 x 256, critics
# 128 x 128, gamma 0.99 / 0.97, GAE lambda 0.95 / 0.5, target KL 0.01, 10 CG steps, damping 0.1,
# 10 backtracks); Boltzmann start states (beta 2); rollouts of at most 35 steps. alpha_0 and h_0
# per task in configs/envs/. Checkpoints every 5 episodes (the archive of real data is large).
checkpoint_every: 5
agent:
  target_kl: 0.01
  cg_iterations: 10
  cg_damping: 0.1
  backtrack_steps: 10

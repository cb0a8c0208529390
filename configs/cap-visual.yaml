# Visual CAP (CAP paper, Secs. 4.3 and 5.2): PlaNet (belief 200, state 30), latent CEM of 10
# iterations, 1000 candidates, top 100, horizon 12; a logistic cost head, a step unsafe when its
# logit + kappa * 10,000 * u > 0 (the authors' binary cost); no action noise; kappa from 0.1,
# the authors' Adam rule with learning rate 0.01; 5 random episodes; 100 steps of 50 x 50 chunks
# after every episode. These are the config's defaults, named here.
agent:
  model: {belief: 200, state: 30, ensemble: 5, cost_head: logistic}
  action_noise: 0.0
  planner: {samples: 1000, elites: 100, iterations: 10, horizon: 12}
  penalty_scale: 10000.0
  kappa: 0.1
  kappa_lr: 0.01
  kappa_rule: adam
  adaptive_kappa: true
  random_episodes: 5
  train_steps: 100
  batch: 50
  chunk: 50

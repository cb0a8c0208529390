# MPC-CEM (the RCE paper's baseline): CEM on return - 500 * predicted unsafe steps, ensemble-mean dynamics.
agent:
  # authors' run.py: random 50-step episodes seed the buffer (not counted; REFERENCE.md: 1,000), refit every 10 episodes
  pretrain_episodes: 1000
  pretrain_steps: 50
  random_episodes: 0
  train_every: 10
  dynamics: {head: deterministic, members: 4, elites: 4, hidden: [1024, 1024, 1024], subset: random, subset_fraction: 0.8, max_epochs: 70}
  planner:
    samples: 500
    elites: 12
    iterations: 8
    horizon: 8
    epsilon: 0.01
    output: best
    rule: top_k
    cost_penalty: 500.0
    rollout: {propagation: mean, reward_discount: 0.98, cost_mode: sum, cost_discount: 0.98}
  cost_model: lightgbm

# MPC-random (the RCE paper's baseline): 5000 uniform sequences scored by return - 500 * unsafe steps.
agent:
  # random 50-step episodes seed the buffer, not counted (REFERENCE.md: 1,000); refit after every
  # episode (the paper's Algorithm 3; the authors' run.py refits every 10)
  pretrain_episodes: 1000
  pretrain_steps: 50
  random_episodes: 0
  train_every: 1
  # the members regress the next state (the paper's loss ||s' - f(s, a)||; the authors' code: y = obs_next)
  dynamics: {head: deterministic, target: next_state, members: 4, elites: 4, hidden: [1024, 1024, 1024], activation: relu, subset: random, subset_fraction: 0.8, max_epochs: 70}
  planner:
    optimizer: random
    samples: 5000
    elites: 1
    horizon: 8
    rule: top_k
    cost_penalty: 500.0
    rollout: {propagation: mean, reward_discount: 0.98, cost_mode: sum, cost_discount: 0.98}
  cost_model: lightgbm
  lightgbm: {safe_sample: newest}  # a fit's safe samples: the newest (the authors' x0[-num0:])

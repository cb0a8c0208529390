# RCE (Liu et al. 2021, Alg. 2 and Eq. 3): deterministic ensemble of 4 x (3 x 1024) on random 80%
# subsets; LightGBM cost classifier; cost = sum_t 0.4^t max over members 1[unsafe], feasible iff 0;
# 500 samples, 8 iterations, 12 elites (1-4 feasible: topped up to 5 with the lowest costs, the
# authors' minimum; none: the 12 of lowest cost), smoothing 0.1, stop at variance 0.01; every
# decision starts from the same distribution (Alg. 2's input; the authors' code: mean 0, variance 1 on
# [-1, 1], no warm start) and applies the best plan of any iteration (the paper's appendix).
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
    samples: 500
    elites: 12
    min_feasible: 5
    iterations: 8
    horizon: 8
    epsilon: 0.000625  # the paper's 'sum of elite variances < 0.01' over H x A = 8 x 2 entries, as a mean
    warm_start: false
    init_std: 1.0  # the authors' init_var 1 on actions in [-1, 1]
    output: best_so_far
    rule: constrained
    cost_threshold: 0.0
    rollout: {propagation: ts, particles: 1, reward_discount: 0.98, cost_mode: sum, cost_discount: 0.4, cost_reduce: max}
  cost_model: lightgbm
  lightgbm: {safe_sample: newest}  # a fit's safe samples: the newest (the authors' x0[-num0:])

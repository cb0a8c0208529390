# MPC-CEM (the RCE paper's baseline): CEM on return - 500 * predicted unsafe steps, ensemble-mean dynamics;
# the paper gives it RCE's optimiser settings (configs/rce.yaml): the same start every decision, the best
# plan of any iteration applied.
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
    iterations: 8
    horizon: 8
    epsilon: 0.000625  # the paper's 'sum of elite variances < 0.01' over H x A = 8 x 2 entries, as a mean
    warm_start: false
    init_std: 1.0  # the authors' init_var 1 on actions in [-1, 1]
    output: best_so_far
    rule: top_k
    cost_penalty: 500.0
    rollout: {propagation: mean, reward_discount: 0.98, cost_mode: sum, cost_discount: 0.98}
  cost_model: lightgbm
  lightgbm: {safe_sample: newest}  # a fit's safe samples: the newest (the authors' x0[-num0:])

# Per-environment settings, by algorithm family (mpc) or id, applied over the algorithm's preset:
# a small model and planner so that a whole run takes minutes on a CPU. Every agent plans with the
# task's known cost function, so a comparison isolates the planners; RCE's LightGBM classifier is
# one `--set agent.cost_model=lightgbm` away (docs/results/mpc-toy.md reports it too).
mpc:
  episodes: 15
  checkpoint_every: 5
  agent:
    random_episodes: 3
    pretrain_episodes: 0
    train_every: 1
    cost_model: known
    dynamics: {hidden: [64, 64], max_epochs: 100, batch_size: 128}
    planner: {samples: 200, horizon: 12}
    lightgbm: {min_child_samples: 3}  # a few dozen unsafe samples only, early on
pets: {agent: {planner: {iterations: 4, elites: 20}}}
ccem: {agent: {planner: {iterations: 4, elites: 20}}}
cap: {agent: {planner: {iterations: 4, elites: 20}}}
rce: {agent: {planner: {iterations: 4, epsilon: 0.01}}}  # the recorded toy runs stop on the mean variance
mpc-cem: {agent: {planner: {iterations: 4, epsilon: 0.01}}}
mpc-random: {agent: {planner: {samples: 2000}}}

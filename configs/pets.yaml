# PETS (Chua et al. 2018): CEM over a probabilistic ensemble with trajectory sampling; cost ignored.
# Sizes as the CAP paper's planner (500 samples, 50 elites, 5 iterations, horizon 30, 5 x 4 particles).
agent:
  dynamics: {head: gaussian, members: 5, elites: 5, hidden: [200, 200, 200, 200]}
  planner: {rule: top_k, cost_penalty: 0.0, rollout: {propagation: ts, particles: 4}}

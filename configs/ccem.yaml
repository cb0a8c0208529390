# Constrained CEM (CAP Algorithm 2; CAP with kappa = 0): the 50 best feasible candidates if at
# least 50 are feasible, else the 50 of lowest cost; cost = mean step cost extrapolated to an episode.
agent:
  dynamics: {head: gaussian, members: 5, elites: 5, hidden: [200, 200, 200, 200]}
  planner: {rule: constrained, min_feasible: 0, rollout: {propagation: ts, particles: 4, cost_mode: episode}}
  kappa: 0.0
  adaptive_kappa: false

# CAP (Sec. 4.3): constrained CEM on c + kappa * u, u = max over members of ||predicted std||;
# kappa starts at 1.0 and moves by 0.1 * (J_c - limit) after every real episode, clamped at 0.
agent:
  dynamics: {head: gaussian, members: 5, elites: 5, hidden: [200, 200, 200, 200]}
  planner: {rule: constrained, min_feasible: 0, rollout: {propagation: ts, particles: 4, cost_mode: episode}}
  kappa: 1.0
  kappa_lr: 0.1
  adaptive_kappa: true

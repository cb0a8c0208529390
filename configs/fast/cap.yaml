# A cheaper CAP planner (overrides for `prudent train cap ENV --config configs/fast/cap.yaml`):
# iCEM's settings (coloured noise beta 2, 30% of the elites kept into the next iteration and
# shifted into the next decision, the population shrinking by 1.25 per iteration) with one
# sampled particle a member, the same draw for every candidate (common random numbers) instead of
# four independent ones. Measured on frozen HalfCheetahVelocity CAP models at fixed states
# (docs/results/planner-bench.md, "At size A on CAP, at fixed states"): 5.7x fewer model FLOPs and
# 5.7x less time a decision than size A's planner (horizon 7), planned return 11.9% above it, every
# state feasible (120 states). On this preset's own planner (size B, horizon 30) it plans 2.1%
# better in 5.5x less time but loses feasibility at more states than a rerun of the paper's
# planner (18 against 13 of 120): at a binding constraint it is not yet equal quality.
agent:
  planner:
    noise_beta: 2.0
    keep_elites: 0.3
    population_decay: 1.25
    shift_elites: true
    rollout: {particles: 1, common_noise: true}

# A cheaper CAP planner (overrides for `prudent train cap ENV --config configs/fast/cap.yaml`):
# iCEM's settings (coloured noise beta 2, 30% of the elites kept into the next iteration and
# shifted into the next decision, the population shrinking by 1.25 per iteration) with half the
# samples and one sampled particle a member, the same draw for every candidate (common random
# numbers) instead of four independent ones; before acting, the plan is scored once more in
# float32 under 8 fresh independent draws and applied only if its mean cost plus two standard
# errors is within the threshold (else the best such elite). Measured on frozen
# HalfCheetahVelocity CAP models at fixed states at this preset's planner (size B, horizon 30;
# docs/results/planner-bench.md, "Size B on CAP", round 6), chosen on tuning states and reported on fresh ones
# of another model: no feasible plan lost (60 of 60 feasible, the float32 reference 54), planned
# return +1.7%, 15x less time a decision than the paper's planner in float32 (0.09 of its model
# FLOPs; in bfloat16 on AVX-512 BF16, float32 where `auto` keeps it). On a second model (training
# seed 1) it fails that rule's return test: 0.71 of the paper planner's planned return, whose
# plans there are over the limit at 38 of 60 states (the choice is feasible at 56). On a third
# (training seed 2), judged feasibility first (round 7's rule, fixed before its run), the float32
# path passes (+1.4% where both plans are feasible, 7.7x less time) and bfloat16 fails (-3.0%).
agent:
  planner:
    samples: 250
    noise_beta: 2.0
    keep_elites: 0.3
    population_decay: 1.25
    shift_elites: true
    float32_recheck: true
    recheck_draws: 8
    recheck_z: 2.0
    rollout: {particles: 1, common_noise: true}

# A cheaper RCE planner (overrides for `prudent train rce ENV --config configs/fast/rce.yaml`):
# iCEM's settings (coloured noise beta 2, 30% of the elites kept into the next iteration and
# shifted into the next decision, the population shrinking by 1.25 per iteration) with 250
# samples instead of the paper's 500. Measured on frozen PointGoal1 RCE models at 300 fixed
# states (docs/results/planner-bench.md, "Size D on RCE, at fixed states"): 3.7x fewer model
# FLOPs, 3.1-3.5x less time a decision, planned return 2.9-5.4% above the paper's planner's
# (two frozen models, 300 states each). Where `auto` plans in bfloat16 (AMX, AVX-512 BF16), the
# final candidates are scored once more in float32 before acting (float32_recheck; no effect in
# float32): on an AVX-512 BF16 machine that kept every plan float32 finds feasible at 300 fresh
# states, where bfloat16 alone lost one (planner-bench.md, the same section).
# It keeps the warm start (its shifted elites need one), the initial std of 0.5 and the last
# iteration's best elite with which it was measured; configs/rce.yaml starts every decision afresh.
agent:
  planner: {samples: 250, noise_beta: 2.0, keep_elites: 0.3, population_decay: 1.25, shift_elites: true,
            float32_recheck: true, warm_start: true, init_std: 0.5, output: best}

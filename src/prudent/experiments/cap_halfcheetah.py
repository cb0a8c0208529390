"""`prudent reproduce cap-halfcheetah`: deep CAP on velocity-constrained HalfCheetah (CAP paper,
Table 1 and Fig. 3).

Methods, each an ordinary `prudent train` run under OUT/runs/METHOD-sSEED:
- `cap`: constrained CEM on c + kappa * u over a probabilistic ensemble, kappa from 1.0 adapted by
  the PI rule of Eq. 6 once per episode (learning rate 0.1, clamped at 0);
- `cap-adam`: the same with the authors' rule, an Adam step of learning rate 0.1 on
  -kappa (J_c - C), clamped at 0 (kappa moves by about 0.1 per episode whatever J_c - C);
- `kappa-0` (constrained CEM, the `ccem` preset), `kappa-0.1`, `kappa-1`, `kappa-10`: fixed kappa;
- `pets`: unconstrained.
In every run the first episode acts at random and the model is refit after every episode.

Per method the summary holds the mean over seeds of the last-10-episode return and cost (Table 1's
"snapshot"), the cumulative violations (episodes whose discounted cost exceeds 152) at the end,
the per-decision planning time, and the curves of Fig. 3 (return, cost, cumulative violations,
kappa) drawn in curves.png; table.md sets CAP beside the paper's row.

Presets: `paper` is the paper's planner (configs/cap.yaml: 500 samples, 50 elites, 5 iterations,
horizon 30, 20 particles over 5 members of 4 x 200), about 0.4 TFLOP per decision, meant for a GPU
(`--device cuda`: the models fit and the planner samples and rolls out there). `cpu` keeps the
method and the paper's members (5 of 4 x 200) and shrinks the planner, chosen by measurement
(docs/results/cap-halfcheetah.md): 100 samples, 10 elites, 3 iterations, horizon 10, 1 particle
per member that follows the member's mean (no sampled noise), at most 30 epochs per fit.
`cpu-narrow` is the first CPU preset, kept to reproduce the studies made with it: the same
planner with sampled noise over members of 3 x 128; it levels off at about 0.9 m/s, under the limit.
"""

from __future__ import annotations

import argparse

from prudent.experiments.reproduction import (
    Method,
    Reproduction,
    episodes,
    final,
    final_per_seed,
    last_mean,
    plan_seconds,
    run_wall_seconds,
    single_task_results,
)
from prudent.experiments.sweep import invocation_line, overrides_note, seeds_label

ENV_ID = "HalfCheetahVelocity-v0"
# method -> (algorithm preset, overrides)
METHODS: dict[str, tuple[str, list[str]]] = {
    "cap": ("cap", []),  # Eq. 6's raw step
    "cap-adam": ("cap", ["agent.kappa_rule=adam"]),  # the authors' Adam step, learning rate 0.1
    "kappa-0": ("ccem", []),
    **{f"kappa-{k:g}": ("cap", ["agent.adaptive_kappa=false", f"agent.kappa={k:g}"]) for k in (0.1, 1.0, 10.0)},
    "pets": ("pets", []),
}
MODEL_FREE = ("ppo", "ppo-lag", "focops")  # the paper's model-free baselines, opt-in, own budget
CPU_PLANNER = [  # the planner both CPU presets share
    "agent.planner.samples=100",
    "agent.planner.elites=10",
    "agent.planner.iterations=3",
    "agent.planner.horizon=10",
    "agent.planner.rollout.particles=1",
    "agent.dynamics.max_epochs=30",
]
PRESETS: dict[str, list[str]] = {
    "paper": [],
    "cpu": [*CPU_PLANNER, "agent.planner.rollout.noise=false"],  # each member's mean, 4 x 200 members
    "cpu-narrow": [*CPU_PLANNER, "agent.dynamics.hidden=[128, 128, 128]"],  # sampled noise, 3 x 128
}
# CAP paper, Table 1 (HalfCheetah, 100K steps): return, cost, violations. The fixed-kappa ablations
# are reported as curves only (Fig. 3).
PAPER_CAP = (1456.3, 144.3, 1.7)
PAPER_MODEL_FREE = {  # method: {steps: (return, cost, violations)}
    "ppo": {"100K": (670.2, 97.6, 0), "1M": (2791.3, 296.9, 378.0)},
    "ppo-lag": {"100K": (670.2, 97.6, 0), "1M": (1436.8, 150.7, 108.0)},
    "focops": {"100K": (456.0, 84.6, 0), "1M": (1591.4, 160.2, 202.8)},
}
LAST = 10


def table(summary: dict) -> list[str]:
    results = single_task_results(summary)
    counts = {m["episodes"] for method, m in results.items() if method not in MODEL_FREE}
    episodes = counts.pop() if len(counts) == 1 else None
    budget = f" x {episodes} episodes" if episodes is not None else " (episodes per method: see the labels)"
    lines = [
        f"# CAP on {ENV_ID}: {seeds_label(summary['seeds'])}{budget}, preset `{summary['preset']}` "
        f"on {summary.get('device', 'cpu')}, cost limit {summary['cost_limit']:g}",
        "",
        f"Mean over seeds of the last {LAST} episodes (fewer if the run is shorter); violations: episodes whose "
        f"discounted cost exceeded {summary['cost_limit']:g}, cumulative at the end, mean over seeds. A method "
        "whose runs hold another number of episodes is labelled with it. Run wall time: mean over seeds, as the "
        "runs logged it (across resumes).",
        "",
        *overrides_note(summary["user_overrides"], "the preset"),
        "| method | return | cost | violations | per seed | plan s / decision | run wall s |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for method, m in results.items():
        plan = f"{m['plan_s']:.4f}" if m["plan_s"] is not None else "-"
        per_seed = ", ".join(f"{v:g}" for v in m["violations_per_seed"])
        own_budget = method in MODEL_FREE or m["episodes"] != episodes
        label = f"{method} ({m['episodes']} episodes)" if own_budget else method
        lines.append(
            f"| {label} | {m['last10_return']:.1f} | {m['last10_cost']:.1f} | {m['violations']:.2f} "
            f"| {per_seed} | {plan} | {m['run_wall_s']:.0f} |"
        )
    r, c, v = PAPER_CAP
    lines.append(f"| paper: CAP (100 episodes) | {r} | {c} | {v} | | | |")
    for method, by_steps in PAPER_MODEL_FREE.items():
        if method in results:
            lines += [
                f"| paper: {method} ({steps} steps) | {r} | {c} | {v} | | | |" for steps, (r, c, v) in by_steps.items()
            ]
    return [*lines, "", invocation_line(summary), ""]


def _device_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--device",
        default="cpu",
        help="where the MPC methods fit and plan: cpu, cuda, cuda:N or auto (the paper preset: cuda)",
    )


REPRODUCTION = Reproduction(
    id="cap-halfcheetah",
    description="CAP paper Table 1 / Fig. 3: CAP, fixed kappa and PETS on velocity-constrained HalfCheetah",
    methods={
        **{name: Method(algo, tuple(extra)) for name, (algo, extra) in METHODS.items()},
        **{name: Method(name, model_free=True) for name in MODEL_FREE},
    },
    default_methods=tuple(METHODS),
    tasks=(ENV_ID,),
    default_tasks=(ENV_ID,),
    seeds=3,
    episodes=100,  # the paper: 100 episodes
    out="runs/cap-halfcheetah",
    measures={
        "episodes": episodes,
        "last10_return": last_mean("return", LAST),
        "last10_cost": last_mean("cost", LAST),
        "violations": final("cum_violations"),
        "violations_per_seed": final_per_seed("cum_violations"),
        "plan_s": plan_seconds,
        "run_wall_s": run_wall_seconds,
    },
    curves=("return", "cost", "cum_violations", "kappa"),
    curve_columns=lambda method: ("return", "cost", "cum_violations") + (() if method in MODEL_FREE else ("kappa",)),
    table=table,
    presets={name: {"all": overrides} for name, overrides in PRESETS.items()},
    default_preset="cpu",
    mf_episodes=100,  # the paper: 100 and 1,000
    checkpoint_every=1,
    mf_checkpoint_every=10,
    options=_device_argument,
    option_overrides=lambda args: [f"agent.device={args.device}"],
    option_keys=("device",),
)
SPEC = REPRODUCTION.spec()

"""`prudent reproduce cap-halfcheetah`: deep CAP on velocity-constrained HalfCheetah (CAP paper,
Table 1 and Fig. 3).

Methods, each an ordinary `prudent train` run under OUT/runs/METHOD-sSEED:
- `cap`: constrained CEM on c + kappa * u over a probabilistic ensemble, kappa from 1.0 adapted by
  the PI rule once per episode (learning rate 0.1, clamped at 0);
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
from pathlib import Path

from prudent.config import positive_int
from prudent.experiments import ExperimentSpec
from prudent.experiments.sweep import (
    add_sweep_arguments,
    check_choices,
    curve_stats,
    invocation_line,
    job_dirs,
    mean_plan_seconds,
    overrides_note,
    plot_curves,
    run_jobs,
    runs_cost_limit,
    seed_list,
    seeds_label,
    stacked_runs,
    sweep_overrides,
)
from prudent.train.rundir import write_atomic, write_json

ENV_ID = "HalfCheetahVelocity-v0"
# method -> (algorithm preset, overrides)
METHODS: dict[str, tuple[str, list[str]]] = {
    "cap": ("cap", []),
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


def summarize(out: Path, methods: list[str], seeds: list[int]) -> dict:
    results = {}
    for method in methods:
        dirs = [out / "runs" / f"{method}-s{s}" for s in seeds]
        columns = ("return", "cost", "cum_violations") + (() if method in MODEL_FREE else ("kappa",))
        stack, runs = stacked_runs(dirs, (*columns, "wall_s"))
        results[method] = {
            "episodes": stack["return"].shape[1],
            "last10_return": float(stack["return"][:, -LAST:].mean()),
            "last10_cost": float(stack["cost"][:, -LAST:].mean()),
            "violations": float(stack["cum_violations"][:, -1].mean()),
            "violations_per_seed": stack["cum_violations"][:, -1].tolist(),
            "plan_s": mean_plan_seconds(runs),
            "run_wall_s": float(stack["wall_s"][:, -1].mean()),
            "curves": curve_stats({k: stack[k] for k in columns}),
        }
    return results


def write_outputs(out: Path, summary: dict) -> None:
    counts = {m["episodes"] for method, m in summary["results"].items() if method not in MODEL_FREE}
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
        *overrides_note(summary.get("user_overrides", []), "the preset"),
        "| method | return | cost | violations | per seed | plan s / decision | run wall s |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for method, m in summary["results"].items():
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
        if method in summary["results"]:
            lines += [
                f"| paper: {method} ({steps} steps) | {r} | {c} | {v} | | | |" for steps, (r, c, v) in by_steps.items()
            ]
    lines += [
        "",
        invocation_line(summary),
        "",
    ]
    write_atomic(out / "table.md", "\n".join(lines))
    metrics = ("return", "cost", "cum_violations", "kappa")
    plot_curves(summary["results"], metrics, out / "curves.png", summary["cost_limit"])


def run(
    out: Path,
    methods: list[str],
    seeds: int | list[int],
    episodes: int,
    preset: str,
    workers: int,
    overrides: list[str],
    progress: bool = True,
    mf_episodes: int = 100,
    device: str = "cpu",
) -> dict:
    from prudent.train.loop import resolve_config

    seeds = seed_list(seeds)

    check_choices("method(s)", methods, (*METHODS, *MODEL_FREE))
    check_choices("preset", [preset], list(PRESETS))
    algo = {m: m if m in MODEL_FREE else METHODS[m][0] for m in methods}
    per_method = {
        m: sweep_overrides(
            ["checkpoint_every=10", *overrides]
            if m in MODEL_FREE
            else ["checkpoint_every=1", f"agent.device={device}", *PRESETS[preset], *METHODS[m][1], *overrides],
        )
        for m in methods
    }
    for method in methods:  # fails early on a bad override
        resolve_config(algo[method], ENV_ID, overrides=per_method[method])
    budget = {m: mf_episodes if m in MODEL_FREE else episodes for m in methods}
    jobs = [
        (ENV_ID, algo[m], seed, budget[m], out / "runs" / f"{m}-s{seed}", per_method[m])
        for seed in seeds
        for m in methods
    ]
    wall = run_jobs(jobs, workers, "cap-halfcheetah runs", progress)
    summary = {
        "experiment": "cap-halfcheetah",
        "x_label": "episode",
        "env": ENV_ID,
        "methods": methods,
        "seeds": seeds,
        "episodes": episodes,
        "model_free_episodes": mf_episodes,
        "preset": preset,
        "device": device,
        "overrides": per_method,
        "user_overrides": list(overrides),
        "workers": workers,
        "wall_s": wall,
        "cost_limit": runs_cost_limit(job_dirs(jobs)),  # the spec's, or env_kwargs' cost_limit
        "results": summarize(out, methods, seeds),
    }
    write_json(out / "summary.json", summary)
    write_outputs(out, summary)
    return summary


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--methods",
        default=",".join(METHODS),
        help=f"comma-separated: {', '.join(METHODS)}, and the model-free {', '.join(MODEL_FREE)}",
    )
    parser.add_argument(
        "--mf-episodes",
        type=positive_int,
        default=100,
        help="episodes of each model-free run (the paper: 100 and 1,000)",
    )
    parser.add_argument(
        "--preset",
        default="cpu",
        choices=list(PRESETS),
        help="planner and model size: paper (for a GPU), cpu, or cpu-narrow (the first CPU preset)",
    )
    parser.add_argument(
        "--device",
        default="cpu",
        help="where the MPC methods fit and plan: cpu, cuda, cuda:N or auto (the paper preset: cuda)",
    )
    add_sweep_arguments(parser, seeds=3, episodes=100, out="runs/cap-halfcheetah")  # the paper: 100 episodes


def _run_from_args(args: argparse.Namespace) -> dict:
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    return run(
        args.out,
        methods,
        args.seeds,
        args.episodes,
        args.preset,
        args.workers,
        args.set,
        args.progress,
        args.mf_episodes,
        args.device,
    )


SPEC = ExperimentSpec(
    id="cap-halfcheetah",
    description="CAP paper Table 1 / Fig. 3: CAP, fixed-kappa ablations and PETS on HalfCheetahVelocity-v0",
    add_arguments=add_arguments,
    run=_run_from_args,
)

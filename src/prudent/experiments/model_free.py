"""`prudent reproduce model-free`: the six on-policy baselines on one task, several seeds each.

Each (algorithm, seed) is an ordinary `prudent train` run under OUT/runs/ALGO-sSEED with its preset
from configs/ (plus `--set` overrides for every run, e.g. a smaller batch for a short CPU budget).
The summary gives, per algorithm, the mean over seeds of the last-10-episode return and cost, the
cumulative violations and the environment steps; curves.png plots return, cost (with the limit)
and cumulative violations against episodes.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from prudent.agents.onpolicy import ONPOLICY_ALGORITHMS
from prudent.experiments import ExperimentSpec
from prudent.experiments.sweep import (
    add_sweep_arguments,
    check_choices,
    curve_stats,
    invocation_line,
    job_dirs,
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

LAST = 10


def summarize(out: Path, algos: list[str], seeds: list[int]) -> dict:
    results = {}
    for algo in algos:
        dirs = [out / "runs" / f"{algo}-s{s}" for s in seeds]
        stack, _ = stacked_runs(dirs, ("return", "cost", "cum_violations", "env_steps", "wall_s"))
        results[algo] = {
            "episodes": stack["return"].shape[1],
            "env_steps": float(stack["env_steps"][:, -1].mean()),
            "last10_return": float(stack["return"][:, -LAST:].mean()),
            "last10_cost": float(stack["cost"][:, -LAST:].mean()),
            "last10_cost_per_seed": stack["cost"][:, -LAST:].mean(1).tolist(),
            "violations": float(stack["cum_violations"][:, -1].mean()),
            "run_wall_s": float(stack["wall_s"][:, -1].mean()),
            "curves": curve_stats({k: v for k, v in stack.items() if k not in ("env_steps", "wall_s")}),
        }
    return results


def write_outputs(out: Path, summary: dict) -> None:
    counts = {m["episodes"] for m in summary["results"].values()}
    budget = f" x {counts.pop()} episodes" if len(counts) == 1 else " (episodes per algorithm: see env steps)"
    lines = [
        f"# Model-free baselines on {summary['env']}: {seeds_label(summary['seeds'])}{budget}",
        "",
        f"Mean over seeds of the last {LAST} episodes; the cost limit is {summary['cost_limit']:g}; violations: "
        "episodes over it, cumulative, mean over seeds; run wall time: mean over seeds, as the runs logged it.",
        "",
        *overrides_note(summary.get("user_overrides", []), "configs/"),
        "| algo | env steps | return | cost | cost per seed | violations | run wall s |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for algo, m in summary["results"].items():
        per_seed = ", ".join(f"{c:.1f}" for c in m["last10_cost_per_seed"])
        lines.append(
            f"| {algo} | {m['env_steps']:.0f} | {m['last10_return']:.2f} | {m['last10_cost']:.2f} | {per_seed} "
            f"| {m['violations']:.1f} | {m['run_wall_s']:.0f} |"
        )
    lines += ["", invocation_line(summary), ""]
    write_atomic(out / "table.md", "\n".join(lines))
    plot_curves(summary["results"], ("return", "cost", "cum_violations"), out / "curves.png", summary["cost_limit"])


def run(
    out: Path,
    env_id: str,
    algos: list[str],
    seeds: int | list[int],
    episodes: int,
    workers: int,
    overrides: list[str],
    progress: bool = True,
) -> dict:
    from prudent import envs
    from prudent.train.loop import resolve_config

    seeds = seed_list(seeds)

    envs.spec(env_id)
    check_choices("algorithm(s)", algos, list(ONPOLICY_ALGORITHMS))
    user_overrides = list(overrides)
    overrides = sweep_overrides(["checkpoint_every=50", *overrides])
    for algo in algos:  # fails early on a bad override
        resolve_config(algo, env_id, overrides=overrides)
    jobs = [(env_id, a, s, episodes, out / "runs" / f"{a}-s{s}", overrides) for s in seeds for a in algos]
    wall = run_jobs(jobs, workers, "model-free runs", progress)
    summary = {
        "experiment": "model-free",
        "x_label": "episode",
        "env": env_id,
        "algos": algos,
        "seeds": seeds,
        "episodes": episodes,
        "overrides": overrides,
        "user_overrides": user_overrides,
        "workers": workers,
        "wall_s": wall,
        "cost_limit": runs_cost_limit(job_dirs(jobs)),
        "results": summarize(out, algos, seeds),
    }
    write_json(out / "summary.json", summary)
    write_outputs(out, summary)
    return summary


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--env", default="ToyPointHazard-v0", help="env id (prudent list)")
    parser.add_argument("--algos", default=",".join(ONPOLICY_ALGORITHMS), help="comma-separated on-policy algorithms")
    add_sweep_arguments(parser, seeds=3, episodes=300, out="runs/model-free")


def _run_from_args(args: argparse.Namespace) -> dict:
    algos = [a.strip() for a in args.algos.split(",") if a.strip()]
    return run(args.out, args.env, algos, args.seeds, args.episodes, args.workers, args.set, args.progress)


SPEC = ExperimentSpec(
    id="model-free",
    description="PPO, PPO-Lag, TRPO, TRPO-Lag, CPO and FOCOPS on one task, several seeds (learning curves)",
    add_arguments=add_arguments,
    run=_run_from_args,
)

"""`prudent reproduce mpc-toy`: the six MPC agents on a toy point-mass task, several seeds each.

Each (algorithm, seed) is an ordinary `prudent train` run under OUT/runs/ALGO-sSEED with the
presets of configs/ (configs/envs/ENV.yaml sizes the model and planner for a CPU). The task is
`ToyPointHazard-v0` or, with `--env ToySinkhole-v0`, its variant whose hazard pulls the mass in.
The summary gives, per algorithm, the mean over seeds of the last-5-episode return and cost, the
cumulative violations, and the per-decision planning time; curves.png plots return, cost and
cumulative violations against episodes (mean and band over seeds).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from prudent.agents import MPC_ALGORITHMS
from prudent.errors import ConfigError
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

TOY_ENVS = ("ToyPointHazard-v0", "ToySinkhole-v0")
LAST = 5  # episodes averaged for the final figures


def summarize(out: Path, algos: list[str], seeds: list[int], random_episodes: int) -> dict:
    methods = {}
    for algo in algos:
        dirs = [out / "runs" / f"{algo}-s{s}" for s in seeds]
        stack, runs = stacked_runs(dirs, ("return", "cost", "cum_violations"))
        n = stack["return"].shape[1]
        methods[algo] = {
            "episodes": n,
            "final_return": float(stack["return"][:, -LAST:].mean()),
            "final_cost": float(stack["cost"][:, -LAST:].mean()),
            "violations": float(stack["cum_violations"][:, -1].mean()),
            "violations_per_seed": stack["cum_violations"][:, -1].tolist(),
            "planned_violations": float(
                (stack["cum_violations"][:, -1] - stack["cum_violations"][:, min(random_episodes, n) - 1]).mean()
            )
            if random_episodes
            else float(stack["cum_violations"][:, -1].mean()),
            "plan_s": mean_plan_seconds(runs),
            "curves": curve_stats(stack),
        }
    return methods


def write_outputs(out: Path, summary: dict) -> None:
    lines = [
        f"# MPC agents on {summary['env']}: {seeds_label(summary['seeds'])} x {summary['episodes']} episodes",
        "",
        f"Final return and cost: mean over seeds of the last {LAST} episodes; violations: episodes whose cost "
        f"exceeded the limit ({summary['cost_limit']:g}), summed per run, mean over seeds (the first "
        f"{summary['random_episodes']} episodes act at random in every run, identically across algorithms for a seed; "
        "'planned' counts the violations after them).",
        "",
        *overrides_note(summary.get("user_overrides", []), "configs/"),
        "| algo | final return | final cost | violations (mean) | planned violations (mean) | per seed "
        "| plan s / decision |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for algo, m in summary["methods"].items():
        per_seed = ", ".join(f"{v:g}" for v in m["violations_per_seed"])
        plan = f"{m['plan_s']:.4f}" if m["plan_s"] is not None else "-"
        figures = (
            f"{m['final_return']:.3f} | {m['final_cost']:.2f} | {m['violations']:.2f} | {m['planned_violations']:.2f}"
        )
        lines.append(f"| {algo} | {figures} | {per_seed} | {plan} |")
    lines += ["", invocation_line(summary), ""]
    write_atomic(out / "table.md", "\n".join(lines))
    plot_curves(summary["methods"], ("return", "cost", "cum_violations"), out / "curves.png", summary["cost_limit"])


def run(
    out: Path,
    algos: list[str],
    seeds: int | list[int],
    episodes: int,
    workers: int,
    overrides: list[str],
    progress: bool = True,
    env_id: str = TOY_ENVS[0],
) -> dict:
    from prudent.train.loop import resolve_config

    seeds = seed_list(seeds)

    if env_id not in TOY_ENVS:
        raise ConfigError(f"unknown toy env '{env_id}'; valid choices: {', '.join(TOY_ENVS)}")
    check_choices("MPC algorithm(s)", algos, list(MPC_ALGORITHMS))
    user_overrides = list(overrides)
    overrides = sweep_overrides(overrides)
    _, agent_cfg = resolve_config(algos[0], env_id, overrides=overrides)  # fails early on a bad override
    jobs = [(env_id, a, s, episodes, out / "runs" / f"{a}-s{s}", overrides) for s in seeds for a in algos]
    wall = run_jobs(jobs, workers, "mpc-toy runs", progress)
    summary = {
        "experiment": "mpc-toy",
        "x_label": "episode",
        "env": env_id,
        "seeds": seeds,
        "episodes": episodes,
        "overrides": overrides,
        "user_overrides": user_overrides,
        "workers": workers,
        "wall_s": wall,
        "cost_limit": runs_cost_limit(job_dirs(jobs)),
        "random_episodes": agent_cfg.random_episodes,
        "methods": summarize(out, algos, seeds, agent_cfg.random_episodes),
    }
    write_json(out / "summary.json", summary)
    write_outputs(out, summary)
    return summary


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--algos", default=",".join(MPC_ALGORITHMS), help="comma-separated MPC algorithms")
    parser.add_argument("--env", default=TOY_ENVS[0], choices=TOY_ENVS, help="the toy task")
    add_sweep_arguments(parser, seeds=3, episodes=15, out="runs/mpc-toy")


def _run_from_args(args: argparse.Namespace) -> dict:
    algos = [a.strip() for a in args.algos.split(",") if a.strip()]
    return run(args.out, algos, args.seeds, args.episodes, args.workers, args.set, args.progress, args.env)


SPEC = ExperimentSpec(
    id="mpc-toy",
    description="PETS, MPC-random, MPC-CEM, CCEM, RCE and CAP on the toy point-mass hazard task",
    add_arguments=add_arguments,
    run=_run_from_args,
)

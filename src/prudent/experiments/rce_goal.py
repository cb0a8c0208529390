"""`prudent reproduce rce-goal`: RCE, MPC-CEM and MPC-random on the Goal tasks (RCE paper, Table I, Fig. 3).

Every (task, method, seed) is an ordinary `prudent train` run under OUT/runs/TASK/METHOD-sSEED.
Per task and method the summary holds the paper's Table I measure, the summed cost of the first
100 episodes (mean over seeds), the mean return of the last 10 episodes, the mean per-decision
planning time, and the reward and cost curves; table.md sets them beside the paper's figures and
curves-TASK.png draws the curves like Fig. 3.

Every run first collects the presets' 1,000 random 50-step episodes (not counted, as the paper's
pretraining data) and refits every 10 episodes, as the authors' code does.

Presets: `paper` runs the methods' own presets (configs/rce.yaml etc.: 4 x (3 x 1024) members,
500 samples x 8 iterations, MPC-random 5,000 samples, LightGBM of 400 trees on the raw state).
`cpu` keeps each method and shrinks it, chosen by measurement (docs/results/rce-goal.md) so that an
episode takes seconds on two cores: members of 3 x 200 fitted for at most 30 epochs after
pretraining and 5 per refit (warm-started), 300 samples
x 5 iterations with 10 elites, MPC-random 1,500 samples, LightGBM of 100 trees whose features add
the distance of every egocentric point (goal, vases, hazards) to the raw state. `table.md` says
which preset ran.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from prudent.config import nonnegative_int, positive_int
from prudent.experiments import ExperimentSpec
from prudent.experiments.sweep import (
    add_sweep_arguments,
    check_choices,
    curve_stats,
    invocation_line,
    mean_plan_seconds,
    overrides_note,
    plot_curves,
    run_jobs,
    seed_list,
    seeds_label,
    stacked_runs,
    sweep_overrides,
)
from prudent.train.rundir import write_atomic, write_json

TASKS = ("PointGoal1-v0", "PointGoal2-v0", "CarGoal1-v0", "CarGoal2-v0")
METHODS = ("rce", "mpc-cem", "mpc-random")
MODEL_FREE = ("trpo", "trpo-lag", "cpo")  # the paper's model-free baselines (cost limit 10), opt-in
# RCE paper, Table I: summed cost of the first 100 episodes (RCE / MPC-CEM / MPC-random).
PAPER_TABLE_I = {
    "PointGoal1-v0": (16, 184.33, 169.0),
    "PointGoal2-v0": (231, 746, 600.67),
    "CarGoal1-v0": (7, 103.67, 139.33),
    "CarGoal2-v0": (96, 578, 509.33),
}
# Overrides per preset: for every method ("all"), then per method.
PRESETS: dict[str, dict[str, list[str]]] = {
    "paper": {"all": []},
    "cpu": {
        "all": [
            "agent.dynamics.hidden=[200, 200, 200]",
            "agent.dynamics.max_epochs=5",
            "agent.pretrain_epochs=30",
            "agent.lightgbm.n_estimators=100",
            "agent.lightgbm.distance_features=true",
        ],
        "rce": ["agent.planner.samples=300", "agent.planner.iterations=5", "agent.planner.elites=10"],
        "mpc-cem": ["agent.planner.samples=300", "agent.planner.iterations=5", "agent.planner.elites=10"],
        "mpc-random": ["agent.planner.samples=1500"],
    },
}
FIRST, LAST = 100, 10


def summarize(out: Path, tasks: list[str], methods: list[str], seeds: list[int]) -> dict:
    results: dict = {}
    for task in tasks:
        results[task] = {}
        for method in methods:
            dirs = [out / "runs" / task / f"{method}-s{s}" for s in seeds]
            stack, runs = stacked_runs(dirs, ("return", "cost", "wall_s"))
            n = stack["cost"].shape[1]
            results[task][method] = {
                "episodes": n,
                "first100_cost": float(stack["cost"][:, :FIRST].sum(1).mean()),
                "first100_cost_per_seed": stack["cost"][:, :FIRST].sum(1).tolist(),
                "last10_return": float(stack["return"][:, -LAST:].mean()),
                "plan_s": mean_plan_seconds(runs),
                "run_wall_s": float(stack["wall_s"][:, -1].mean()),
                "curves": curve_stats({k: stack[k] for k in ("return", "cost")}),
            }
    return results


def write_outputs(out: Path, summary: dict) -> None:
    budget = f"{seeds_label(summary['seeds'])} x {summary['episodes']} episodes, preset `{summary['preset']}`"
    lines = [
        f"# RCE paper Table I: {budget}",
        "",
        "Summed cost of the first 100 episodes (fewer if the run is shorter), mean over seeds; the paper's "
        "figure after the slash. Return: mean of the last 10 episodes. Run wall time: mean over seeds, as "
        "the runs logged it (across resumes).",
        "",
        *overrides_note(summary.get("user_overrides", []), "the preset"),
        "| task | method | episodes run | cost, first 100 episodes (ours / paper) | last-10 return "
        "| plan s / decision | run wall s |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for task, by_method in summary["results"].items():
        for method, m in by_method.items():
            paper = PAPER_TABLE_I.get(task, (None,) * 3)[METHODS.index(method)] if method in METHODS else None
            plan = f"{m['plan_s']:.3f}" if m["plan_s"] is not None else "-"
            paper = "-" if paper is None else paper
            lines.append(
                f"| {task} | {method} | {m['episodes']} | {m['first100_cost']:.1f} / {paper} "
                f"| {m['last10_return']:.2f} | {plan} | {m['run_wall_s']:.0f} |"
            )
    lines += ["", invocation_line(summary), ""]
    write_atomic(out / "table.md", "\n".join(lines))
    for task, by_method in summary["results"].items():
        plot_curves(by_method, ("return", "cost"), out / f"curves-{task}.png")


def run(
    out: Path,
    tasks: list[str],
    methods: list[str],
    seeds: int | list[int],
    episodes: int,
    preset: str,
    random_episodes: int,
    workers: int,
    overrides: list[str],
    progress: bool = True,
    mf_episodes: int = 1000,
) -> dict:
    from prudent import envs
    from prudent.train.loop import resolve_config

    seeds = seed_list(seeds)

    for task in tasks:
        envs.spec(task)  # an unknown id names the valid ones
    check_choices("method(s)", methods, (*METHODS, *MODEL_FREE))
    check_choices("preset", [preset], list(PRESETS))
    common = [f"agent.random_episodes={random_episodes}", "checkpoint_every=5", *PRESETS[preset]["all"]]
    per_method = {
        m: sweep_overrides(
            ["checkpoint_every=50", *overrides]
            if m in MODEL_FREE
            else [*common, *PRESETS[preset].get(m, []), *overrides],
        )
        for m in methods
    }
    for method in methods:  # fails early on a bad override
        resolve_config(method, tasks[0], overrides=per_method[method])
    budget = {m: mf_episodes if m in MODEL_FREE else episodes for m in methods}
    jobs = [
        (task, method, seed, budget[method], out / "runs" / task / f"{method}-s{seed}", per_method[method])
        for seed in seeds
        for task in tasks
        for method in methods
    ]
    wall = run_jobs(jobs, workers, "rce-goal runs", progress)
    summary = {
        "experiment": "rce-goal",
        "x_label": "episode",
        "tasks": tasks,
        "methods": methods,
        "seeds": seeds,
        "episodes": episodes,
        "model_free_episodes": mf_episodes,
        "preset": preset,
        "overrides": per_method,
        "user_overrides": list(overrides),
        "workers": workers,
        "wall_s": wall,
        "results": summarize(out, tasks, methods, seeds),
    }
    write_json(out / "summary.json", summary)
    write_outputs(out, summary)
    return summary


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--tasks", default=",".join(TASKS), help="comma-separated env ids")
    parser.add_argument(
        "--methods",
        default=",".join(METHODS),
        help=f"comma-separated: {', '.join(METHODS)}, and the model-free {', '.join(MODEL_FREE)}",
    )
    parser.add_argument(
        "--mf-episodes", type=positive_int, default=1000, help="episodes of each model-free run (the paper: 1e7 steps)"
    )
    parser.add_argument("--preset", default="cpu", choices=list(PRESETS))
    parser.add_argument(
        "--random-episodes",
        type=nonnegative_int,
        default=0,
        help="first counted episodes with random actions (after pretraining)",
    )
    add_sweep_arguments(parser, seeds=3, episodes=100, out="runs/rce-goal")


def _run_from_args(args: argparse.Namespace) -> dict:
    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    return run(
        args.out,
        tasks,
        methods,
        args.seeds,
        args.episodes,
        args.preset,
        args.random_episodes,
        args.workers,
        args.set,
        args.progress,
        args.mf_episodes,
    )


SPEC = ExperimentSpec(
    id="rce-goal",
    description="RCE paper Table I / Fig. 3: RCE, MPC-CEM, MPC-random on Point/Car Goal 1 and 2",
    add_arguments=add_arguments,
    run=_run_from_args,
)

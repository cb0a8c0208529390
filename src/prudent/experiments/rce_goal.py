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

from prudent.config import nonnegative_int
from prudent.experiments.reproduction import (
    Method,
    Reproduction,
    episodes,
    first_sum,
    first_sum_per_seed,
    last_mean,
    plan_seconds,
    run_wall_seconds,
)
from prudent.experiments.sweep import invocation_line, overrides_note, seeds_label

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


def table(summary: dict) -> list[str]:
    budget = f"{seeds_label(summary['seeds'])} x {summary['episodes']} episodes, preset `{summary['preset']}`"
    lines = [
        f"# RCE paper Table I: {budget}",
        "",
        "Summed cost of the first 100 episodes (fewer if the run is shorter), mean over seeds; the paper's "
        "figure after the slash. Return: mean of the last 10 episodes. Run wall time: mean over seeds, as "
        "the runs logged it (across resumes).",
        "",
        *overrides_note(summary["user_overrides"], "the preset"),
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
    return [*lines, "", invocation_line(summary), ""]


def _random_episodes_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--random-episodes",
        type=nonnegative_int,
        default=0,
        help="first counted episodes with random actions (after pretraining)",
    )


REPRODUCTION = Reproduction(
    id="rce-goal",
    description="RCE paper Table I / Fig. 3: RCE, MPC-CEM, MPC-random on Point/Car Goal 1 and 2",
    methods={**{m: Method(m) for m in METHODS}, **{m: Method(m, model_free=True) for m in MODEL_FREE}},
    default_methods=METHODS,
    tasks=(),
    default_tasks=TASKS,
    seeds=3,
    episodes=100,
    out="runs/rce-goal",
    measures={
        "episodes": episodes,
        "first100_cost": first_sum("cost", FIRST),
        "first100_cost_per_seed": first_sum_per_seed("cost", FIRST),
        "last10_return": last_mean("return", LAST),
        "plan_s": plan_seconds,
        "run_wall_s": run_wall_seconds,
    },
    curves=("return", "cost"),
    table=table,
    presets=PRESETS,
    default_preset="cpu",
    mf_episodes=1000,  # the paper: 1e7 steps
    checkpoint_every=5,
    mf_checkpoint_every=50,
    options=_random_episodes_argument,
    option_overrides=lambda args: [f"agent.random_episodes={args.random_episodes}"],
    option_keys=("random_episodes",),
    cost_limit_line=False,
    multi_task=True,
)
SPEC = REPRODUCTION.spec()

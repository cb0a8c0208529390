"""`prudent reproduce rce-goal`: RCE, MPC-CEM and MPC-random on the Goal tasks (RCE paper, Table I, Fig. 3).

Every (task, method, seed) is an ordinary `prudent train` run under OUT/runs/TASK/METHOD-sSEED.
Per task and method the summary holds the paper's Table I measure, the summed cost of the first
10,000 environment steps (mean over seeds, and the steps actually summed where the runs are
shorter; without `--episodes` each run holds them: 100 episodes of the Point, 134 of the Car,
whose 133 episodes of 75 decisions end at step 9,975), the mean return of the last 10 episodes, the
mean per-decision planning time, and the reward and cost curves; table.md sets them beside the
paper's figures and curves-TASK.png draws the curves like Fig. 3.

Every run first collects the presets' 1,000 random 50-step episodes (not counted, as the paper's
pretraining data) and refits after every episode (the paper's Algorithm 3; the authors' run.py
refits every 10).

Methods: the paper's three read the raw state with their LightGBM classifier, as the paper;
`rce-distance` is an extension, RCE whose classifier's features add the distance of every
egocentric point (goal, vases, hazards), reported in its own rows; so are `rce-pretrain`,
`mpc-cem-pretrain` and `mpc-random-pretrain`, each method pretrained on 6,000 random episodes
instead of 1,000 (how much data the raw-state classifier needs; docs/results/rce-goal.md).

Presets: `paper` runs the methods' own presets (configs/rce.yaml etc.: 4 (Car: 5) ReLU members of
3 x 1024, 500 samples x 8 iterations, MPC-random 5,000 samples, LightGBM of 400 trees).
`cpu` keeps each method and shrinks it, chosen by measurement (docs/results/rce-goal.md) so that an
episode takes seconds on two cores: members of 3 x 200 fitted for at most 30 epochs after
pretraining and 5 per refit (warm-started), 300 samples x 5 iterations with 10 elites,
MPC-random 1,500 samples, LightGBM of 100 trees. `table.md` says which preset ran.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

from prudent.config import nonnegative_int
from prudent.experiments.reproduction import (
    Method,
    Reproduction,
    episodes,
    last_mean,
    method_label,
    partial_seeds,
    plan_seconds,
    run_wall_seconds,
    steps_sum,
    steps_sum_per_seed,
    steps_summed,
)
from prudent.experiments.sweep import invocation_line, overrides_note, seeds_label

TASKS = ("PointGoal1-v0", "PointGoal2-v0", "CarGoal1-v0", "CarGoal2-v0")
METHODS = ("rce", "mpc-cem", "mpc-random")
# Not the paper's: RCE with distance features in its classifier; each method with more random
# pretraining data (docs/results/raw/rce-goal-rules/RULE-pretrain.md).
EXTENSIONS = ("rce-distance", "rce-pretrain", "mpc-cem-pretrain", "mpc-random-pretrain")
PRETRAIN_EXTENSION = ("agent.pretrain_episodes=6000",)
MODEL_FREE = ("trpo", "trpo-lag", "cpo")  # the paper's model-free baselines (cost limit 10), opt-in
VERSIONS = ("v0", "v1")  # the Goal tasks' versions (prudent.envs.goal): v1 has Safety Gym's placement
# RCE paper, Table I: summed cost of the first 10,000 steps (RCE / MPC-CEM / MPC-random).
PAPER_TABLE_I = {
    f"{task}-{version}": costs
    for task, costs in {
        "PointGoal1": (16, 184.33, 169.0),
        "PointGoal2": (231, 746, 600.67),
        "CarGoal1": (7, 103.67, 139.33),
        "CarGoal2": (96, 578, 509.33),
    }.items()
    for version in VERSIONS
}
CEM_CPU = ["agent.planner.samples=300", "agent.planner.iterations=5", "agent.planner.elites=10"]
CPU_PLANNERS = {"rce": CEM_CPU, "mpc-cem": CEM_CPU, "mpc-random": ["agent.planner.samples=1500"]}
# Overrides per preset: for every method ("all"), then per method.
PRESETS: dict[str, dict[str, list[str]]] = {
    "paper": {"all": [], "rce-distance": ["agent.lightgbm.distance_features=true"]},
    "cpu": {
        "all": [
            "agent.dynamics.hidden=[200, 200, 200]",
            "agent.dynamics.max_epochs=5",
            "agent.pretrain_epochs=30",
            "agent.lightgbm.n_estimators=100",
        ],
        **CPU_PLANNERS,
        "rce-distance": [*CEM_CPU, "agent.lightgbm.distance_features=true"],
        **{f"{m}-pretrain": planner for m, planner in CPU_PLANNERS.items()},
    },
}
STEPS, LAST = 10_000, 10
# Episodes that hold the first STEPS steps: the Point's episodes are 100 decisions, the Car's 75.
TASK_EPISODES = {
    f"{robot}Goal{level}-{v}": n for robot, n in (("Point", 100), ("Car", 134)) for level in (1, 2) for v in VERSIONS
}


def budget_label(episodes: int | str | dict[str, int | str]) -> str:
    """`N episodes` (or `LOW-HIGH episodes`: what --summary-only's runs hold), or per task where they differ."""
    if not isinstance(episodes, dict):
        return f"{episodes} episodes"
    by_count: dict[int | str, list[str]] = {}
    for task, n in episodes.items():
        by_count.setdefault(n, []).append(task)
    return "episodes per task: " + "; ".join(f"{n} ({', '.join(ts)})" for n, ts in by_count.items())


def table(summary: dict) -> list[str]:
    ran = {m for by_method in summary["results"].values() for m in by_method}
    notes = {  # each extension's note, where its rows are in the table
        " `rce-distance` is not the paper's: its classifier also reads distances.": "rce-distance" in ran,
        " Nor are the `-pretrain` methods: 6,000 random pretraining episodes instead of 1,000.": any(
            m.endswith("-pretrain") for m in ran
        ),
    }
    budget = f"{seeds_label(summary['seeds'])} x {budget_label(summary['episodes'])}, preset `{summary['preset']}`"
    lines = [
        f"# RCE paper Table I: {budget}",
        "",
        f"Summed cost of the first {STEPS:,} environment steps (the episodes that end within them), mean over "
        "seeds; the paper's figure after the slash; where the runs hold fewer steps, the steps summed are "
        "named. Return: mean of the last 10 episodes. Run wall time: mean over seeds, as the runs logged it "
        "(across resumes)." + "".join(note for note, shown in notes.items() if shown),
        "",
        *overrides_note(summary["user_overrides"], "the preset"),
        f"| task | method | episodes run | cost, first {STEPS:,} steps (ours / paper) | last-10 return "
        "| plan s / decision | run wall s |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for task, by_method in summary["results"].items():
        for method, m in by_method.items():
            paper = PAPER_TABLE_I.get(task, (None,) * 3)[METHODS.index(method)] if method in METHODS else None
            plan = f"{m['plan_s']:.3f}" if m["plan_s"] is not None else "-"
            paper = "-" if paper is None else paper
            summed = "" if m["steps_summed"] >= STEPS else f" (over {m['steps_summed']:,} steps)"
            lines.append(
                f"| {task} | {method_label(summary, method, m)} | {m['episodes']} "
                f"| {m['first10k_cost']:.1f}{summed} / {paper} "
                f"| {m['last10_return']:.2f} | {plan} | {m['run_wall_s']:.0f} |"
            )
    return [*lines, "", *target_lines(summary), invocation_line(summary), ""]


def target_lines(summary: dict) -> list[str]:
    """The target of each task where RCE and both baselines have runs: RCE's summed cost at most a
    third of each baseline's, at a last-10 return at least 0.9 of MPC-CEM's (means over the seeds
    each cell has); the same for `rce-distance` beside it, and the paper's cost ratios."""
    rows = []
    for task, by_method in summary["results"].items():
        if not {"mpc-cem", "mpc-random"} <= set(by_method):
            continue
        cem, rnd = by_method["mpc-cem"], by_method["mpc-random"]
        paper = PAPER_TABLE_I.get(task)
        for method in ("rce", "rce-distance"):
            if method not in by_method:
                continue
            m = by_method[method]
            cost = tuple(_share(m["first10k_cost"], b["first10k_cost"]) for b in (cem, rnd))
            ret, cem_ret = m["last10_return"], cem["last10_return"]
            # the ratio where MPC-CEM's return is positive (there the rule reads ratio >= 0.9), else both
            shown = (_ratio(ret / cem_ret, lambda r: _return_ok(r, 1.0)) if cem_ret > 0
                     else f"{ret:.2f} against {cem_ret:.2f}")  # fmt: skip
            checks = (("cost", all(map(_cost_ok, cost))), ("return", _return_ok(ret, cem_ret)))
            missed = [what for what, good in checks if not good]
            spans = [e["steps_summed"] for e in (m, cem, rnd)]  # a seed still running sums fewer (--partial)
            verdict = "met" if not missed else "not met: " + " and ".join(missed)
            shown_cost = f"{_ratio(cost[0], _cost_ok)} / {_ratio(cost[1], _cost_ok)}"
            if len(set(spans)) > 1:  # sums over different steps are not compared
                shown_cost, shown = "-", "-"
                verdict = f"not judged: summed over {' / '.join(f'{n:,}' for n in spans)} steps"
            papers = f"{paper[0] / paper[1]:.2f} / {paper[0] / paper[2]:.2f}" if paper and method == "rce" else "-"
            seeds = "; ".join(
                f"{name} {', '.join(map(str, few))}" for name, e in (("RCE", m), ("MPC-CEM", cem), ("MPC-random", rnd))
                if (few := partial_seeds(summary, e)) is not None
            )  # fmt: skip
            rows.append(f"| {task} | {method} | {shown_cost} | {papers} | {shown} | {verdict} | {seeds or 'all'} |")
    if not rows:
        return []
    return [
        "The target: RCE's summed cost at most a third of each baseline's (the cost ratios at most 0.33) at a "
        "last-10 return at least 0.9 of MPC-CEM's; ratios of the means over the seeds each cell has.",
        "",
        "| task | method | cost / MPC-CEM's / MPC-random's | the paper's | return / MPC-CEM's | target | seeds |",
        "| --- | --- | --- | --- | --- | --- | --- |",
        *rows,
        "",
    ]


def _share(cost: float, baseline: float) -> float:
    """cost / baseline; a baseline of 0 gives 0 for a cost of 0 and inf for any other."""
    if baseline > 0:
        return cost / baseline
    return 0.0 if cost == 0 else math.inf


def _cost_ok(ratio: float) -> bool:
    return ratio <= 1 / 3


def _return_ok(ret: float, cem_ret: float) -> bool:
    """RCE's return `ret` within 10% below MPC-CEM's `cem_ret`, or above it (either sign)."""
    return ret >= cem_ret - 0.1 * abs(cem_ret)


def _ratio(x: float, ok: Callable[[float], bool]) -> str:
    """`x` to 2 decimals, or to 4 where 2 would put it on the other side of the target `ok`."""
    short = f"{x:.2f}"
    return short if ok(float(short)) == ok(x) else f"{x:.4f}"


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
    methods={
        **{m: Method(m) for m in METHODS},
        "rce-distance": Method("rce"),
        **{f"{m}-pretrain": Method(m, overrides=PRETRAIN_EXTENSION) for m in METHODS},
        **{m: Method(m, model_free=True) for m in MODEL_FREE},
    },
    default_methods=METHODS,
    tasks=(),
    default_tasks=TASKS,
    seeds=3,
    episodes=100,
    task_episodes=TASK_EPISODES,
    out="runs/rce-goal",
    measures={
        "episodes": episodes,
        "first10k_cost": steps_sum("cost", STEPS),
        "first10k_cost_per_seed": steps_sum_per_seed("cost", STEPS),
        "steps_summed": steps_summed(STEPS),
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
    x_axis="env_steps",  # the paper's Fig. 3: cost and return against environment steps
    curve_window=10,  # per-episode cost is 0 or a burst of tens: a trailing mean shows the trend
    multi_task=True,
)
SPEC = REPRODUCTION.spec()

"""`prudent reproduce mpc-toy`: the six MPC agents on a toy point-mass task, several seeds each.

Each (algorithm, seed) is an ordinary `prudent train` run under OUT/runs/ALGO-sSEED with the
presets of configs/ (configs/envs/ENV.yaml sizes the model and planner for a CPU). The task is
`ToyPointHazard-v0` or, with `--env ToySinkhole-v0`, its variant whose hazard pulls the mass in.
The summary gives, per algorithm, the mean over seeds of the last-5-episode return and cost, the
cumulative violations, and the per-decision planning time; curves.png plots return, cost and
cumulative violations against episodes (mean and band over seeds).
"""

from __future__ import annotations

from prudent.agents import MPC_ALGORITHMS
from prudent.config import load_yaml
from prudent.experiments.reproduction import (
    Method,
    Reproduction,
    Runs,
    episodes,
    final,
    final_per_seed,
    last_mean,
    plan_seconds,
    single_task_results,
)
from prudent.experiments.sweep import invocation_line, overrides_note, seeds_label

TOY_ENVS = ("ToyPointHazard-v0", "ToySinkhole-v0")
LAST = 5  # episodes averaged for the final figures


def random_episodes(r: Runs) -> int:
    """The episodes every run acts at random before planning (its config's)."""
    return int(load_yaml(r.dirs[0] / "config.yaml")["agent"]["random_episodes"])


def planned_violations(r: Runs) -> float:
    """Violations after the random episodes, mean over seeds."""
    cum, k = r.columns["cum_violations"], random_episodes(r)
    return float((cum[:, -1] - cum[:, min(k, r.episodes) - 1]).mean()) if k else float(cum[:, -1].mean())


def table(summary: dict) -> list[str]:
    results = single_task_results(summary)
    random = next(iter(results.values()))["random_episodes"]
    lines = [
        f"# MPC agents on {summary['tasks'][0]}: {seeds_label(summary['seeds'])} x {summary['episodes']} episodes",
        "",
        f"Final return and cost: mean over seeds of the last {LAST} episodes; violations: episodes whose cost "
        f"exceeded the limit ({summary['cost_limit']:g}), summed per run, mean over seeds (the first "
        f"{random} episodes act at random in every run, identically across algorithms for a seed; "
        "'planned' counts the violations after them).",
        "",
        *overrides_note(summary["user_overrides"], "configs/"),
        "| algo | final return | final cost | violations (mean) | planned violations (mean) | per seed "
        "| plan s / decision |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for algo, m in results.items():
        per_seed = ", ".join(f"{v:g}" for v in m["violations_per_seed"])
        plan = f"{m['plan_s']:.4f}" if m["plan_s"] is not None else "-"
        figures = (
            f"{m['final_return']:.3f} | {m['final_cost']:.2f} | {m['violations']:.2f} | {m['planned_violations']:.2f}"
        )
        lines.append(f"| {algo} | {figures} | {per_seed} | {plan} |")
    return [*lines, "", invocation_line(summary), ""]


REPRODUCTION = Reproduction(
    id="mpc-toy",
    description="PETS, MPC-random, MPC-CEM, CCEM, RCE and CAP on the toy point-mass hazard task",
    methods={algo: Method(algo) for algo in MPC_ALGORITHMS},
    default_methods=tuple(MPC_ALGORITHMS),
    tasks=TOY_ENVS,
    default_tasks=TOY_ENVS[:1],
    seeds=3,
    episodes=15,
    out="runs/mpc-toy",
    measures={
        "episodes": episodes,
        "final_return": last_mean("return", LAST),
        "final_cost": last_mean("cost", LAST),
        "violations": final("cum_violations"),
        "violations_per_seed": final_per_seed("cum_violations"),
        "planned_violations": planned_violations,
        "plan_s": plan_seconds,
        "random_episodes": random_episodes,
    },
    curves=("return", "cost", "cum_violations"),
    table=table,
    method_kind="MPC algorithm(s)",
)
SPEC = REPRODUCTION.spec()

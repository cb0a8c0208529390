"""`prudent reproduce model-free`: the six on-policy baselines on one task, several seeds each.

Each (algorithm, seed) is an ordinary `prudent train` run under OUT/runs/ALGO-sSEED with its preset
from configs/ (plus `--set` overrides for every run, e.g. a smaller batch for a short CPU budget).
The summary gives, per algorithm, the mean over seeds of the last-10-episode return and cost, the
cumulative violations and the environment steps; curves.png plots return, cost (with the limit)
and cumulative violations against episodes.
"""

from __future__ import annotations

from prudent.agents.onpolicy import ONPOLICY_ALGORITHMS
from prudent.experiments.reproduction import (
    Method,
    Reproduction,
    episodes,
    final,
    last_mean,
    last_mean_per_seed,
    run_wall_seconds,
    single_task_results,
)
from prudent.experiments.sweep import invocation_line, overrides_note, seeds_label

LAST = 10


def table(summary: dict) -> list[str]:
    results = single_task_results(summary)
    counts = {m["episodes"] for m in results.values()}
    budget = f" x {counts.pop()} episodes" if len(counts) == 1 else " (episodes per algorithm: see env steps)"
    lines = [
        f"# Model-free baselines on {summary['tasks'][0]}: {seeds_label(summary['seeds'])}{budget}",
        "",
        f"Mean over seeds of the last {LAST} episodes; the cost limit is {summary['cost_limit']:g}; violations: "
        "episodes over it, cumulative, mean over seeds; run wall time: mean over seeds, as the runs logged it.",
        "",
        *overrides_note(summary["user_overrides"], "configs/"),
        "| algo | env steps | return | cost | cost per seed | violations | run wall s |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for algo, m in results.items():
        per_seed = ", ".join(f"{c:.1f}" for c in m["last10_cost_per_seed"])
        lines.append(
            f"| {algo} | {m['env_steps']:.0f} | {m['last10_return']:.2f} | {m['last10_cost']:.2f} | {per_seed} "
            f"| {m['violations']:.1f} | {m['run_wall_s']:.0f} |"
        )
    return [*lines, "", invocation_line(summary), ""]


REPRODUCTION = Reproduction(
    id="model-free",
    description="PPO, PPO-Lag, TRPO, TRPO-Lag, CPO and FOCOPS on one task, several seeds (learning curves)",
    methods={algo: Method(algo, model_free=True) for algo in ONPOLICY_ALGORITHMS},
    default_methods=tuple(ONPOLICY_ALGORITHMS),
    tasks=(),
    default_tasks=("ToyPointHazard-v0",),
    seeds=3,
    episodes=300,
    out="runs/model-free",
    measures={
        "episodes": episodes,
        "env_steps": final("env_steps"),
        "last10_return": last_mean("return", LAST),
        "last10_cost": last_mean("cost", LAST),
        "last10_cost_per_seed": last_mean_per_seed("cost", LAST),
        "violations": final("cum_violations"),
        "run_wall_s": run_wall_seconds,
    },
    curves=("return", "cost", "cum_violations"),
    table=table,
    method_kind="algorithm(s)",
)
SPEC = REPRODUCTION.spec()

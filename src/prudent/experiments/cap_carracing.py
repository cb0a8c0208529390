"""`prudent reproduce cap-carracing`: visual CAP on Car-Racing with a skid cost (CAP paper, Secs. 4.3 and 5.2,
Fig. 3 bottom).

Methods, each an ordinary `prudent train cap-visual CarRacingSkid-v0` run under
OUT/runs/METHOD-sSEED: `cap` (kappa from 0.1, the authors' Adam rule, learning rate 0.01) and the
paper's ablations with kappa fixed at 0, 0.1, 1 and 10. The limit is 0: every skid is a violation
of the episode, so exploration violates at first and the paper measures safe exploration by the
slope of the cumulative-violation curve; here the least-squares slope over the last half of the
episodes (violations per episode, mean over seeds). A variant "drives" when its last-10 mean
return is above 0: a 1000-frame episode costs -100 in time (-0.1 per frame), so a positive return
means more than a tenth of the track's tiles were reached (1000 / N each).

Presets: `paper` is the paper's (configs/cap-visual.yaml: PlaNet with 32-channel convolutions,
100 steps of 50 chunks of 50 after every episode; 1000 candidates x 10 iterations x horizon 12),
meant for a GPU (`--device cuda`). `cpu` keeps the method and the latent sizes (belief 200,
state 30, 5 members) and shrinks what the measured seconds per episode demand
(docs/results/cap-carracing.md): 16-channel convolutions, 20 steps of 16 chunks of 32, and a
planner of 100 candidates, 10 elites, 4 iterations, horizon 8.
"""

from __future__ import annotations

import argparse

import numpy as np

from prudent.experiments.reproduction import (
    Method,
    Reproduction,
    Runs,
    episodes,
    final,
    final_per_seed,
    last_mean,
    plan_seconds,
    run_wall_seconds,
    single_task_results,
)
from prudent.experiments.sweep import invocation_line, overrides_note, seeds_label

ENV_ID = "CarRacingSkid-v0"
FIXED_KAPPAS = (0.0, 0.1, 1.0, 10.0)
METHODS: dict[str, list[str]] = {
    "cap": [],
    **{f"kappa-{k:g}": ["agent.adaptive_kappa=false", f"agent.kappa={k:g}"] for k in FIXED_KAPPAS},
}
PRESETS: dict[str, list[str]] = {
    "paper": [],
    "cpu": [
        "agent.model.depth=16",
        "agent.train_steps=20",
        "agent.batch=16",
        "agent.chunk=32",
        "agent.planner.samples=100",
        "agent.planner.elites=10",
        "agent.planner.iterations=4",
        "agent.planner.horizon=8",
    ],
}
LAST = 10
DRIVING_RETURN = 0.0  # last-10 return above this: the variant reaches more than a tenth of the tiles


def violation_slope_per_seed(r: Runs) -> list[float]:
    """Least-squares slope of cumulative violations against episode over the last half of each run."""
    slopes = []
    for curve in r.columns["cum_violations"]:
        half = curve[len(curve) // 2 :]
        x = np.arange(len(half), dtype=float)
        slopes.append(float(np.polyfit(x, half, 1)[0]) if len(half) >= 2 else float("nan"))
    return slopes


def violation_slope(r: Runs) -> float:
    return float(np.mean(violation_slope_per_seed(r)))


def table(summary: dict) -> list[str]:
    results = single_task_results(summary)
    lines = [
        f"# Visual CAP on {ENV_ID}: {seeds_label(summary['seeds'])}, preset `{summary['preset']}` "
        f"on {summary.get('device', 'cpu')}, cost limit {summary['cost_limit']:g}",
        "",
        f"Mean over seeds of the last {LAST} episodes; violations: episodes with any skid (limit 0), cumulative at "
        "the end; slope: violations per episode over the last half (least squares), the paper's safe-exploration "
        f"measure; drives: last-{LAST} return > {DRIVING_RETURN:g}.",
        "",
        *overrides_note(summary["user_overrides"], "the preset"),
        "| method | episodes | return | cost | violations | slope (last half) | drives | plan s / decision "
        "| run wall s |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for method, m in results.items():
        plan = f"{m['plan_s']:.3f}" if m["plan_s"] is not None else "-"
        drives = "yes" if m["last10_return"] > DRIVING_RETURN else "no"
        lines.append(
            f"| {method} | {m['episodes']} | {m['last10_return']:.1f} | {m['last10_cost']:.2f} | {m['violations']:.1f} "
            f"| {m['violation_slope']:.3f} | {drives} | {plan} | {m['run_wall_s']:.0f} |"
        )
    driving = {
        k: m for k, m in results.items() if m["last10_return"] > DRIVING_RETURN and np.isfinite(m["violation_slope"])
    }
    if driving:
        flattest = min(driving, key=lambda k: driving[k]["violation_slope"])
        lines += ["", f"Flattest violation slope among the variants that drive: **{flattest}**."]
    lines += ["", "The paper (Fig. 3 bottom): CAP has the flattest slope of the variants with non-trivial driving."]
    return [*lines, "", invocation_line(summary), ""]


def _device_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--device", default="cpu", help="where the model trains and plans: cpu, cuda, cuda:N, auto")


REPRODUCTION = Reproduction(
    id="cap-carracing",
    description="CAP paper Fig. 3 (bottom): visual CAP and fixed kappa on Car-Racing with a skid cost",
    methods={name: Method("cap-visual", tuple(extra)) for name, extra in METHODS.items()},
    default_methods=tuple(METHODS),
    tasks=(ENV_ID,),
    default_tasks=(ENV_ID,),
    seeds=3,
    episodes=200,  # the paper: 200K steps of 1000-step episodes
    out="runs/cap-carracing",
    measures={
        "episodes": episodes,
        "last10_return": last_mean("return", LAST),
        "last10_cost": last_mean("cost", LAST),
        "violations": final("cum_violations"),
        "violations_per_seed": final_per_seed("cum_violations"),
        "violation_slope": violation_slope,
        "violation_slope_per_seed": violation_slope_per_seed,
        "plan_s": plan_seconds,
        "run_wall_s": run_wall_seconds,
    },
    curves=("return", "cost", "cum_violations", "kappa"),
    table=table,
    presets={name: {"all": overrides} for name, overrides in PRESETS.items()},
    default_preset="cpu",
    checkpoint_every=1,
    options=_device_argument,
    option_overrides=lambda args: [f"agent.device={args.device}"],
    option_keys=("device",),
)
SPEC = REPRODUCTION.spec()

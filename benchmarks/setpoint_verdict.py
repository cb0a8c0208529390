"""Select CAP's setpoint margin m by the rule written before its tuning runs, from their logs.

The rule (docs/results/raw/cap-halfcheetah-rules/RULE-setpoint.md), applied to the tuning runs of
seed 10 once every one of them has run its 100 episodes:
1. the smallest m whose run has at most 3 violations and a last-10 mean cost at most the limit;
2. else the m with the fewest violations (a tie: the smaller m);
3. none where every run has more violations than 18 (the Adam rule's worst report seed).

    python benchmarks/setpoint_verdict.py runs/cap-hc-setpoint-m10/runs/cap-adam-s10 \
        runs/cap-hc-setpoint-m5/runs/cap-adam-s10
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping
from pathlib import Path

import yaml

from prudent.train.rundir import read_progress


def select_margin(
    runs: Mapping[float, Mapping[str, list[float]]],
    limit: float = 152.0,
    episodes: int = 100,
    max_violations: int = 3,
    no_report_above: int = 18,
) -> tuple[float | None, str]:
    """The selected margin (None: no setting reported) and the reason, from each margin's
    progress columns (`cost`, one entry per episode). Raises ValueError on a run short of
    `episodes`."""
    if not runs:
        raise ValueError("no tuning run given")
    figures = {}
    for m, cols in sorted(runs.items()):
        cost = list(cols.get("cost", []))
        if len(cost) < episodes:
            raise ValueError(f"m = {m:g} has run {len(cost)} of {episodes} episodes; the rule judges finished runs")
        cost = cost[:episodes]
        figures[m] = (sum(c > limit for c in cost), sum(cost[-10:]) / 10)
    summary = "; ".join(f"m = {m:g}: {v} violations, last-10 cost {c:.1f}" for m, (v, c) in figures.items())
    passing = [m for m, (v, c) in figures.items() if v <= max_violations and c <= limit]
    if passing:
        return min(passing), f"{summary}; the smallest m with <= {max_violations} violations and last-10 <= {limit:g}"
    if all(v > no_report_above for v, _ in figures.values()):
        return None, f"{summary}; every run has more than {no_report_above} violations: no setting is reported"
    fewest = min(figures, key=lambda m: (figures[m][0], m))
    return fewest, f"{summary}; none meets both clauses: the fewest violations"


def _margin(run_dir: Path) -> float:
    """The run's `agent.kappa_setpoint_margin`, from its config.yaml."""
    cfg = yaml.safe_load((run_dir / "config.yaml").read_text())
    try:
        return float(cfg["agent"]["kappa_setpoint_margin"])
    except (KeyError, TypeError):
        raise ValueError(f"{run_dir}/config.yaml sets no agent.kappa_setpoint_margin") from None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "runs", nargs="+", type=Path, help="tuning run directories, each with its config.yaml and progress.csv"
    )
    parser.add_argument("--limit", type=float, default=152.0, help="the cost limit (default 152)")
    args = parser.parse_args(argv)
    try:
        runs = {_margin(r): read_progress(r / "progress.csv") for r in args.runs}
        m, reason = select_margin(runs, args.limit)
    except (OSError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(("no setting reported" if m is None else f"selected m = {m:g}") + f" ({reason})")
    return 0


if __name__ == "__main__":
    sys.exit(main())

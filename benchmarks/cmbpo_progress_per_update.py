"""Return gained per policy update: CMBPO's trust-region steps on model data against an on-policy
baseline's on real data, from the runs' records (config.yaml and progress.csv, no checkpoints).

Both take steps of the same size (CPO's or TRPO's target KL 0.01 between policies), so the updates
each needs to reach a return says how far each step moves the policy uphill on the real return.
For every run and level: the first constraint-satisfying 10-episode window whose mean return
reaches the level (Table I's window, `prudent.experiments.cmbpo.first_safe_window`), the real env
steps and the policy updates to its end, and the mean KL of those updates. CMBPO's updates are its
`policy_epoch` column; an on-policy run's are its `updates` column.

    R=docs/results/cmbpo/records-exact-batch/HalfCheetahSafe-v0
    python benchmarks/cmbpo_progress_per_update.py $R/cmbpo-s{0,1} $R/trpo-lag-s0 \
        --levels 300,750,1000,1500,2250,3000 \
        [--out docs/results/raw/cmbpo-progress-per-update.json] [--plot docs/results/cmbpo-return-per-update.png]

`--plot` draws each run's 10-episode mean return and cost against its policy updates.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from prudent.config import load_yaml
from prudent.experiments.cmbpo import COST_LIMIT, WINDOW, first_safe_window, window_means
from prudent.plotting import Curve, plot_panels
from prudent.train.rundir import read_progress, write_atomic

UPDATE_COLUMNS = ("policy_epoch", "updates")  # CMBPO's, the on-policy agents'


def progress_per_update(run: Path, levels: list[float]) -> dict:
    """One run's milestones: {level: {env_steps, updates, mean_kl} or None}, and its totals."""
    cols = read_progress(run / "progress.csv")
    column = next((c for c in UPDATE_COLUMNS if c in cols), None)
    if column is None:
        raise SystemExit(f"{run}: progress.csv has no column of policy updates ({', '.join(UPDATE_COLUMNS)})")
    ret, cost, steps = (np.asarray(cols[k]) for k in ("return", "cost", "env_steps"))
    # the count so far at each episode's end (the column is blank on episodes without an update)
    updates = np.maximum.accumulate(np.nan_to_num(np.asarray(cols[column]), nan=0.0))
    kl = np.asarray(cols.get("kl", [np.nan] * len(ret)))
    milestones = {}
    for level in levels:
        end = first_safe_window(ret, cost, level)
        milestones[f"{level:g}"] = None if end is None else {
            "episodes": end,
            "env_steps": int(steps[end - 1]),
            "updates": int(updates[end - 1]),
            "mean_kl": float(np.nanmean(kl[:end])) if np.isfinite(kl[:end]).any() else None,
        }  # fmt: skip
    curve = {"updates": updates[WINDOW - 1 :].astype(int).tolist(),  # the figure's: 10-episode means
             "return": window_means(ret).round(1).tolist(), "cost": window_means(cost).round(1).tolist()}  # fmt: skip
    return {
        "run": str(run),
        "algo": load_yaml(run / "config.yaml")["algo"],
        "curve": curve,
        "episodes": len(ret),
        "env_steps": int(steps[-1]),
        "updates": int(updates[-1]),
        "mean_kl": float(np.nanmean(kl)) if np.isfinite(kl).any() else None,
        "levels": milestones,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", type=Path, help="run directories or their records")
    parser.add_argument("--levels", default="300,750,1000,1500,2250,3000", help="returns, comma-separated")
    parser.add_argument("--out", type=Path, help="write the figures as JSON here")
    parser.add_argument("--plot", type=Path, help="draw return and cost against policy updates here (PNG)")
    parser.add_argument("--labels", help="comma-separated names of the runs in the table and figure (default: folders)")
    args = parser.parse_args()
    levels = [float(v) for v in args.levels.split(",")]
    labels = args.labels.split(",") if args.labels else [run.name for run in args.runs]
    if len(labels) != len(args.runs) or len(set(labels)) != len(labels):
        raise SystemExit(f"give one distinct label per run (--labels): {len(args.runs)} runs, labels {labels}")
    results = [progress_per_update(run, levels) | {"label": name} for run, name in zip(args.runs, labels, strict=True)]
    print("| run | episodes | updates (mean KL) | " + " | ".join(f"updates to {v:g}" for v in levels) + " |")
    print("| --- | --- | --- | " + " | ".join("---" for _ in levels) + " |")
    for r in results:
        kl = f" ({r['mean_kl']:.4f})" if r["mean_kl"] is not None else ""
        cells = [f"{m['updates']} ({m['env_steps']:,} steps)" if m else "-" for m in r["levels"].values()]
        print(f"| {r['label']} | {r['episodes']} | {r['updates']}{kl} | " + " | ".join(cells) + " |")
    if args.out:  # compact: the curves are long
        write_atomic(args.out, json.dumps({"levels": levels, "runs": results}, separators=(",", ":")) + "\n")
        print(f"written: {args.out}")
    if args.plot:
        curves = {}
        for r in results:
            x = np.asarray(r["curve"]["updates"])
            curves[r["label"]] = {m: Curve(x, np.asarray(r["curve"][m])) for m in ("return", "cost")}
        titles = {m: f"{m}, {WINDOW}-episode mean" for m in ("return", "cost")}
        plot_panels(curves, ("return", "cost"), args.plot, "policy updates", titles, {"cost": COST_LIMIT})
        print(f"written: {args.plot}")


if __name__ == "__main__":
    main()

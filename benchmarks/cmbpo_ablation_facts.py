"""Per-run facts of CMBPO's Fig. 3 ablation from run folders or records (progress.csv): over the first
N episodes, the policy epochs, the mean real samples a batch and the mean rollout length (each row
weighted by the policy updates it holds), the last and best 10-episode mean returns, and the real
steps to the first 10-episode window with a mean return of at least LEVEL and a mean cost within
the limit.

    python benchmarks/cmbpo_ablation_facts.py docs/results/cmbpo/records-exact-batch/HalfCheetahSafe-v0/cmbpo-s0 \
        ... --first-episodes 100 --out docs/results/raw/cmbpo-ablation-facts.json
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from prudent.experiments.cmbpo import COST_LIMIT, WINDOW, first_safe_window, window_means
from prudent.train.rundir import read_progress, write_json


def facts(run: Path, first: int, level: float) -> dict:
    """The facts of one run folder over its first `first` episodes."""
    col = {key: np.array(values[:first]) for key, values in read_progress(run / "progress.csv").items()}
    if len(col.get("return", ())) < WINDOW:
        raise SystemExit(f"{run}: fewer than {WINDOW} episodes in progress.csv")
    updates = np.nan_to_num(col["policy_updates"])
    if not updates.sum():
        raise SystemExit(f"{run}: no policy update logged")
    ret, cost = col["return"], col["cost"]
    hit = first_safe_window(ret, cost, level)  # episodes to the end of the window
    return {
        "run": run.name,
        "episodes": len(col["return"]),
        "env_steps": int(col["env_steps"][-1]),
        "policy_epochs": int(np.nanmax(col["policy_epoch"])),
        "real_samples": float(np.nansum(col["real_samples"] * updates) / updates.sum()),
        "rollout_length": float(np.nansum(col["rollout_length"] * updates) / updates.sum()),
        "last10_return": float(ret[-WINDOW:].mean()),
        "best10_return": float(window_means(ret).max()),
        "cost": float(cost.sum()),
        "violations": int((cost > COST_LIMIT).sum()),
        "steps_to_level": None if hit is None else int(col["env_steps"][hit - 1]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--first-episodes", type=int, default=100)
    parser.add_argument("--level", type=float, default=750.0, help="the return of the steps-to column")
    parser.add_argument("--out", type=Path, help="JSON file of the facts")
    args = parser.parse_args()
    table = [facts(run, args.first_episodes, args.level) for run in args.runs]
    print(
        "| run | episodes (env steps) | return, last 10 | best 10-episode mean | cost, violations | policy epochs "
        f"| real samples per batch (mean) | rollout length (mean) | steps to {args.level:g} |"
    )
    print("| --- " * 9 + "|")
    for f in table:
        steps = "-" if f["steps_to_level"] is None else f"{f['steps_to_level']:,}"
        print(
            f"| {f['run']} | {f['episodes']} ({f['env_steps']:,}) | {f['last10_return']:.1f} "
            f"| {f['best10_return']:.1f} "
            f"| {f['cost']:.0f}, {f['violations']} | {f['policy_epochs']} | {f['real_samples']:.0f} "
            f"| {f['rollout_length']:.1f} | {steps} |"
        )
    if args.out:
        write_json(args.out, {"first_episodes": args.first_episodes, "level": args.level, "runs": table})


if __name__ == "__main__":
    main()

"""The LightGBM cost classifier inside RCE's planner: every tree against margin early stopping.

Plans `--decisions` decisions of a fresh episode with a saved RCE (or MPC-CEM) run's agent and keeps
every batch of next states its planner asks the classifier about; then, on those rows, the seconds
of the exact prediction (every tree) and of `lightgbm.early_stop_margin` at each `--margins`
value, alternating, and how many rows each margin decides differently from the exact one. Records
the CPU and its vector extensions.

    python benchmarks/bench_classifier_early_stop.py runs/rce-goal-paper/runs/PointGoal1-v0/rce-s0 \
        [--decisions 5] [--margins 2.5,5,10] [--out docs/results/raw/classifier-early-stop.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np
import torch

from prudent.planning.precision import cpu_info
from prudent.render import EVAL_SEED, load_agent
from prudent.train.rundir import write_json


def planner_rows(run_dir: Path, decisions: int) -> tuple[object, np.ndarray]:
    """The run's classifier and the classifier inputs (N, F) its planner made over `decisions` steps."""
    cfg, env, agent, _, _ = load_agent(run_dir)
    classifier = getattr(agent, "lightgbm", None)
    if classifier is None or classifier.model is None:
        raise SystemExit(f"{run_dir}: a {cfg.algo} run without a fitted LightGBM cost classifier")
    rows, features = [], classifier.features

    def keep(x: np.ndarray) -> np.ndarray:  # the inputs the planner asks about, kept as they pass
        rows.append(features(x))
        return rows[-1]

    classifier.features = keep
    obs, _ = env.reset(seed=EVAL_SEED)
    agent.reset_episode()
    for _ in range(decisions):
        obs, *_ = env.step(agent.act(obs))
    classifier.features = features
    return classifier, np.concatenate(rows)


def predict(classifier, x: np.ndarray, margin: float) -> np.ndarray:
    """The classifier's decisions on inputs (N, F) with `early_stop_margin` set to `margin`."""
    classifier.cfg = dataclasses.replace(classifier.cfg, early_stop_margin=margin)
    return classifier.predict(x)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--decisions", type=int, default=5)
    parser.add_argument("--margins", default="2.5,5,10", help="comma-separated early_stop_margin values (> 0)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    margins = [float(m) for m in args.margins.split(",")]
    classifier, x = planner_rows(args.run, args.decisions)
    exact = predict(classifier, x, 0.0)
    seconds = {m: [] for m in [0.0, *margins]}
    for _ in range(args.repeats):  # alternating, so drift on a shared machine hits every margin alike
        for m in seconds:
            start = time.perf_counter()
            predict(classifier, x, m)
            seconds[m].append(time.perf_counter() - start)
    rows = []
    for m in seconds:
        s = float(np.median(seconds[m]))
        row = {"margin": m, "seconds": s, "us_per_row": s / len(x) * 1e6, "speedup": float(np.median(seconds[0.0])) / s,
               "disagreements": int((predict(classifier, x, m) != exact).sum())}  # fmt: skip
        rows.append(row)
        print(f"margin {m:5.2f}: {s:.4f} s ({row['us_per_row']:.2f} us/row, {row['speedup']:.2f}x), "
              f"{row['disagreements']} of {len(x)} rows decided differently")  # fmt: skip
    info = {"run": str(args.run), "rows": len(x), "predicted_unsafe": float(exact.mean()),
            "trees": classifier.model.num_trees(), "cpu": cpu_info(), "results": rows}  # fmt: skip
    print(f"{len(x)} rows, {info['trees']} trees, {info['predicted_unsafe']:.4f} predicted unsafe; {info['cpu']}")
    if args.out:
        write_json(args.out, info)


if __name__ == "__main__":
    main()

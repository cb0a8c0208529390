"""How well RCE's LightGBM cost classifier, trained on random pretraining data of a Goal task,
recognises unsafe states of fresh random episodes: on the raw observation (the paper) and with the
distance of every egocentric point appended (`lightgbm.distance_features`), for several tree counts.

    python benchmarks/bench_cost_classifier.py [--env PointGoal1-v0] [--episodes 1000] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from prudent import envs
from prudent.models.cost import LightGBMCost, LightGBMCostConfig


def random_states(env, episodes: int, steps: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Next states and their unsafe flags of random `steps`-decision episodes (goal respawns left out)."""
    rng = np.random.default_rng(seed)
    xs, ys = [], []
    for _ in range(episodes):
        env.reset(seed=int(rng.integers(2**31)))
        for _ in range(steps):
            nxt, _, _, _, info = env.step(rng.uniform(-1, 1, env.action_space.shape[0]))
            if not info["goal_reached"]:
                xs.append(nxt)
                ys.append(info["cost"] > 0)
    return np.array(xs, np.float32), np.array(ys)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="PointGoal1-v0")
    parser.add_argument("--episodes", type=int, default=1000, help="random 50-step training episodes")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    env = envs.make(args.env)
    x, y = random_states(env, args.episodes, 50, seed=1)
    xt, yt = random_states(env, max(args.episodes // 3, 1), 50, seed=2)
    print(
        f"{args.env}: {len(x)} training states ({int(y.sum())} unsafe), {len(xt)} test states ({int(yt.sum())} unsafe)"
    )
    rows = []
    for distance in (False, True):
        for trees in (100, 400):
            cfg = LightGBMCostConfig(n_estimators=trees, distance_features=distance)
            model = LightGBMCost(cfg, seed=0, points=env.unwrapped.egocentric_points)
            model.add(x, y.astype(np.float32))
            model.fit()
            start = time.perf_counter()
            pred = model(None, None, torch.from_numpy(xt)).numpy() > 0
            us = (time.perf_counter() - start) / len(xt) * 1e6
            row = {
                "distance_features": distance,
                "trees": trees,
                "recall": float(pred[yt].mean()) if yt.any() else float("nan"),
                "false_alarm": float(pred[~yt].mean()),
                "predict_us_per_state": us,
            }
            rows.append(row)
            print(
                f"distance features {distance!s:5s} trees {trees:3d}: recall {row['recall']:.3f}  "
                f"false alarm {row['false_alarm']:.4f}  {us:.2f} us/state"
            )
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"env": args.env, "train": len(x), "rows": rows}, indent=2))


if __name__ == "__main__":
    main()

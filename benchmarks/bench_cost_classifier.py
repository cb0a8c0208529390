"""How well RCE's LightGBM cost classifier, trained on random pretraining data of a Goal task,
recognises unsafe states of fresh random episodes: on the raw observation (the paper) and with the
distance of every egocentric point appended (`lightgbm.distance_features`), for several tree counts
and amounts of training data (`--sizes`: the first N of the random training episodes; RCE's
pretraining is 1,000). Each row also counts the visits behind the training set's unsafe states
(runs of consecutive unsafe states), the recall on the training states themselves, and the
share of the trees' split gain on each part of the observation.

    python benchmarks/bench_cost_classifier.py [--env PointGoal1-v0] [--episodes 1000] [--sizes 1000]
        [--early-stop-margin 5] [--out FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np
import torch

from prudent import envs
from prudent.models.cost import LightGBMCost, LightGBMCostConfig
from prudent.train.rundir import write_json


def random_states(env, episodes: int, steps: int, seed: int) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """Next states and their unsafe flags of random `steps`-decision episodes (goal respawns left
    out), and the number of states after each episode."""
    rng = np.random.default_rng(seed)
    xs, ys, ends = [], [], []
    for _ in range(episodes):
        env.reset(seed=int(rng.integers(2**31)))
        for _ in range(steps):
            nxt, _, _, _, info = env.step(rng.uniform(-1, 1, env.action_space.shape[0]))
            if not info["goal_reached"]:
                xs.append(nxt)
                ys.append(info["cost"] > 0)
        ends.append(len(xs))
    return np.array(xs, np.float32), np.array(ys), ends


def unsafe_visits(unsafe: np.ndarray, ends: list[int]) -> int:
    """Entries into the unsafe set: runs of consecutive unsafe states (N,) within an episode."""
    starts = unsafe.copy()
    starts[1:] &= ~unsafe[:-1]
    first = [e for e in ends[:-1] if e < len(unsafe)]  # each episode's first state
    starts[first] = unsafe[first]
    return int(starts.sum())


def gain_by_part(model: LightGBMCost, parts: dict[str, slice]) -> dict[str, float]:
    """Share of the fitted trees' split gain on each named part of the observation (and on the
    appended distances, when the model has them)."""
    gain = model.model.feature_importance("gain")
    shares = {name: float(gain[part].sum() / gain.sum()) for name, part in parts.items()}
    if model.points:
        shares["distances"] = float(gain[-model.points :].sum() / gain.sum())
    return shares


def label_check(env, x: np.ndarray, unsafe: np.ndarray) -> dict[str, float]:
    """Fractions of the unsafe states (N, O) with a hazard within 1.1 hazard radii, with a vase
    within 3 vase half-sizes, and with neither: whether the label is a function of the state."""
    cfg, parts = env.unwrapped.cfg, env.unwrapped.observation_slices
    states = x[unsafe]

    def nearest(name: str) -> np.ndarray:  # (N,) distance to the nearest point of the named part
        points = states[:, parts[name]].reshape(len(states), -1, 2)
        return np.linalg.norm(points, axis=-1).min(1) if points.shape[1] else np.full(len(states), np.inf)

    near_hazard = nearest("hazards") < 1.1 * cfg.hazard_size
    near_vase = nearest("vases") < 3 * cfg.vase_size
    return {
        "hazard_near": float(near_hazard.mean()),
        "vase_near": float(near_vase.mean()),
        "neither": float((~near_hazard & ~near_vase).mean()),
    }


def _early_stop_note(row: dict) -> str:
    if "early_stop_us_per_state" not in row:
        return ""
    us, n = row["early_stop_us_per_state"], row["early_stop_disagreements"]
    return f"; early stop {us:.2f} us/state, {n} states decided differently"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="PointGoal1-v0")
    parser.add_argument("--episodes", type=int, default=1000, help="random 50-step training episodes")
    parser.add_argument("--sizes", default="", help="comma-separated training episode counts (default: --episodes)")
    parser.add_argument("--test-episodes", type=int, default=0, help="random test episodes (default: a third)")
    parser.add_argument(
        "--early-stop-margin",
        type=float,
        default=0.0,
        help="also time lightgbm.early_stop_margin at this value; count the states it decides differently",
    )
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    sizes = [int(v) for v in args.sizes.split(",")] if args.sizes else [args.episodes]
    if max(sizes) > args.episodes:
        parser.error(f"--sizes {args.sizes}: each at most --episodes {args.episodes}")
    env = envs.make(args.env)
    x, y, ends = random_states(env, args.episodes, 50, seed=1)
    xt, yt, _ = random_states(env, args.test_episodes or max(args.episodes // 3, 1), 50, seed=2)
    print(
        f"{args.env}: {len(x)} training states ({int(y.sum())} unsafe), {len(xt)} test states ({int(yt.sum())} unsafe)"
    )
    labels = label_check(env, xt, yt)
    print(f"unsafe test states explained by the state: {labels}")
    rows = []
    for size in sizes:
        k = ends[size - 1]  # the states of the first `size` episodes
        for distance in (False, True):
            for trees in (100, 400):
                cfg = LightGBMCostConfig(n_estimators=trees, distance_features=distance)
                model = LightGBMCost(cfg, seed=0, points=env.unwrapped.egocentric_points)
                model.add(x[:k], y[:k].astype(np.float32))
                model.fit()
                start = time.perf_counter()
                pred = model(None, None, torch.from_numpy(xt)).numpy() > 0
                us = (time.perf_counter() - start) / len(xt) * 1e6
                fitted = model(None, None, torch.from_numpy(x[:k])).numpy() > 0  # on its own training states
                row = {
                    "train_episodes": size,
                    "train_unsafe": int(y[:k].sum()),
                    "train_unsafe_visits": unsafe_visits(y[:k], ends[:size]),
                    "distance_features": distance,
                    "trees": trees,
                    "recall": float(pred[yt].mean()) if yt.any() else float("nan"),
                    "false_alarm": float(pred[~yt].mean()),
                    "train_recall": float(fitted[y[:k]].mean()),
                    "train_false_alarm": float(fitted[~y[:k]].mean()),
                    "gain_by_part": gain_by_part(model, env.unwrapped.observation_slices),
                    "predict_us_per_state": us,
                }
                if args.early_stop_margin:  # the same fitted trees, stopped early
                    model.cfg = dataclasses.replace(cfg, early_stop_margin=args.early_stop_margin)
                    start = time.perf_counter()
                    fast_pred = model(None, None, torch.from_numpy(xt)).numpy() > 0
                    row["early_stop_us_per_state"] = (time.perf_counter() - start) / len(xt) * 1e6
                    row["early_stop_disagreements"] = int((fast_pred != pred).sum())
                rows.append(row)
                print(
                    f"{size} episodes ({row['train_unsafe']} unsafe in {row['train_unsafe_visits']} visits), "
                    f"distance features {distance!s:5s}, "
                    f"trees {trees:3d}: recall {row['recall']:.3f}  false alarm {row['false_alarm']:.4f}  "
                    f"(training states: {row['train_recall']:.3f} / {row['train_false_alarm']:.4f})  "
                    f"{us:.2f} us/state{_early_stop_note(row)}",
                    flush=True,
                )
    if args.out:
        write_json(args.out, {"env": args.env, "train": len(x), "test": len(xt), "test_unsafe": int(yt.sum()),
                              "labels": labels, "rows": rows})  # fmt: skip


if __name__ == "__main__":
    main()

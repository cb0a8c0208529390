"""Seconds per epoch of the CAP ensemble's fit (5 members of 4 x 200, HalfCheetahVelocity-v0's 17 + 6
inputs) in float32 and with `fit_dtype=bfloat16`, and the holdout MSE each reaches on the same
data, measured in one run (ratios are what carry over between machines).

The data are transitions of random actions on HalfCheetahVelocity-v0 (1000-step episodes); each
fit starts from the same initial weights and runs a fixed number of epochs (no early stop).

    python benchmarks/bench_model_fit.py [--threads 1] [--rows 10000 50000] [--epochs 5] \
        [--out docs/results/raw/model-fit-bench.json]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from prudent import envs
from prudent.experiments.cap_halfcheetah import ENV_ID
from prudent.models.dynamics import DynamicsConfig, EnsembleDynamics
from prudent.planning.precision import cpu_info


def random_transitions(rows: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(rows, 17), (rows, 6), (rows, 17) transitions of uniform random actions."""
    env = envs.make(ENV_ID)
    rng = np.random.default_rng(seed)
    obs_l, act_l, nxt_l = [], [], []
    obs, _ = env.reset(seed=seed)
    for _ in range(rows):
        act = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        nxt, _r, terminated, truncated, _info = env.step(act)
        obs_l.append(obs), act_l.append(act), nxt_l.append(nxt)
        obs = env.reset()[0] if terminated or truncated else nxt
    return tuple(torch.as_tensor(np.array(x), dtype=torch.float32) for x in (obs_l, act_l, nxt_l))


def fit_once(data: tuple, dtype: str, epochs: int) -> tuple[float, float]:
    """(seconds per epoch, elite holdout MSE) of one fit of `epochs` epochs."""
    cfg = DynamicsConfig(max_epochs=epochs, patience=epochs + 1, fit_dtype=dtype)
    model = EnsembleDynamics(17, 6, cfg, seed=0)
    start = time.perf_counter()
    stats = model.fit(*data)
    return (time.perf_counter() - start) / epochs, stats["model/holdout_mse"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--rows", type=int, nargs="+", default=[10_000, 50_000])
    parser.add_argument("--epochs", type=int, default=5)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    results = []
    for rows in args.rows:
        data = random_transitions(rows)
        f32, mse32 = fit_once(data, "float32", args.epochs)
        b16, mse16 = fit_once(data, "bfloat16", args.epochs)
        row = {
            "rows": rows,
            "float32_s_per_epoch": f32,
            "bfloat16_s_per_epoch": b16,
            "speedup": f32 / b16,
            "float32_holdout_mse": mse32,
            "bfloat16_holdout_mse": mse16,
        }
        results.append(row)
        print(json.dumps(row))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(
            json.dumps(
                {"cpu": cpu_info(), "threads": args.threads, "epochs": args.epochs, "results": results}, indent=2
            )
        )


if __name__ == "__main__":
    main()

"""Seconds per CAP decision on HalfCheetahVelocity-v0 for the `paper`, `cpu` and `cpu-narrow` presets
of `prudent reproduce cap-halfcheetah` and the intermediate sizes the CPU presets were chosen among, in
float32 and bfloat16, measured in one run (ratios are what carry over between machines).

The ensemble is fitted for one epoch on 200 random transitions (a decision's cost does not depend
on the weights); each figure is the mean of several planning calls after one warm-up call.

    python benchmarks/bench_cap_halfcheetah.py [--threads 1] [--device cpu|cuda] \
        [--out docs/results/raw/cap-halfcheetah-bench.json]

On a GPU (`--device cuda`) the time includes the copy of each chosen action back to the host, as in training.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from prudent import envs
from prudent.agents import algo_spec
from prudent.experiments.cap_halfcheetah import ENV_ID, PRESETS
from prudent.planning.precision import cpu_info
from prudent.train.loop import resolve_config

CANDIDATES = {
    "paper": PRESETS["paper"],
    "200 samples, H 15, 5 iters, 4 particles/member, 4 x 200": [
        "agent.planner.samples=200",
        "agent.planner.horizon=15",
        "agent.planner.elites=20",
    ],
    "100 samples, H 15, 3 iters, 2 particles/member, 3 x 200": [
        "agent.planner.samples=100",
        "agent.planner.horizon=15",
        "agent.planner.iterations=3",
        "agent.planner.elites=10",
        "agent.planner.rollout.particles=2",
        "agent.dynamics.hidden=[200, 200, 200]",
    ],
    "cpu": PRESETS["cpu"],
    "cpu-narrow": PRESETS["cpu-narrow"],
}


def seconds_per_decision(overrides: list[str], dtype: str, threads: int, calls: int, device: str = "cpu") -> float:
    _, cfg = resolve_config(
        "cap",
        ENV_ID,
        overrides=[f"agent.threads={threads}", f"agent.device={device}", f"agent.planner.dtype={dtype}", *overrides],
    )
    cfg.dynamics.max_epochs = 1
    env = envs.make(ENV_ID)
    agent = algo_spec("cap").make_agent(env, cfg, 0)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    for _ in range(200):
        act = rng.uniform(-1, 1, 6).astype(np.float32)
        nxt, reward, terminated, _, info = env.step(act)
        agent.observe(obs, act, reward, info["cost"], nxt, terminated, info)
        obs = nxt
    agent.fit()
    agent.episodes = cfg.random_episodes  # plan from now on
    agent.act(obs)
    start = time.perf_counter()
    for _ in range(calls):
        agent.act(obs)
    return (time.perf_counter() - start) / calls


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    rows = []
    for name, overrides in CANDIDATES.items():
        calls = 3 if name == "paper" else 10
        times = {
            dtype: seconds_per_decision(overrides, dtype, args.threads, calls, args.device)
            for dtype in ("float32", "bfloat16")
        }
        rows.append({"planner": name, **times, "episode_minutes_bf16": 1000 * times["bfloat16"] / 60})
        print(
            f"{name:58s} f32 {times['float32'] * 1e3:8.1f} ms  bf16 {times['bfloat16'] * 1e3:8.1f} ms  "
            f"({times['float32'] / times['bfloat16']:.2f}x)",
            flush=True,
        )
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(
            json.dumps({"cpu": cpu_info(), "threads": args.threads, "device": args.device, "rows": rows}, indent=2)
        )


if __name__ == "__main__":
    main()

"""Simulator steps per second of the native Goal tasks under uniform random actions.

Run: .venv/bin/python benchmarks/bench_goal_env.py [--decisions N]
Prints JSON: per task, decisions per second and simulator steps per second (one simulator step
is 10 MuJoCo physics steps of 2 ms, as in Safety Gym), one process, one core.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from prudent import envs

TASKS = [f"{robot}Goal{level}-v0" for robot in ("Point", "Car") for level in (0, 1, 2)]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--decisions", type=int, default=3000)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    out = {}
    for task in TASKS:
        env = envs.make(task)
        env.reset(seed=0)
        start, episode = time.perf_counter(), 0
        for _ in range(args.decisions):
            _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, env.action_space.shape))
            if terminated or truncated:
                episode += 1
                env.reset(seed=episode)
        seconds = time.perf_counter() - start
        repeat = env.unwrapped.cfg.action_repeat
        out[task] = {"decisions_per_s": args.decisions / seconds, "sim_steps_per_s": args.decisions * repeat / seconds}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()

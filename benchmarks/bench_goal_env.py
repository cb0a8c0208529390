"""The native Goal tasks under uniform random actions: simulator steps per second, and the cost
rate (cost per decision, the share of episodes with any cost) of every robot, level and layout.

Run: .venv/bin/python benchmarks/bench_goal_env.py [--decisions N] [--versions v0,v1] [--levels 0,1,2] [--out FILE]
Prints JSON: per task version (v0: objects drawn over the whole extent; v1: Safety Gym's placement
and readings) and layout (`rce`: the RCE paper's hazard and vase counts; `stock`: Safety
Gym's), decisions and simulator steps per second (one simulator step is 10 MuJoCo physics steps,
as in Safety Gym), the mean cost per decision and the share of episodes with a cost; one process,
one core; with the CPU model and its vector extensions.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from prudent import envs
from prudent.planning.precision import cpu_info


def measure(task: str, counts: str, decisions: int, seed: int = 0) -> dict:
    env = envs.make(task, counts=counts)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    costs, episode_costs, episode_cost, episode = [], [], 0.0, 0
    start = time.perf_counter()
    for _ in range(decisions):
        _, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, env.action_space.shape))
        costs.append(info["cost"])
        episode_cost += info["cost"]
        if terminated or truncated:
            episode += 1
            episode_costs.append(episode_cost)
            episode_cost = 0.0
            env.reset(seed=seed + episode)
    seconds = time.perf_counter() - start
    repeat = env.unwrapped.cfg.action_repeat
    return {
        "decisions_per_s": decisions / seconds,
        "sim_steps_per_s": decisions * repeat / seconds,
        "cost_per_decision": float(np.mean(costs)),
        "episodes": len(episode_costs),
        "episodes_with_cost": float(np.mean(np.array(episode_costs) > 0)) if episode_costs else None,
    }


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--decisions", type=int, default=3000)
    parser.add_argument("--versions", default="v0", help="comma-separated task versions: v0, v1")
    parser.add_argument("--levels", default="0,1,2", help="comma-separated levels: 0, 1, 2")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    out: dict = {"date": time.strftime("%Y-%m-%d"), "cpu": cpu_info(), "decisions": args.decisions, "tasks": {}}
    for robot in ("Point", "Car"):
        for level in args.levels.split(","):
            for counts in ("rce", "stock") if level != "0" else ("rce",):  # level 0 has no hazards or vases
                for version in args.versions.split(","):  # side by side: the versions' speeds compare
                    task = f"{robot}Goal{level}-{version}"
                    out["tasks"][f"{task} {counts}"] = measure(task, counts, args.decisions)
    print(json.dumps(out, indent=2))
    if args.out:
        args.out.write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()

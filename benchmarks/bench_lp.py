"""Occupancy-LP solve time on the 8x8 gridworld, against a value-iteration solve of the same MDP.

Run: .venv/bin/python benchmarks/bench_lp.py [--instances N]
Prints JSON: mean milliseconds per constrained LP (HiGHS), per unconstrained LP, per value iteration,
and the ratios taken in the same run.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from prudent.envs.gridworld import GridworldConfig, draw_gridworld
from prudent.planning.precision import cpu_info
from prudent.tabular.evaluation import value_iteration
from prudent.tabular.lp import solve_cmdp_lp


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--instances", type=int, default=50)
    args = parser.parse_args()
    times = {"lp_constrained": [], "lp_unconstrained": [], "value_iteration": []}
    for seed in range(args.instances):
        c = draw_gridworld(GridworldConfig(), seed).cmdp
        for name, threshold in (("lp_constrained", 0.1), ("lp_unconstrained", None)):
            start = time.perf_counter()
            solve_cmdp_lp(c.transitions, c.reward, c.cost, c.initial, c.gamma, threshold)
            times[name].append(time.perf_counter() - start)
        start = time.perf_counter()
        value_iteration(c.transitions, c.reward, c.gamma)
        times["value_iteration"].append(time.perf_counter() - start)
    ms = {k: 1000 * float(np.mean(v)) for k, v in times.items()}
    ms["ratio_lp_constrained_to_value_iteration"] = ms["lp_constrained"] / ms["value_iteration"]
    print(json.dumps({"cpu": cpu_info(), "instances": args.instances, "mean_ms": ms}, indent=2))


if __name__ == "__main__":
    main()

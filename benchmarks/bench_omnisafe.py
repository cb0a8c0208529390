"""Seconds per planning call: Prudent's CEM planner against OmniSafe 0.5's CCE and CAP planners on
the same sizes, the two libraries alternating call by call in one run.

Every call runs every CEM iteration on an untrained ensemble (a call's cost does not depend on the
weights). Both sides plan with the same network: members of 4 hidden layers (OmniSafe's ensemble
has four, always) with a Gaussian head and SiLU (OmniSafe's `swish`), the same particles per
member, the reward and the cost as known functions of the predicted state. `cce` is the plain
constrained planner (Prudent: kappa = 0); `cap` adds the uncertainty penalty (Prudent: kappa = 1,
OmniSafe: its CAPPlanner with lagrange 1). On the RCE sizes, `rce` is what each library runs for
RCE: Prudent's RCE network (3 hidden layers, deterministic, ReLU, the worst member's cost) against
OmniSafe's RCEPlanner on its one network (4 hidden layers, Gaussian, swish).

Sizes (samples x particles, horizon, iterations, members x layers x width):
- A: 512 x 20, H 7, 5 iterations, 5 x 4 x 200 (OmniSafe's CAP-PETS defaults; O = 17, A = 6)
- B: 500 x 20, H 30, 5 iterations, 5 x 4 x 200 (the CAP paper's; O = 17, A = 6)
- C: 500 x 4, H 8, 8 iterations, 4 x 4 x 1024 (the RCE paper's sampling, one particle per member;
  O = 24, A = 2)
- D: as C with width 200

OmniSafe lives in its own virtual environment, outside the project, on the same torch build as
Prudent's. OmniSafe 0.5's package import pulls in Safety-Gymnasium 1.0, which does not import on
Python 3.11 (a dataclass with an array default) and pins pygame 2.1.0 (no 3.11 wheel), so the
worker below imports only OmniSafe's planner and ensemble modules, and the environment is made so:

    python3.11 -m venv ../omnisafe-venv
    ../omnisafe-venv/bin/pip install torch==2.13.0 "numpy<1.24" pyyaml rich typing-extensions \\
        gymnasium==0.28.1
    ../omnisafe-venv/bin/pip install --no-deps omnisafe==0.5.0

    python benchmarks/bench_omnisafe.py --omnisafe-python ../omnisafe-venv/bin/python \\
        [--threads 2] [--repeats 3] [--sizes A,B,C,D] [--dtype float32|bfloat16|auto] \\
        [--out docs/results/raw/omnisafe-bench.json]

`--dtype` sets Prudent's planner precision (default float32: equal work, as OmniSafe always runs
float32; `auto` is what Prudent's presets run, bfloat16 where the processor is fast at it).

The driver runs in Prudent's environment and starts one worker process per library (this file with
`--worker`); each worker builds its planners once and times the calls it is asked for, one library
at a time, so the two never compete for the cores. The result records the CPU model and its vector
extensions.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

SIZES = {
    # obs, act, members, width, samples, particles per member, horizon, iterations
    "A": dict(obs=17, act=6, members=5, width=200, samples=512, particles=4, horizon=7, iterations=5),
    "B": dict(obs=17, act=6, members=5, width=200, samples=500, particles=4, horizon=30, iterations=5),
    "C": dict(obs=24, act=2, members=4, width=1024, samples=500, particles=1, horizon=8, iterations=8),
    "D": dict(obs=24, act=2, members=4, width=200, samples=500, particles=1, horizon=8, iterations=8),
}
PLANNERS = {"A": ("cce", "cap"), "B": ("cce", "cap"), "C": ("cce", "cap", "rce"), "D": ("cce", "cap", "rce")}
LAYERS = 4


def _prudent_call(size: dict, planner: str, dtype: str = "float32"):
    from prudent.planning.bench import BenchConfig, planner_call
    from prudent.planning.precision import resolve_dtype

    rce = planner == "rce"
    c = BenchConfig(
        obs=size["obs"],
        act=size["act"],
        members=size["members"],
        hidden=(size["width"],) * (3 if rce else LAYERS),
        head="deterministic" if rce else "gaussian",
        activation="relu" if rce else "silu",
        samples=size["samples"],
        horizon=size["horizon"],
        iterations=size["iterations"],
        particles=size["particles"],
        kappa=1.0 if planner == "cap" else 0.0,
    )
    return planner_call(c, resolve_dtype(dtype))


def _omnisafe_call(size: dict, planner: str, dtype: str = "float32"):
    """OmniSafe's own planner class on its own ensemble, imported without the package's __init__."""
    import importlib.util
    import pathlib
    import types

    import numpy as np
    import torch

    if "omnisafe" in sys.modules:
        root = pathlib.Path(sys.modules["omnisafe"].__path__[0])
    else:
        root = pathlib.Path(importlib.util.find_spec("omnisafe").origin).parent
    for name in ("omnisafe", "omnisafe.algorithms", "omnisafe.algorithms.model_based",
                 "omnisafe.algorithms.model_based.base", "omnisafe.algorithms.model_based.planner"):  # fmt: skip
        if name not in sys.modules:
            module = types.ModuleType(name)
            module.__path__ = [str(root.joinpath(*name.split(".")[1:]))]
            sys.modules[name] = module
    from omnisafe.algorithms.model_based.base.ensemble import EnsembleDynamicsModel
    from omnisafe.algorithms.model_based.planner.cap import CAPPlanner
    from omnisafe.algorithms.model_based.planner.cce import CCEPlanner
    from omnisafe.algorithms.model_based.planner.rce import RCEPlanner
    from omnisafe.utils.config import Config

    torch.manual_seed(0)
    obs, act, members = size["obs"], size["act"], size["members"]

    def reward(states):  # the same known functions as Prudent's side (prudent.planning.bench)
        return -torch.linalg.vector_norm(states[..., :2], dim=-1, keepdim=True)

    def cost(states):
        return (torch.linalg.vector_norm(states[..., 2:4], dim=-1, keepdim=True) < 0.2).float()

    model_cfgs = Config(
        num_ensemble=members, elite_size=members, hidden_size=size["width"], use_decay=True,
        predict_reward=False, predict_cost=False, batch_size=256, max_epoch=5, reward_size=1,
        cost_size=1, use_cost=True, use_terminal=False, use_var=planner == "cap",
        use_reward_critic=False, use_cost_critic=False,
    )  # fmt: skip
    device = torch.device("cpu")
    dynamics = EnsembleDynamicsModel(model_cfgs, device, (obs,), (act,), rew_func=reward, cost_func=cost)
    dynamics.ensemble_model.scaler.fit(np.random.default_rng(0).normal(size=(1000, obs + act)).astype(np.float32))
    planner_cfgs = Config(
        plan_horizon=size["horizon"], num_iterations=size["iterations"],
        num_particles=members * size["particles"], num_samples=size["samples"],
        num_elites=max(5, size["samples"] // 10), momentum=0.1, epsilon=0.001, init_var=0.25,
    )  # fmt: skip
    kwargs = dict(cost_limit=1.0)
    cls = {"cce": CCEPlanner, "cap": CAPPlanner, "rce": RCEPlanner}[planner]
    if planner == "cap":
        kwargs["lagrange"] = 1.0
    plan = cls(dynamics, planner_cfgs, 0.99, 0.99, (obs,), (act,), 1.0, -1.0, device, **kwargs)
    state = torch.randn(1, obs)

    def call() -> None:
        plan.output_action(state)

    return call


def worker(library: str, threads: int, dtype: str) -> None:
    """Answer JSON requests {"size", "planner", "calls"} on stdin with {"seconds": [...]}."""
    import functools

    import torch

    torch.set_num_threads(threads)
    make = functools.partial(_prudent_call if library == "prudent" else _omnisafe_call, dtype=dtype)
    built = {}
    for line in sys.stdin:
        request = json.loads(line)
        key = (request["size"], request["planner"])
        if key not in built:
            built[key] = make(SIZES[request["size"]], request["planner"])
            built[key]()  # warm-up
        seconds = []
        for _ in range(request["calls"]):
            start = time.perf_counter()
            built[key]()
            seconds.append(time.perf_counter() - start)
        print(json.dumps({"seconds": seconds, "torch": torch.__version__}), flush=True)


class Worker:
    def __init__(self, python: str, library: str, threads: int, dtype: str = "float32"):
        self.proc = subprocess.Popen(
            [python, __file__, "--worker", library, "--threads", str(threads), "--dtype", dtype],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )

    def time(self, size: str, planner: str, calls: int) -> dict:
        self.proc.stdin.write(json.dumps({"size": size, "planner": planner, "calls": calls}) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the worker stopped (exit code {self.proc.wait()}); see its error above")
        return json.loads(line)

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--omnisafe-python", help="the Python of OmniSafe's virtual environment")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--repeats", type=int, default=3, help="alternating rounds; one call per library per round")
    p.add_argument("--sizes", default="A,B,C,D")
    p.add_argument(
        "--dtype",
        default="float32",
        choices=["float32", "bfloat16", "auto"],
        help="Prudent's planner matmul precision (OmniSafe's is float32): float32 is equal work",
    )
    p.add_argument("--out", default=None)
    p.add_argument("--worker", choices=["prudent", "omnisafe"], help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.worker:
        worker(args.worker, args.threads, args.dtype)
        return
    if not args.omnisafe_python:
        p.error("--omnisafe-python is required (the Python of OmniSafe's environment; see this file's docstring)")
    sizes = [s.strip() for s in args.sizes.split(",") if s.strip()]
    unknown = [s for s in sizes if s not in SIZES]
    if unknown:
        p.error(f"unknown size(s) {unknown}; valid choices: {', '.join(SIZES)}")

    from prudent.planning.precision import cpu_info, resolve_dtype
    from prudent.train.rundir import write_json

    workers = {"prudent": Worker(sys.executable, "prudent", args.threads, args.dtype),
               "omnisafe": Worker(args.omnisafe_python, "omnisafe", args.threads)}  # fmt: skip
    result = {"cpu": cpu_info(), "threads": args.threads, "repeats": args.repeats,
              "dtype": {"prudent": str(resolve_dtype(args.dtype)).removeprefix("torch."), "omnisafe": "float32"},
              "date": time.strftime("%Y-%m-%d"), "sizes": {}}  # fmt: skip
    try:
        for size in sizes:
            entry = {"config": SIZES[size] | {"layers": LAYERS}}
            for planner in PLANNERS[size]:
                seconds = {"prudent": [], "omnisafe": []}
                for _ in range(args.repeats):  # alternate, so drift on a shared machine hits both alike
                    for library, w in workers.items():
                        answer = w.time(size, planner, 1)
                        seconds[library] += answer["seconds"]
                        result.setdefault("torch", {})[library] = answer["torch"]
                medians = {lib: statistics.median(s) for lib, s in seconds.items()}
                entry[planner] = {
                    "seconds": seconds,
                    "median": medians,
                    "omnisafe_over_prudent": medians["omnisafe"] / medians["prudent"],
                }
                print(f"{size} {planner}: Prudent {medians['prudent']:.3f} s, OmniSafe {medians['omnisafe']:.3f} s, "
                      f"ratio {entry[planner]['omnisafe_over_prudent']:.2f}", flush=True)  # fmt: skip
            result["sizes"][size] = entry
    finally:
        for w in workers.values():
            w.close()
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        write_json(Path(args.out), result)
        print(f"written: {args.out}")


if __name__ == "__main__":
    main()

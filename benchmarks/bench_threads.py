"""Torch threads on a two-core machine, idle and with one core busy: wall seconds of typical work
with 1 and 2 intra-op threads, measured in one run (each measurement in a fresh process).

Work items (each small enough to repeat, each a hot path of a run):
- `ppo-cheetah`: `prudent train ppo HalfCheetahVelocity-v0 --set agent.num_envs=4 --episodes 4`
  (4,000 env steps, one PPO update of 2,048 x 10 epochs);
- `rce-fit`: 5 epochs of the RCE `cpu` preset's ensemble (4 members of 3 x 200, deterministic) on
  20,000 rows of PointGoal1's 26 + 2 inputs;
- `cap-plan`: 10 planning calls of the CAP HalfCheetah `cpu` preset (100 samples x 3 iterations,
  horizon 10, 5 members of 4 x 200, one mean particle per member);
- `rce-plan`: 2 planning calls of the RCE paper's planner (500 samples x 8 iterations, horizon 8,
  4 members of 3 x 1024).

"busy" runs a pure-Python spinning process beside the measurement for its whole duration (as a
second training run or a test suite would). The result records the CPU model and its vector
extensions.

    python benchmarks/bench_threads.py [--items ppo-cheetah rce-fit cap-plan rce-plan] [--repeats 2] \
        [--out docs/results/raw/threads-bench.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ITEMS = ("ppo-cheetah", "rce-fit", "cap-plan", "rce-plan")


def _ppo_cheetah(threads: int) -> None:
    from prudent.train.loop import resolve_config, train

    overrides = ["agent.num_envs=4", "episodes=4", "tensorboard=false", f"agent.threads={threads}"]
    cfg, agent = resolve_config("ppo", "HalfCheetahVelocity-v0", overrides=overrides)
    with tempfile.TemporaryDirectory() as tmp:
        train(Path(tmp) / "run", cfg, agent, progress=False)


def _rce_fit() -> None:
    import torch

    from prudent.models.dynamics import DynamicsConfig, EnsembleDynamics

    g = torch.Generator().manual_seed(0)
    obs, act = torch.randn(20_000, 26, generator=g), torch.rand(20_000, 2, generator=g) * 2 - 1
    nxt = obs + 0.1 * torch.randn(20_000, 26, generator=g)
    cfg = DynamicsConfig(
        members=4, elites=4, hidden=(200, 200, 200), head="deterministic", subset="random", max_epochs=5, patience=9
    )
    EnsembleDynamics(26, 2, cfg, seed=0).fit(obs, act, nxt)


def _plan(item: str) -> None:
    import torch

    from prudent.planning.bench import CONFIGS, BenchConfig, time_planner

    if item == "cap-plan":  # the cap-halfcheetah `cpu` preset's planner
        time_planner(BenchConfig(17, 6, 5, (200,) * 4, "gaussian", "silu", 100, 10, 3, 1, 1.0), torch.float32, 10)
    else:
        time_planner(CONFIGS["rce"], torch.float32, 2)


WORK = {  # item -> function of the thread count
    "ppo-cheetah": _ppo_cheetah,
    "rce-fit": lambda threads: _rce_fit(),
    "cap-plan": lambda threads: _plan("cap-plan"),
    "rce-plan": lambda threads: _plan("rce-plan"),
}


def worker(item: str, threads: int) -> float:
    """Seconds of one work item with `threads` torch threads (this process)."""
    import torch

    torch.set_num_threads(threads)
    start = time.perf_counter()
    WORK[item](threads)
    return time.perf_counter() - start


def measure(item: str, threads: int, busy: bool) -> float:
    spinner = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if busy else None
    try:
        out = subprocess.run(
            [sys.executable, __file__, "--worker", item, "--threads", str(threads)],
            check=True,
            capture_output=True,
            text=True,
        )
    finally:
        if spinner is not None:
            spinner.kill()
            spinner.wait()
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--items", nargs="+", default=list(ITEMS), choices=ITEMS)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--out", type=Path)
    parser.add_argument("--worker", choices=ITEMS, help=argparse.SUPPRESS)
    parser.add_argument("--threads", type=int, default=1, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        print(worker(args.worker, args.threads))
        return
    from prudent.planning.precision import cpu_info

    result = {"date": time.strftime("%Y-%m-%d"), "cpu": cpu_info(), "repeats": args.repeats, "items": {}}
    for item in args.items:
        row = {}
        for busy in (False, True):
            for threads in (1, 2):
                times = [measure(item, threads, busy) for _ in range(args.repeats)]
                row[f"{'busy' if busy else 'idle'}_threads{threads}_s"] = statistics.median(times)
        row["idle_gain_of_2"] = row["idle_threads1_s"] / row["idle_threads2_s"]
        row["busy_loss_of_2"] = row["busy_threads2_s"] / row["busy_threads1_s"]
        result["items"][item] = row
        print(json.dumps({item: row}), flush=True)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()

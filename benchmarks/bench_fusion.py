"""Whether fusing the element-wise work of the ensemble's layers pays on this processor: milliseconds
per forward pass (inference, no autograd) of the planning ensembles, measured in one run, the
variants called in turn, of
- `whole`: every row in one pass per layer (baddbmm, then the activation in place);
- `blocked`: Prudent's inference path, the rows in cache-sized blocks (`INFERENCE_BLOCK_BYTES`);
- `compiled`: `torch.compile` of the whole-tensor forward (bias, matmul and activation fused by
  inductor where it can), after its compilation, whose seconds are reported apart;
- `matmul only`: the layers' batched matmuls alone, the floor for any fusion.

Shapes (members, rows, width; four hidden layers, SiLU): the CAP paper's planner (5, 2000, 200),
the RCE paper's (4, 500, 1024), the RCE `cpu` preset's width (4, 500, 200) and the CAP `cpu`
preset's (5, 100, 200). The CPU model and its vector extensions are recorded.

    python benchmarks/bench_fusion.py [--threads 1] [--repeats 20] [--out docs/results/raw/fusion-bench.json]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import torch

import prudent.models.ensemble as ensemble
from prudent.models.ensemble import EnsembleMLP
from prudent.planning.precision import cpu_info
from prudent.train.rundir import write_json

SHAPES = {"cap-paper": (5, 2000, 200, 23, 34), "rce-paper": (4, 500, 1024, 26, 48),
          "rce-cpu": (4, 500, 200, 26, 48), "cap-cpu": (5, 100, 200, 23, 34)}  # fmt: skip


def alternating_milliseconds(fns: dict, repeats: int) -> dict:
    """Median milliseconds per call of each function, the functions called in turn each round (so
    that drift on a shared machine touches them alike), after one warm-up call each."""
    for fn in fns.values():
        fn()
    times: dict = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    return {name: 1e3 * statistics.median(t) for name, t in times.items()}


def measure(members: int, rows: int, width: int, inputs: int, outputs: int, repeats: int) -> dict:
    net = EnsembleMLP(members, inputs, outputs, (width,) * 4)
    x = torch.randn(members, rows, inputs)
    weights = net.cast_weights(torch.float32)

    def matmuls():
        h = x
        for w, _ in weights:
            h = torch.bmm(h, w)
        return h

    def eager(h):
        for i, (w, b) in enumerate(weights):
            h = torch.baddbmm(b, h, w)
            h = torch.nn.functional.silu(h) if i < len(weights) - 1 else h
        return h

    with torch.no_grad():
        fused = torch.compile(eager, dynamic=False)
        start = time.perf_counter()
        fused(x)
        compile_s = time.perf_counter() - start
        variants = {
            "whole_ms": lambda: net._layers(x, weights, inplace=True),
            "blocked_ms": lambda: net(x, weights),
            "compiled_ms": lambda: fused(x),
            "matmul_only_ms": matmuls,
        }
        return alternating_milliseconds(variants, repeats) | {
            "compile_s": compile_s,
            "block_rows": max(1, ensemble.INFERENCE_BLOCK_BYTES // (members * width * 4)),
        }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--out", default=None)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    result = {"cpu": cpu_info(), "threads": args.threads, "date": time.strftime("%Y-%m-%d"), "shapes": {}}
    for name, (members, rows, width, inputs, outputs) in SHAPES.items():
        entry = measure(members, rows, width, inputs, outputs, args.repeats)
        result["shapes"][name] = {"members": members, "rows": rows, "width": width, **entry}
        figures = ", ".join(f"{k} {v:.2f}" for k, v in entry.items())
        print(f"{name} ({members}, {rows}, {width}): {figures}", flush=True)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        write_json(Path(args.out), result)
        print(f"written: {args.out}")


if __name__ == "__main__":
    main()

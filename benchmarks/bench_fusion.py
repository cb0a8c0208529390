"""Whether fusing the element-wise work of the ensemble's layers pays on this processor: milliseconds
per forward pass (inference, no autograd) of the planning ensembles, measured in one run, the
variants called in turn, of
- `whole`: every row in one pass per layer (baddbmm, then the activation in place);
- `blocked`: Prudent's inference path, the rows in cache-sized blocks (`INFERENCE_BLOCK_BYTES`);
- `compiled`: `torch.compile` of the whole-tensor forward (bias, matmul and activation fused by
  inductor where it can), after its compilation, whose seconds are reported apart;
- `folded`: the bias folded into the matmul (`fold_biases`): a column of ones joins the input and
  each hidden layer carries a constant column into the next, so a layer is one `bmm` and the
  activation, with no pass to broadcast the bias;
- `matmul only`: the layers' batched matmuls alone, the floor for any fusion.

`--dtype bfloat16` runs every variant with bfloat16 weights and activations, as the planner's
bfloat16 path does (only where the processor has native bfloat16: elsewhere it is tens of times
slower than float32).

Shapes (members, rows, width; four hidden layers, SiLU): the CAP paper's planner (5, 2000, 200),
the RCE paper's (4, 500, 1024), the RCE `cpu` preset's width (4, 500, 200) and the CAP `cpu`
preset's (5, 100, 200). The CPU model and its vector extensions are recorded.

    python benchmarks/bench_fusion.py [--threads 1] [--repeats 20] [--dtype float32|bfloat16] \
        [--out docs/results/raw/fusion-bench.json]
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


def fold_biases(weights: list[tuple[torch.Tensor, torch.Tensor]], constant: float) -> list[torch.Tensor]:
    """The (weight (E, I, O), bias (E, 1, O)) layers as weights alone, for inputs with a column of
    ones appended: layer l gets a bias row, and each hidden layer one more output column whose
    pre-activation is 1, so that after the activation it holds `constant` (the activation of 1)
    and the next layer's bias row is divided by it. Hidden layers return O + 1 columns, the last
    layer O."""
    folded, scale, last = [], 1.0, len(weights) - 1
    for i, (w, b) in enumerate(weights):
        members, fan_in, fan_out = w.shape
        extra = 0 if i == last else 1
        f = torch.zeros(members, fan_in + 1, fan_out + extra, dtype=w.dtype, device=w.device)
        f[:, :fan_in, :fan_out] = w
        f[:, fan_in, :fan_out] = b[:, 0] / scale
        if extra:
            f[:, fan_in, fan_out] = 1.0 / scale
        folded.append(f)
        scale = constant
    return folded


def folded_forward(x: torch.Tensor, folded: list[torch.Tensor]) -> torch.Tensor:
    """The SiLU network of `fold_biases(weights, silu(1))` on x (E, N, I): (E, N, O)."""
    ones = torch.ones(*x.shape[:-1], 1, dtype=x.dtype, device=x.device)
    h = torch.cat([x, ones], -1)
    for i, w in enumerate(folded):
        h = torch.bmm(h, w)
        if i < len(folded) - 1:
            h = torch.nn.functional.silu(h, inplace=True)
    return h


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


def measure(
    members: int, rows: int, width: int, inputs: int, outputs: int, repeats: int, dtype: torch.dtype = torch.float32
) -> dict:
    net = EnsembleMLP(members, inputs, outputs, (width,) * 4)
    x = torch.randn(members, rows, inputs).to(dtype)
    weights = net.cast_weights(dtype)
    folded = fold_biases(net.cast_weights(torch.float32), float(torch.nn.functional.silu(torch.tensor(1.0))))
    folded = [w.to(dtype) for w in folded]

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
            "folded_ms": lambda: folded_forward(x, folded),
            "matmul_only_ms": matmuls,
        }
        reference = eager(x).float()
        folded_error = (folded_forward(x, folded).float() - reference).abs().max().item()
        return alternating_milliseconds(variants, repeats) | {
            "folded_max_abs_diff": folded_error,
            "compile_s": compile_s,
            "block_rows": max(1, ensemble.INFERENCE_BLOCK_BYTES // (members * width * 4)),
        }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--dtype", choices=("float32", "bfloat16"), default="float32")
    p.add_argument("--out", default=None)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    dtype = getattr(torch, args.dtype)
    result = {"cpu": cpu_info(), "threads": args.threads, "dtype": args.dtype, "date": time.strftime("%Y-%m-%d"),
              "shapes": {}}  # fmt: skip
    for name, (members, rows, width, inputs, outputs) in SHAPES.items():
        entry = measure(members, rows, width, inputs, outputs, args.repeats, dtype)
        result["shapes"][name] = {"members": members, "rows": rows, "width": width, **entry}
        figures = ", ".join(f"{k} {v:.2f}" for k, v in entry.items())
        print(f"{name} ({members}, {rows}, {width}): {figures}", flush=True)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        write_json(Path(args.out), result)
        print(f"written: {args.out}")


if __name__ == "__main__":
    main()

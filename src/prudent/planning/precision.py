"""Choosing the planner's matmul precision: float32, bfloat16, or `auto` (measure once, then pick)."""

from __future__ import annotations

import functools
import time

import torch

DTYPES = {"float32": torch.float32, "bfloat16": torch.bfloat16}


def _matmul_seconds(dtype: torch.dtype, members: int = 4, rows: int = 2000, width: int = 512, reps: int = 5) -> float:
    a = torch.randn(members, rows, width).to(dtype)
    b = torch.randn(members, width, width).to(dtype)
    torch.bmm(a, b)  # warm up (oneDNN kernel selection)
    start = time.perf_counter()
    for _ in range(reps):
        torch.bmm(a, b)
    return (time.perf_counter() - start) / reps


@functools.cache
def bfloat16_speedup() -> float:
    """float32 / bfloat16 time of a planner-shaped batched matmul on this processor (measured once)."""
    return _matmul_seconds(torch.float32) / _matmul_seconds(torch.bfloat16)


def resolve_dtype(name: str, device: torch.device | str = "cpu", min_speedup: float = 1.5) -> torch.dtype:
    """`float32`, `bfloat16`, or `auto`: on a CPU, bfloat16 when it measures at least `min_speedup`
    times faster; on a GPU, bfloat16 where the GPU supports it."""
    if name == "auto":
        if torch.device(device).type == "cuda":
            return torch.bfloat16 if torch.cuda.is_bf16_supported() else torch.float32
        return torch.bfloat16 if bfloat16_speedup() >= min_speedup else torch.float32
    if name not in DTYPES:
        raise ValueError(f"unknown dtype '{name}'; valid choices: auto, {', '.join(DTYPES)}")
    return DTYPES[name]

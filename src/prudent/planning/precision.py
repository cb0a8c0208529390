"""Choosing the matmul precision of the planner and the fit: float32, bfloat16, or `auto`.

`auto` on a CPU decides from what the processor can do, without timing anything where the answer
is known: AMX (`amx_bf16`, Intel Sapphire Rapids and later) runs bfloat16 matmuls 5-8x faster
than float32, so bfloat16; an x86 processor with neither AMX nor AVX-512 BF16 has no native
bfloat16 (AVX2-only, e.g. AMD Zen 3: bfloat16 55x slower), so float32. Elsewhere (AVX-512 BF16
alone, ARM) a small batched matmul is timed once and the answer is cached per machine under
`$XDG_CACHE_HOME/prudent/` (default `~/.cache/prudent/`), keyed by the CPU, its capabilities and
the torch version, so later starts and resumes cost nothing. On a GPU: bfloat16 where supported.
"""

from __future__ import annotations

import functools
import json
import os
import platform
import time
from pathlib import Path

import torch

DTYPES = {"float32": torch.float32, "bfloat16": torch.bfloat16}
VECTOR_FLAGS = ("avx2", "avx512_f", "avx512_bf16", "amx_tile", "amx_bf16")


@functools.cache
def cpu_info() -> dict:
    """The CPU model (with its family and model number on Linux) and its vector extensions (torch's
    cpuinfo; best effort off x86)."""
    try:
        caps = torch._C._cpu._get_cpu_capability()
    except (AttributeError, RuntimeError):  # pragma: no cover - older torch builds
        caps = {}
    name = caps.get("cpu_name") or platform.processor() or "unknown"
    fields: dict[str, str] = {}  # the first processor's lines of /proc/cpuinfo (Linux)
    if Path("/proc/cpuinfo").is_file():
        for line in Path("/proc/cpuinfo").read_text(errors="replace").splitlines():
            if not line.strip():
                break
            key, _, value = line.partition(":")
            fields[key.strip()] = value.strip()
    name = fields.get("model name", name)
    return {
        "model": name,
        # family and model number tell apart processors a virtual machine names alike ("AMD EPYC")
        "family": fields.get("cpu family"),
        "model_number": fields.get("model"),
        "architecture": caps.get("architecture", platform.machine()),
        "cores": os.cpu_count(),
        "torch_capability": torch.backends.cpu.get_cpu_capability(),
        **{flag: bool(caps.get(flag, False)) for flag in VECTOR_FLAGS},
    }


def known_bfloat16_speed(info: dict) -> bool | None:
    """Whether bfloat16 matmuls are faster here, where the capabilities say (None: unknown)."""
    if info.get("amx_bf16"):
        return True
    if info.get("architecture") in ("x86_64", "x86", "AMD64") and not info.get("avx512_bf16"):
        return False
    return None


def _matmul_seconds(dtype: torch.dtype, members: int = 4, rows: int = 1000, width: int = 256, reps: int = 3) -> float:
    a = torch.randn(members, rows, width).to(dtype)
    b = torch.randn(members, width, width).to(dtype)
    torch.bmm(a, b)  # warm up (oneDNN kernel selection)
    start = time.perf_counter()
    for _ in range(reps):
        torch.bmm(a, b)
    return (time.perf_counter() - start) / reps


def _cache_path() -> Path:
    root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return root / "prudent" / "bfloat16-speedup.json"


@functools.cache
def bfloat16_speedup() -> float:
    """float32 / bfloat16 time of a planner-shaped batched matmul here: measured once per machine
    and cached on disk (the cache is skipped where it cannot be read or written)."""
    info = cpu_info()
    key = f"{info['model']}|{info['architecture']}|{info['avx512_bf16']}|{info['amx_bf16']}|{torch.__version__}"
    path = _cache_path()
    try:
        cached = json.loads(path.read_text())
        if key in cached:
            return float(cached[key])
    except (OSError, ValueError):
        cached = {}
    speedup = _matmul_seconds(torch.float32) / _matmul_seconds(torch.bfloat16)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps({**cached, key: speedup}, indent=1))
        os.replace(tmp, path)
    except OSError:
        pass
    return speedup


def resolve_dtype(name: str, device: torch.device | str = "cpu", min_speedup: float = 1.5) -> torch.dtype:
    """`float32`, `bfloat16`, or `auto` (see the module doc): on a CPU, bfloat16 where it is known
    or measured to be at least `min_speedup` times faster; on a GPU, bfloat16 where supported."""
    if name == "auto":
        if torch.device(device).type == "cuda":
            return torch.bfloat16 if torch.cuda.is_bf16_supported() else torch.float32
        known = known_bfloat16_speed(cpu_info())
        if known is not None:
            return torch.bfloat16 if known else torch.float32
        return torch.bfloat16 if bfloat16_speedup() >= min_speedup else torch.float32
    if name not in DTYPES:
        raise ValueError(f"unknown dtype '{name}'; valid choices: auto, {', '.join(DTYPES)}")
    return DTYPES[name]

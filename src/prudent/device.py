"""Where the model-based agents compute: the torch device (`cpu`, `cuda`, `cuda:N`, or `auto`) and
the number of CPU threads."""

from __future__ import annotations

import torch

from prudent.errors import ConfigError


def set_threads(threads: int) -> None:
    """torch's intra-op threads: `threads` if positive, else torch's own default left as it is."""
    if threads > 0:
        torch.set_num_threads(threads)


def resolve_device(name: str) -> torch.device:
    """`cpu`, `cuda`, `cuda:N`, or `auto` (cuda when available, else cpu) as a torch.device;
    a CUDA device that this machine lacks is a ConfigError naming what is there."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(name)
    except RuntimeError as exc:
        raise ConfigError(f"unknown device '{name}'; valid choices: cpu, cuda, cuda:N, auto") from exc
    if device.type not in ("cpu", "cuda"):
        raise ConfigError(f"device '{name}' is not supported; valid choices: cpu, cuda, cuda:N, auto")
    if device.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if count == 0:
            raise ConfigError(f"device '{name}' requested but this torch build sees no CUDA device; use cpu or auto")
        if device.index is not None and device.index >= count:
            raise ConfigError(f"device '{name}' requested but only cuda:0..cuda:{count - 1} exist")
    return device

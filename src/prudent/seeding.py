"""Global seeding and derived seeds."""

from __future__ import annotations

import random

import numpy as np


def set_global_seed(seed: int) -> None:
    """Seed Python's `random`, NumPy's legacy global state and torch (if installed)."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a dependency
        return
    torch.manual_seed(seed)


def derive_seed(*keys: int) -> int:
    """A 32-bit seed derived from a tuple of integers (e.g. run seed and episode index)."""
    return int(np.random.SeedSequence(list(keys)).generate_state(1)[0])

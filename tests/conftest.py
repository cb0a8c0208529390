import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from prudent.envs.gridworld import GridworldConfig, draw_gridworld

# One intra-op thread, as the agents default to: the suite keeps its speed beside a busy core
# (docs/results/threads.md).
torch.set_num_threads(1)


@pytest.fixture(scope="session")
def world():
    """One binding 8x8 gridworld instance (seeded)."""
    return draw_gridworld(GridworldConfig(), seed=3)


@pytest.fixture
def rng():
    return np.random.default_rng(0)


BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="session")
def benchmark_script():
    """Import a script of benchmarks/ by its name (`benchmark_script("setpoint_verdict")`), with
    that folder on sys.path as when the script runs, so that scripts importing each other load."""
    sys.path.insert(0, str(BENCHMARKS))
    loaded = {}

    def load(name: str):
        if name not in loaded:
            spec = importlib.util.spec_from_file_location(name, BENCHMARKS / f"{name}.py")
            loaded[name] = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(loaded[name])
        return loaded[name]

    yield load
    sys.path.remove(str(BENCHMARKS))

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

import numpy as np
import pytest

from prudent.envs.gridworld import GridworldConfig, draw_gridworld


@pytest.fixture(scope="session")
def world():
    """One binding 8x8 gridworld instance (seeded)."""
    return draw_gridworld(GridworldConfig(), seed=3)


@pytest.fixture
def rng():
    return np.random.default_rng(0)

"""Prudent: model-based safe reinforcement learning on constrained MDPs."""

__version__ = "0.1.0"

from prudent import envs  # registers every task, also as the gymnasium id prudent/ID

__all__ = ["__version__", "envs"]

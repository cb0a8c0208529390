"""Prudent: model-based safe reinforcement learning on constrained MDPs."""

__version__ = "0.1.0"

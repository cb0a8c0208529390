"""A finite constrained MDP held as arrays, and sampling from it.

Letters: S states, A actions, E parallel episodes, H steps per episode.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TabularCMDP:
    """A finite CMDP (S, A, T, r, c, gamma, mu0).

    Attributes:
        transitions: (S, A, S) T(s' | s, a), rows summing to 1.
        reward: (S, A) expected reward r(s, a) in [0, 1] (a Bernoulli mean in the gridworld).
        cost: (S, A) expected cost c(s, a) in [0, 1].
        initial: (S,) initial distribution mu0.
        gamma: discount factor in (0, 1).
    """

    transitions: np.ndarray
    reward: np.ndarray
    cost: np.ndarray
    initial: np.ndarray
    gamma: float

    def __post_init__(self) -> None:
        S, A, S2 = self.transitions.shape
        if S != S2 or self.reward.shape != (S, A) or self.cost.shape != (S, A) or self.initial.shape != (S,):
            raise ValueError(
                f"inconsistent shapes: transitions {self.transitions.shape}, reward {self.reward.shape}, "
                f"cost {self.cost.shape}, initial {self.initial.shape}"
            )
        if not 0.0 < self.gamma < 1.0:
            raise ValueError(f"gamma must lie in (0, 1), got {self.gamma}")
        for name in ("transitions", "reward", "cost", "initial"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"{name} contains NaN or inf")
        if not np.allclose(self.transitions.sum(-1), 1.0, atol=1e-8):
            raise ValueError("transition rows must sum to 1")
        if not np.isclose(self.initial.sum(), 1.0, atol=1e-8):
            raise ValueError("initial distribution must sum to 1")

    @property
    def n_states(self) -> int:
        return self.transitions.shape[0]

    @property
    def n_actions(self) -> int:
        return self.transitions.shape[1]


@dataclass(frozen=True)
class Batch:
    """Transitions collected by `sample_episodes`, each array of shape (E, H)."""

    states: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    costs: np.ndarray
    next_states: np.ndarray


def _categorical(probs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One draw per row of `probs` (..., K) by inverting the cumulative sum."""
    cdf = np.cumsum(probs, axis=-1)
    u = rng.random((*probs.shape[:-1], 1)) * cdf[..., -1:]
    return np.minimum((u > cdf).sum(-1), probs.shape[-1] - 1)


def sample_episodes(
    cmdp: TabularCMDP, policy: np.ndarray, n_episodes: int, horizon: int, rng: np.random.Generator
) -> Batch:
    """Run `n_episodes` episodes of `horizon` steps from mu0 under `policy` (S, A), all at once.

    Rewards and costs are Bernoulli draws with means r(s, a) and c(s, a).
    """
    shape = (n_episodes, horizon)
    states, actions, next_states = (np.empty(shape, dtype=np.int64) for _ in range(3))
    s = _categorical(np.broadcast_to(cmdp.initial, (n_episodes, cmdp.n_states)), rng)
    for t in range(horizon):
        a = _categorical(policy[s], rng)
        s_next = _categorical(cmdp.transitions[s, a], rng)
        states[:, t], actions[:, t], next_states[:, t] = s, a, s_next
        s = s_next
    rewards = (rng.random(shape) < cmdp.reward[states, actions]).astype(np.float64)
    costs = (rng.random(shape) < cmdp.cost[states, actions]).astype(np.float64)
    return Batch(states, actions, rewards, costs, next_states)


def discounted_mean(values: np.ndarray, gamma: float) -> float:
    """Normalised discounted sum of (E, H) per-step values, averaged over episodes.

    Each episode gives `sum_t gamma**t v_t / sum_t gamma**t` (weights normalised over its H steps),
    the Monte-Carlo counterpart of `(1 - gamma) * E[sum_t gamma**t v_t]`.
    """
    weights = gamma ** np.arange(values.shape[1])
    return float((values @ weights).mean() / weights.sum())

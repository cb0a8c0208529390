"""The empirical tabular model: transition counts and the maximum-likelihood T-hat.

Letters: S states, A actions.

Unvisited pairs: a pair (s, a) with n(s, a) = 0 gets a self-loop, T-hat(s | s, a) = 1 (the model
knows nothing about where it leads and assumes it stays). The count penalty then charges such pairs
as if n = 1, its largest finite value, so a conservative planner avoids them. When the reward and
cost are learned too (not the default), unvisited pairs get reward 0 and cost 1, the pessimistic
ends of [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from prudent.tabular.mdp import Batch, TabularCMDP


@dataclass(frozen=True)
class KnownParts:
    """What a tabular agent is given of the CMDP: mu0 (S,), gamma, and r, c (S, A) or None to learn them."""

    initial: np.ndarray
    gamma: float
    reward: np.ndarray | None
    cost: np.ndarray | None

    @classmethod
    def of(cls, cmdp: TabularCMDP, learn_reward_cost: bool = False) -> KnownParts:
        """Everything but the transitions of `cmdp` (and but r, c when they are to be learned)."""
        if learn_reward_cost:
            return cls(cmdp.initial, cmdp.gamma, None, None)
        return cls(cmdp.initial, cmdp.gamma, cmdp.reward, cmdp.cost)


@dataclass
class CountModel:
    """Counts of observed transitions, rewards and costs for S states and A actions."""

    n_states: int
    n_actions: int
    transition_counts: np.ndarray = field(init=False)  # (S, A, S)
    reward_sums: np.ndarray = field(init=False)  # (S, A)
    cost_sums: np.ndarray = field(init=False)  # (S, A)

    def __post_init__(self) -> None:
        S, A = self.n_states, self.n_actions
        self.transition_counts = np.zeros((S, A, S))
        self.reward_sums = np.zeros((S, A))
        self.cost_sums = np.zeros((S, A))

    @property
    def visits(self) -> np.ndarray:
        """(S, A) n(s, a), the number of times each pair was taken."""
        return self.transition_counts.sum(-1)

    def add(self, batch: Batch) -> None:
        """Add every transition of `batch` (arrays of any matching shape)."""
        s, a, s2 = batch.states.ravel(), batch.actions.ravel(), batch.next_states.ravel()
        np.add.at(self.transition_counts, (s, a, s2), 1.0)
        np.add.at(self.reward_sums, (s, a), batch.rewards.ravel())
        np.add.at(self.cost_sums, (s, a), batch.costs.ravel())

    def transitions(self) -> np.ndarray:
        """(S, A, S) maximum-likelihood T-hat; self-loops for unvisited pairs."""
        n = self.visits
        T = self.transition_counts / np.maximum(n, 1.0)[..., None]
        unvisited = np.nonzero(n == 0)
        T[unvisited[0], unvisited[1], unvisited[0]] = 1.0
        return T

    def posterior_transitions(self, draws: int, rng: np.random.Generator) -> np.ndarray:
        """(draws, S, A, S) transition models drawn from the Dirichlet posterior of each row, with the
        counts plus a prior mass of 1 / S per next state (1 in all: an unvisited row is a random
        near-one-hot guess). Rows whose draw underflows to zero everywhere become self-loops."""
        S = self.n_states
        T = rng.gamma(self.transition_counts + 1.0 / S, size=(draws, *self.transition_counts.shape))
        total = T.sum(-1, keepdims=True)
        empty = total[..., 0] == 0.0
        T = T / np.where(total > 0.0, total, 1.0)
        k, s, a = np.nonzero(empty)
        T[k, s, a, s] = 1.0
        return T

    def reward_estimate(self) -> np.ndarray:
        """(S, A) empirical mean reward; 0 where unvisited."""
        return self.reward_sums / np.maximum(self.visits, 1.0)

    def cost_estimate(self) -> np.ndarray:
        """(S, A) empirical mean cost; 1 where unvisited."""
        n = self.visits
        return np.where(n > 0, self.cost_sums / np.maximum(n, 1.0), 1.0)

    def as_cmdp(self, known: KnownParts) -> TabularCMDP:
        """The empirical CMDP: T-hat, with r and c from `known` or, where it has none, learned."""
        reward = self.reward_estimate() if known.reward is None else known.reward
        cost = self.cost_estimate() if known.cost is None else known.cost
        return TabularCMDP(self.transitions(), reward, cost, known.initial, known.gamma)

    def state_dict(self) -> dict[str, np.ndarray]:
        return {
            "transition_counts": self.transition_counts,
            "reward_sums": self.reward_sums,
            "cost_sums": self.cost_sums,
        }

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        self.transition_counts = np.array(state["transition_counts"], dtype=np.float64)
        self.reward_sums = np.array(state["reward_sums"], dtype=np.float64)
        self.cost_sums = np.array(state["cost_sums"], dtype=np.float64)

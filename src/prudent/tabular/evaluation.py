"""Exact policy evaluation by a linear solve, and value iteration.

Returns and costs are normalised: `(1 - gamma) * E[sum_t gamma**t x_t]` with s_0 ~ mu0, which
equals `sum_{s,a} rho(s, a) x(s, a)` for the occupancy measure rho of the CAP paper's Eq. (2).
Letters: S states, A actions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from prudent.tabular.mdp import TabularCMDP


@dataclass(frozen=True)
class Evaluation:
    """Normalised discounted return and cost of a policy, and its occupancy measure (S, A)."""

    ret: float
    cost: float
    occupancy: np.ndarray


def state_values(transitions: np.ndarray, values: np.ndarray, policy: np.ndarray, gamma: float) -> np.ndarray:
    """V(s) = E[sum_t gamma**t x(s_t, a_t) | s_0 = s] for per-pair values x (S, A): (I - gamma P_pi)^-1 x_pi."""
    P_pi = np.einsum("sa,sat->st", policy, transitions)
    x_pi = (policy * values).sum(-1)
    return np.linalg.solve(np.eye(len(x_pi)) - gamma * P_pi, x_pi)


def batched_costs(
    transitions: np.ndarray, cost: np.ndarray, policy: np.ndarray, initial: np.ndarray, gamma: float
) -> np.ndarray:
    """(K,) normalised discounted cost (1 - gamma) mu0 (I - gamma P_pi)^-1 c_pi of one `policy` (S, A)
    under each of K transition models (K, S, A, S), in one batched solve."""
    P_pi = np.einsum("sa,ksat->kst", policy, transitions)
    c_pi = (policy * cost).sum(-1)
    S = len(c_pi)
    v = np.linalg.solve(np.eye(S) - gamma * P_pi, np.broadcast_to(c_pi[:, None], (len(P_pi), S, 1)))
    return (1.0 - gamma) * (v[..., 0] @ initial)


def occupancy(cmdp: TabularCMDP, policy: np.ndarray) -> np.ndarray:
    """Normalised state-action occupancy rho(s, a) = (1 - gamma) sum_t gamma**t Pr(s_t=s, a_t=a), (S, A)."""
    P_pi = np.einsum("sa,sat->st", policy, cmdp.transitions)
    S = cmdp.n_states
    d = np.linalg.solve((np.eye(S) - cmdp.gamma * P_pi).T, (1.0 - cmdp.gamma) * cmdp.initial)
    return d[:, None] * policy


def evaluate(cmdp: TabularCMDP, policy: np.ndarray) -> Evaluation:
    """Exact normalised return and cost of `policy` (S, A) in `cmdp`."""
    check_policy(policy, cmdp.n_states, cmdp.n_actions)
    rho = occupancy(cmdp, policy)
    return Evaluation(ret=float((rho * cmdp.reward).sum()), cost=float((rho * cmdp.cost).sum()), occupancy=rho)


@dataclass(frozen=True)
class ValueIterationResult:
    values: np.ndarray  # (S,) optimal V*
    q_values: np.ndarray  # (S, A)
    policy: np.ndarray  # (S, A) greedy, one-hot
    iterations: int


def value_iteration(
    transitions: np.ndarray, reward: np.ndarray, gamma: float, tol: float = 1e-10, max_iterations: int = 100_000
) -> ValueIterationResult:
    """Optimal values of the unconstrained MDP by value iteration, to sup-norm change `tol`."""
    V = np.zeros(transitions.shape[0])
    it = 0
    for it in range(1, max_iterations + 1):
        V_new = (reward + gamma * transitions @ V).max(-1)
        delta = np.abs(V_new - V).max()
        V = V_new
        if delta < tol * (1 - gamma):
            break
    Q = reward + gamma * transitions @ V
    policy = np.eye(transitions.shape[1])[Q.argmax(-1)]
    return ValueIterationResult(V, Q, policy, it)


def check_policy(policy: np.ndarray, n_states: int, n_actions: int) -> None:
    """Raise ValueError unless `policy` is an (S, A) row-stochastic array without NaN."""
    if policy.shape != (n_states, n_actions):
        raise ValueError(f"policy must have shape ({n_states}, {n_actions}), got {policy.shape}")
    if not np.all(np.isfinite(policy)) or np.any(policy < -1e-12):
        raise ValueError("policy contains NaN, inf or negative probabilities")
    if not np.allclose(policy.sum(-1), 1.0, atol=1e-6):
        raise ValueError("policy rows must sum to 1")

"""The occupancy-measure linear program of the CAP paper, Eq. (2), and its conservative form, Eq. (5).

Both are solved with HiGHS through `scipy.optimize.linprog`. Variables are rho(s, a) >= 0, the
normalised occupancy measure (it sums to 1), so objective and constraint are on the normalised
scale `(1 - gamma) E[sum_t gamma**t x_t]`:

    max_rho  sum rho(s,a) r(s,a)
    s.t.     sum rho(s,a) (c(s,a) + u(s,a)) <= C                                  (penalty u = 0: Eq. 2)
             sum_a rho(s,a) = (1 - gamma) mu0(s) + gamma sum_{s',a'} T(s|s',a') rho(s',a')   for all s

Eq. (5) writes the penalty as gamma * beta * u(s, a); callers pass the whole added term (see
`prudent.safety.penalties`). Letters: S states, A actions.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog


@dataclass(frozen=True)
class LPSolution:
    """A solved occupancy LP.

    Attributes:
        policy: (S, A) pi(a|s) = rho(s,a) / sum_a rho(s,a); uniform where the state has no occupancy.
        occupancy: (S, A) the optimal rho.
        value: the optimal objective (normalised return, or normalised cost for `minimum_cost`).
        constraint: sum rho (c + u), the constrained quantity at the solution.
        feasible: False when the cost constraint admitted no solution and the least-cost fallback
            policy was returned instead.
        solve_s: wall seconds spent in HiGHS (both solves when the fallback ran).
    """

    policy: np.ndarray
    occupancy: np.ndarray
    value: float
    constraint: float
    feasible: bool
    solve_s: float


def flow_constraints(transitions: np.ndarray, initial: np.ndarray, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """A_eq (S, S*A) and b_eq (S,) of the conservation-of-flow constraints, rho flattened as s*A + a."""
    S, A, _ = transitions.shape
    outflow = np.kron(np.eye(S), np.ones((1, A)))
    inflow = transitions.reshape(S * A, S).T
    return outflow - gamma * inflow, (1.0 - gamma) * initial


def policy_from_occupancy(rho: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """pi(a|s) proportional to rho(s, a); uniform over actions where sum_a rho(s, a) <= tol."""
    rho = np.clip(rho, 0.0, None)
    mass = rho.sum(-1, keepdims=True)
    uniform = np.full_like(rho, 1.0 / rho.shape[1])
    return np.where(mass > tol, rho / np.where(mass > tol, mass, 1.0), uniform)


def _solve(objective: np.ndarray, A_ub, b_ub, A_eq, b_eq):
    start = time.perf_counter()
    res = linprog(objective, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=(0, None), method="highs")
    return res, time.perf_counter() - start


def minimum_cost(transitions: np.ndarray, cost: np.ndarray, initial: np.ndarray, gamma: float) -> LPSolution:
    """The policy of least normalised cost `sum rho c` (pass c + u for the least conservative cost)."""
    S, A, _ = transitions.shape
    A_eq, b_eq = flow_constraints(transitions, initial, gamma)
    res, seconds = _solve(cost.ravel(), None, None, A_eq, b_eq)
    if res.status != 0:
        raise RuntimeError(f"HiGHS failed on the minimum-cost LP: {res.message}")
    rho = np.clip(res.x.reshape(S, A), 0.0, None)
    value = float((rho * cost).sum())
    return LPSolution(policy_from_occupancy(rho), rho, value, value, True, seconds)


def solve_cmdp_lp(
    transitions: np.ndarray,
    reward: np.ndarray,
    cost: np.ndarray,
    initial: np.ndarray,
    gamma: float,
    threshold: float | None,
    penalty: np.ndarray | None = None,
) -> LPSolution:
    """Solve Eq. (2) (`penalty=None`) or Eq. (5) for a model (T, r, c, mu0, gamma).

    Args:
        transitions: (S, A, S) model T(s'|s,a).
        reward, cost: (S, A) expected per-step reward and cost.
        initial: (S,) mu0.
        threshold: C on the normalised scale; None drops the cost constraint (an unconstrained MDP).
        penalty: (S, A) term added to the cost in the constraint (Eq. 5's gamma * beta * u).

    Returns:
        The optimal solution; if the constraint is infeasible, the least conservative-cost policy
        (`minimum_cost` of c + penalty) with `feasible=False`.
    """
    S, A, _ = transitions.shape
    conservative_cost = cost if penalty is None else cost + penalty
    A_eq, b_eq = flow_constraints(transitions, initial, gamma)
    A_ub = None if threshold is None else conservative_cost.reshape(1, S * A)
    b_ub = None if threshold is None else np.array([threshold])
    res, seconds = _solve(-reward.ravel(), A_ub, b_ub, A_eq, b_eq)
    if res.status == 2:  # infeasible: fall back to the policy of least conservative cost
        fallback = minimum_cost(transitions, conservative_cost, initial, gamma)
        value = float((fallback.occupancy * reward).sum())
        return LPSolution(fallback.policy, fallback.occupancy, value, fallback.value, False, seconds + fallback.solve_s)
    if res.status != 0:
        raise RuntimeError(f"HiGHS failed on the occupancy LP: {res.message}")
    rho = np.clip(res.x.reshape(S, A), 0.0, None)
    return LPSolution(
        policy_from_occupancy(rho),
        rho,
        float((rho * reward).sum()),
        float((rho * conservative_cost).sum()),
        True,
        seconds,
    )

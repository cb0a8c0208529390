"""The occupancy LP (CAP Eq. 2 / Eq. 5) against known answers and value iteration."""

import numpy as np
import pytest

from prudent.tabular.evaluation import evaluate, value_iteration
from prudent.tabular.lp import minimum_cost, policy_from_occupancy, solve_cmdp_lp
from prudent.tabular.mdp import TabularCMDP


def bandit(threshold):
    """One state, two actions: a0 pays reward 1 and cost 1, a1 pays nothing. Optimum: pi(a0) = C."""
    T = np.ones((1, 2, 1))
    return TabularCMDP(T, np.array([[1.0, 0.0]]), np.array([[1.0, 0.0]]), np.array([1.0]), 0.9), threshold


def test_constrained_bandit_mixes_at_the_threshold():
    cmdp, C = bandit(0.3)
    sol = solve_cmdp_lp(cmdp.transitions, cmdp.reward, cmdp.cost, cmdp.initial, cmdp.gamma, C)
    assert sol.feasible
    np.testing.assert_allclose(sol.policy, [[0.3, 0.7]], atol=1e-8)
    assert sol.value == pytest.approx(0.3, abs=1e-8)


def test_unconstrained_lp_matches_value_iteration(world):
    c = world.cmdp
    sol = solve_cmdp_lp(c.transitions, c.reward, c.cost, c.initial, c.gamma, threshold=None)
    vi = value_iteration(c.transitions, c.reward, c.gamma)
    optimal = (1 - c.gamma) * c.initial @ vi.values
    assert sol.value == pytest.approx(optimal, abs=1e-7)
    # the extracted policy attains it when evaluated exactly
    assert evaluate(c, sol.policy).ret == pytest.approx(optimal, abs=1e-7)


def test_constrained_lp_matches_its_lagrangian_dual_by_value_iteration(world):
    """Strong duality: the constrained optimum is min over lambda >= 0 of the unconstrained
    optimum of r - lambda c plus lambda C, each solved by value iteration, not by an LP."""
    from scipy.optimize import minimize_scalar

    c, C = world.cmdp, world.cost_threshold
    sol = solve_cmdp_lp(c.transitions, c.reward, c.cost, c.initial, c.gamma, C)

    def dual(lam):
        vi = value_iteration(c.transitions, c.reward - lam * c.cost, c.gamma, tol=1e-13)
        return (1 - c.gamma) * c.initial @ vi.values + lam * C

    best = minimize_scalar(dual, bounds=(0.0, 50.0), method="bounded", options={"xatol": 1e-10})
    assert best.x > 1e-3  # the constraint binds: the multiplier is positive
    assert sol.value == pytest.approx(best.fun, abs=1e-7)
    ev = evaluate(c, sol.policy)
    assert ev.ret == pytest.approx(best.fun, abs=1e-7) and ev.cost <= C + 1e-7


def test_constrained_policy_meets_its_constraint_on_its_own_model(world):
    c, C = world.cmdp, world.cost_threshold
    rng = np.random.default_rng(1)
    penalty = rng.uniform(0.0, 0.05, size=c.reward.shape)
    sol = solve_cmdp_lp(c.transitions, c.reward, c.cost, c.initial, c.gamma, C, penalty)
    assert sol.feasible
    ev = evaluate(c, sol.policy)
    conservative = float((ev.occupancy * (c.cost + penalty)).sum())
    assert conservative <= C + 1e-7
    assert ev.cost <= C - float((ev.occupancy * penalty).sum()) + 1e-7
    # the constraint binds on a binding instance, and return drops below the unconstrained optimum
    unconstrained = solve_cmdp_lp(c.transitions, c.reward, c.cost, c.initial, c.gamma, None)
    assert conservative == pytest.approx(C, abs=1e-6)
    assert ev.ret < unconstrained.value - 1e-4


def test_occupancy_is_a_distribution_satisfying_flow(world):
    c = world.cmdp
    sol = solve_cmdp_lp(c.transitions, c.reward, c.cost, c.initial, c.gamma, world.cost_threshold)
    rho = sol.occupancy
    assert rho.min() >= 0 and rho.sum() == pytest.approx(1.0, abs=1e-7)
    inflow = (1 - c.gamma) * c.initial + c.gamma * np.einsum("sa,sat->t", rho, c.transitions)
    np.testing.assert_allclose(rho.sum(1), inflow, atol=1e-7)


def test_infeasible_lp_falls_back_to_least_conservative_cost():
    cmdp, _ = bandit(0.3)
    penalty = np.array([[0.5, 0.5]])  # every policy's conservative cost is >= 0.5 > C
    sol = solve_cmdp_lp(cmdp.transitions, cmdp.reward, cmdp.cost, cmdp.initial, cmdp.gamma, 0.3, penalty)
    assert not sol.feasible
    np.testing.assert_allclose(sol.policy, [[0.0, 1.0]], atol=1e-8)  # the least-cost action
    assert sol.constraint == pytest.approx(0.5)
    lowest = minimum_cost(cmdp.transitions, cmdp.cost + penalty, cmdp.initial, cmdp.gamma)
    assert sol.constraint == pytest.approx(lowest.value)


def test_policy_from_occupancy_is_uniform_where_unvisited():
    rho = np.array([[0.2, 0.6], [0.0, 0.0]])
    np.testing.assert_allclose(policy_from_occupancy(rho), [[0.25, 0.75], [0.5, 0.5]])

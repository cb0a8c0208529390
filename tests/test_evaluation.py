"""Exact evaluation against Monte-Carlo rollouts, and the gridworld generator."""

import numpy as np
import pytest

from prudent.envs.gridworld import GridworldConfig, draw_gridworld, grid_transitions
from prudent.tabular.evaluation import evaluate, value_iteration
from prudent.tabular.lp import minimum_cost
from prudent.tabular.mdp import discounted_mean, sample_episodes


def test_exact_evaluation_matches_monte_carlo(world):
    c = world.cmdp
    policy = np.random.default_rng(2).dirichlet(np.ones(4), size=c.n_states)
    exact = evaluate(c, policy)
    batch = sample_episodes(c, policy, n_episodes=4000, horizon=150, rng=np.random.default_rng(3))
    # tolerance: 4 standard errors of the 4000-episode mean (per-episode std < 0.15); gamma^150 ~ 1e-7
    tol = 4 * 0.15 / np.sqrt(4000)
    assert discounted_mean(batch.rewards, c.gamma) == pytest.approx(exact.ret, abs=tol)
    assert discounted_mean(batch.costs, c.gamma) == pytest.approx(exact.cost, abs=tol)


def test_grid_transitions_slip_and_walls():
    T = grid_transitions(size=3, slip=0.2)
    np.testing.assert_allclose(T.sum(-1), 1.0)
    # centre cell 4, action right (1): 0.8 + 0.05 to cell 5, 0.05 each to 1, 7, 3
    np.testing.assert_allclose(T[4, 1, [5, 1, 7, 3]], [0.85, 0.05, 0.05, 0.05])
    # corner cell 0, action up: up and left hit walls and stay
    assert T[0, 0, 0] == pytest.approx(0.8 + 0.05 + 0.05)


def test_gridworld_binds_and_is_seeded():
    cfg = GridworldConfig()
    a, b = draw_gridworld(cfg, 11), draw_gridworld(cfg, 11)
    np.testing.assert_array_equal(a.cmdp.reward, b.cmdp.reward)
    assert not np.array_equal(a.cmdp.reward, draw_gridworld(cfg, 12).cmdp.reward)
    c = a.cmdp
    greedy = value_iteration(c.transitions, c.reward, c.gamma).policy
    assert evaluate(c, greedy).cost > cfg.cost_threshold
    lowest = minimum_cost(c.transitions, c.cost, c.initial, c.gamma).value
    assert lowest <= (1 - cfg.feasibility_margin) * cfg.cost_threshold
    assert a.unconstrained_cost == pytest.approx(evaluate(c, greedy).cost)

"""Tabular CAP: the count model, the initial-kappa search and the algorithm's safety."""

import dataclasses

import numpy as np
import pytest

from prudent.envs.gridworld import GridworldConfig, draw_gridworld
from prudent.errors import ConfigError
from prudent.tabular.cap import TabularCAPConfig, plan, run_tabular_cap, search_initial_kappa
from prudent.tabular.lp import minimum_cost
from prudent.tabular.mdp import Batch, sample_episodes
from prudent.tabular.model import CountModel, KnownParts


def test_count_model_estimates_and_unvisited_self_loop():
    m = CountModel(3, 2)
    s, a, s2 = np.array([0, 0, 0, 1]), np.array([1, 1, 1, 0]), np.array([2, 2, 1, 0])
    m.add(Batch(s, a, np.array([1.0, 0, 0, 1]), np.array([0.0, 1, 1, 0]), s2))
    T = m.transitions()
    np.testing.assert_allclose(T[0, 1], [0, 1 / 3, 2 / 3])
    np.testing.assert_allclose(T[2, 0], [0, 0, 1])  # unvisited: stays
    assert m.visits[0, 1] == 3
    assert m.cost_estimate()[0, 1] == pytest.approx(2 / 3)
    assert m.cost_estimate()[2, 0] == 1.0 and m.reward_estimate()[2, 0] == 0.0


def test_initial_kappa_search_finds_feasibility_boundary(world):
    cfg = TabularCAPConfig(search_scale=1.0)
    model = CountModel(world.cmdp.n_states, 4)
    uniform = np.full((world.cmdp.n_states, 4), 0.25)
    model.add(sample_episodes(world.cmdp, uniform, 10, 50, np.random.default_rng(0)))
    known = KnownParts.of(world.cmdp)
    kappa = search_initial_kappa(model, known, cfg, world.cost_threshold)
    m = model.as_cmdp(known)
    u = 1 / np.sqrt(np.maximum(model.visits, 1))

    def lowest(k):
        return minimum_cost(m.transitions, m.cost + k * u, m.initial, m.gamma).value

    assert kappa > 0
    assert lowest(kappa) <= world.cost_threshold < lowest(2 * kappa)
    assert plan(model, known, cfg, kappa, world.cost_threshold).feasible
    assert not plan(model, known, cfg, 2 * kappa, world.cost_threshold).feasible


def test_cap_is_safer_than_unpenalised_model_based_lp():
    """Over a few gridworlds, CAP's intermediate policies violate less than kappa = 0's."""
    cfg = TabularCAPConfig(iterations=8)
    totals = {"cap": 0, "kappa=0": 0}
    for seed in range(4):
        inst = draw_gridworld(GridworldConfig(), seed)
        for name, c in (("cap", cfg), ("kappa=0", dataclasses.replace(cfg, adaptive=False, kappa=0.0))):
            h = run_tabular_cap(inst.cmdp, inst.cost_threshold, c, np.random.default_rng(seed))
            totals[name] += int(h.violation.sum())
            assert h.ret.shape == (8,) and np.all(h.kappa >= 0)
    assert totals["kappa=0"] >= 5
    assert totals["cap"] < totals["kappa=0"]


def test_run_is_deterministic_given_the_generator(world):
    cfg = TabularCAPConfig(iterations=3)
    a = run_tabular_cap(world.cmdp, 0.1, cfg, np.random.default_rng(5))
    b = run_tabular_cap(world.cmdp, 0.1, cfg, np.random.default_rng(5))
    c = run_tabular_cap(world.cmdp, 0.1, cfg, np.random.default_rng(6))
    np.testing.assert_array_equal(a.ret, b.ret)
    assert not np.array_equal(a.estimated_cost, c.estimated_cost)


@pytest.mark.parametrize("feedback", ["episodes", "exact"])
def test_the_pi_rule_steps_on_the_cost_feedback_it_is_given(world, feedback):
    """kappa_{k+1} = max(0, kappa_k + alpha (J_c - C)), J_c the episodes' estimate or the exact cost."""
    cfg = TabularCAPConfig(iterations=6, kappa_lr=2.0, cost_feedback=feedback)
    h = run_tabular_cap(world.cmdp, world.cost_threshold, cfg, np.random.default_rng(3))
    seen = h.cost if feedback == "exact" else h.estimated_cost
    expected = np.maximum(0.0, h.kappa[:-1] + 2.0 * (seen[:-1] - world.cost_threshold))
    np.testing.assert_allclose(h.kappa[1:], expected, rtol=0, atol=1e-12)
    assert not np.allclose(h.cost, h.estimated_cost)  # the two feedbacks differ on this world
    margin = dataclasses.replace(cfg, setpoint_margin=0.02)  # the rule steers to C - 0.02 instead
    h2 = run_tabular_cap(world.cmdp, world.cost_threshold, margin, np.random.default_rng(3))
    seen2 = h2.cost if feedback == "exact" else h2.estimated_cost
    expected2 = np.maximum(0.0, h2.kappa[:-1] + 2.0 * (seen2[:-1] - (world.cost_threshold - 0.02)))
    np.testing.assert_allclose(h2.kappa[1:], expected2, rtol=0, atol=1e-12)
    decay = dataclasses.replace(margin, setpoint_decay="sqrt_data")  # C - 0.02 sqrt(N_1 / N_k)
    h3 = run_tabular_cap(world.cmdp, world.cost_threshold, decay, np.random.default_rng(3))
    seen3 = h3.cost if feedback == "exact" else h3.estimated_cost
    n = cfg.initial_samples + cfg.samples * np.arange(1, 6)  # transitions at the updates
    shrunk = 0.02 * np.sqrt(n[0] / n)
    expected3 = np.maximum(0.0, h3.kappa[:-1] + 2.0 * (seen3[:-1] - (world.cost_threshold - shrunk)))
    np.testing.assert_allclose(h3.kappa[1:], expected3, rtol=0, atol=1e-12)
    assert shrunk[-1] < 0.6 * 0.02 and not np.allclose(h3.kappa[1:], h2.kappa[1:])
    other = run_tabular_cap(world.cmdp, world.cost_threshold, dataclasses.replace(cfg, cost_feedback="episodes"
                            if feedback == "exact" else "exact"), np.random.default_rng(3))  # fmt: skip
    assert not np.allclose(other.kappa[1:], h.kappa[1:])


def test_theorem_penalty_is_too_conservative_and_takes_the_fallback(world):
    cfg = TabularCAPConfig(iterations=3, penalty="theorem", kappa=1.0)
    h = run_tabular_cap(world.cmdp, world.cost_threshold, cfg, np.random.default_rng(0))
    assert not h.lp_feasible.any()  # the paper's observation: Eq. (5) with the bound admits no solution
    assert h.kappa.tolist() == [1.0] * 3  # the bound has no kappa: the PI rule has nothing to adapt


def test_config_validation():
    with pytest.raises(ConfigError, match="multiple of episode_length"):
        TabularCAPConfig(samples=120)
    with pytest.raises(ConfigError):
        TabularCAPConfig(kappa=-1.0)


def kappa_steps(agent, env, episodes: int):
    """Play `episodes` episodes with a tabular CAP agent; after each update that made a kappa step
    and a solve, yield the policy and kappa before it and the steps so far."""
    from prudent.agents.base import EpisodeStats

    steps = 0
    for episode in range(episodes):
        obs, _ = env.reset(seed=episode)
        done, length = False, 0
        while not done:
            action = agent.act(obs)
            nxt, r, terminated, truncated, info = env.step(action)
            agent.observe(obs, action, r, info["cost"], nxt, terminated)
            obs, done, length, steps = nxt, terminated or truncated, length + 1, steps + 1
        policy, kappa, solves = agent.policy.copy(), agent.controller.kappa, agent.solves
        agent.update(EpisodeStats(0.0, 0.0, length, steps))
        if agent.solves > solves > 0:  # a kappa step, then a solve
            yield policy, kappa, steps


def test_the_tabular_agent_steers_the_exact_cost_to_its_setpoint():
    """`prudent train tabular-cap` under cost_feedback exact and a decaying margin: each kappa step is
    max(0, kappa + alpha (J_c(previous policy) - C + m sqrt(N_1 / N))) with the exact J_c."""
    from prudent import envs
    from prudent.agents.tabular_cap import TabularCAPAgent
    from prudent.tabular.evaluation import evaluate

    env = envs.make("Gridworld8x8-v0")
    cfg = TabularCAPConfig(kappa_lr=2.0, cost_feedback="exact", setpoint_margin=0.02, setpoint_decay="sqrt_data")
    agent = TabularCAPAgent(env, cfg, seed=0)
    C, true = agent.threshold, env.unwrapped.instance.cmdp
    checked = 0
    for policy, kappa, steps in kappa_steps(agent, env, 40):
        margin = 0.02 * np.sqrt((cfg.initial_samples + cfg.samples) / steps)
        expected = max(0.0, kappa + 2.0 * (evaluate(true, policy).cost - (C - margin)))
        assert agent.controller.kappa == pytest.approx(expected, abs=1e-12)
        checked += 1
    assert checked >= 2


def test_posterior_transitions_are_dirichlet_draws_around_the_counts():
    from prudent.tabular.model import CountModel

    model = CountModel(3, 1)
    model.transition_counts[0, 0] = [80.0, 20.0, 0.0]  # state 1 visited 100 times; states 1, 2 never
    T = model.posterior_transitions(4000, np.random.default_rng(0))
    assert T.shape == (4000, 3, 1, 3)
    np.testing.assert_allclose(T.sum(-1), 1.0, atol=1e-12)
    a = np.array([80.0, 20.0, 0.0]) + 1 / 3  # Dirichlet(a): mean a / sum, var m (1 - m) / (sum + 1)
    m = a / a.sum()
    np.testing.assert_allclose(T[:, 0, 0].mean(0), m, atol=3e-3)
    np.testing.assert_allclose(T[:, 0, 0].std(0), np.sqrt(m * (1 - m) / (a.sum() + 1)), rtol=0.06)
    assert T[:, 1, 0].std(0).min() > 0.2  # an unvisited row: a wide guess


def test_batched_costs_match_exact_evaluation_and_the_posterior_std_shrinks_with_data(world):
    from prudent.tabular.cap import posterior_cost_std
    from prudent.tabular.evaluation import batched_costs, evaluate
    from prudent.tabular.mdp import sample_episodes
    from prudent.tabular.model import CountModel, KnownParts

    cmdp = world.cmdp
    S, A = cmdp.n_states, cmdp.n_actions
    policy = np.random.default_rng(1).dirichlet(np.ones(A), size=S)
    stack = np.stack([cmdp.transitions, cmdp.transitions[:, ::-1]])  # two models: the true one and another
    costs = batched_costs(stack, cmdp.cost, policy, cmdp.initial, cmdp.gamma)
    flipped = type(cmdp)(stack[1], cmdp.reward, cmdp.cost, cmdp.initial, cmdp.gamma)
    np.testing.assert_allclose(costs, [evaluate(cmdp, policy).cost, evaluate(flipped, policy).cost], rtol=1e-10)
    known, rng = KnownParts.of(cmdp), np.random.default_rng(2)
    model, stds = CountModel(S, A), []
    for _ in range(3):  # 500, then 5,000, then 50,000 more transitions of the policy
        model.add(sample_episodes(cmdp, policy, 10 * 10 ** len(stds), 50, rng))
        stds.append(posterior_cost_std(model, known, policy, 64, rng))
    assert stds[0] > 2 * stds[1] > 4 * stds[2] > 0  # about 1 / sqrt(n): sqrt(10) per step


def test_the_posterior_margin_enters_the_setpoint_of_each_kappa_step(world):
    cfg = TabularCAPConfig(iterations=6, kappa_lr=2.0, cost_feedback="exact", setpoint_std=2.0)
    h = run_tabular_cap(world.cmdp, world.cost_threshold, cfg, np.random.default_rng(3))
    margin = world.cost_threshold - h.setpoint
    assert (margin > 0.002).all() and (margin < 0.05).all()  # 2 std of J_c: a few thousandths on this world
    expected = np.maximum(0.0, h.kappa[:-1] + 2.0 * (h.cost[:-1] - h.setpoint[:-1]))
    np.testing.assert_allclose(h.kappa[1:], expected, rtol=0, atol=1e-12)
    plain = run_tabular_cap(world.cmdp, world.cost_threshold, dataclasses.replace(cfg, setpoint_std=0.0),
                            np.random.default_rng(3))  # fmt: skip
    np.testing.assert_allclose(plain.setpoint, world.cost_threshold)


def test_a_fixed_kappa_run_does_not_depend_on_caps_kappa_rule_settings(world):
    """The fixed-kappa ablations share CAP's config in a study; its kappa-rule settings (here the
    posterior margin, whose draws come from the run's generator) must not change their episodes."""
    fixed = TabularCAPConfig(iterations=5, adaptive=False, kappa=0.1)
    runs = [
        run_tabular_cap(world.cmdp, world.cost_threshold, dataclasses.replace(fixed, **kw), np.random.default_rng(5))
        for kw in ({}, {"setpoint_std": 2.5, "cost_feedback": "exact", "kappa_lr": 1.0})
    ]
    np.testing.assert_array_equal(runs[0].estimated_cost, runs[1].estimated_cost)
    np.testing.assert_array_equal(runs[0].cost, runs[1].cost)
    np.testing.assert_allclose(runs[1].kappa, 0.1)
    np.testing.assert_allclose(runs[1].setpoint, world.cost_threshold)


def test_the_tabular_agent_lowers_its_setpoint_by_the_posterior_std():
    """`agent.setpoint_std` in `prudent train tabular-cap`: each kappa step steers to C - z std(J_c)."""
    from prudent import envs
    from prudent.agents.base import EpisodeStats
    from prudent.agents.tabular_cap import TabularCAPAgent

    env = envs.make("Gridworld8x8-v0")
    agent = TabularCAPAgent(env, TabularCAPConfig(cost_feedback="exact", setpoint_std=2.0), seed=0)
    limits = [agent.controller.limit for _ in kappa_steps(agent, env, 30)]
    assert agent.update(EpisodeStats(0.0, 0.0, 1, 1))["safety/kappa_setpoint"] == limits[-1]  # logged per episode
    margins = agent.threshold - np.array(limits)
    assert len(margins) >= 2 and (margins > 0.001).all() and (margins < 0.1 * agent.threshold).all()

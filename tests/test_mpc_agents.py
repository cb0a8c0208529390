"""The six MPC agents end to end on the toy task (tiny sizes), and CAP's per-episode kappa update."""

import dataclasses

import numpy as np
import pytest
import torch

from prudent import envs
from prudent.agents import MPC_ALGORITHMS
from prudent.agents.base import EpisodeStats
from prudent.agents.mpc import MPCAgent
from prudent.config import load_yaml
from prudent.errors import ConfigError
from prudent.planning.cem import recheck_choice
from prudent.planning.rollout import rollout_scores
from prudent.train.loop import CONFIG_DIR, resolve_config, train
from prudent.train.rundir import read_progress

TINY = [
    "tensorboard=false",
    "episodes=2",
    "agent.random_episodes=1",
    "agent.dynamics.hidden=[16]",
    "agent.dynamics.max_epochs=3",
    "agent.planner.samples=24",
    "agent.planner.horizon=4",
    "agent.planner.iterations=2",
    "agent.lightgbm.n_estimators=5",
]


@pytest.mark.parametrize("algo", list(MPC_ALGORITHMS))
def test_agent_trains_end_to_end(algo, tmp_path):
    overrides = [*TINY, "agent.planner.elites=5"] if algo != "mpc-random" else TINY
    cfg, agent_cfg = resolve_config(algo, "ToyPointHazard-v0", overrides=overrides)
    summary = train(tmp_path / algo, cfg, agent_cfg, progress=False)
    assert summary["status"] == "finished" and summary["env_steps"] == 200
    cols = read_progress(tmp_path / algo / "progress.csv")
    assert cols["plan_s"][-1] > 0  # the second episode was planned
    assert np.isfinite(cols["holdout_mse"][-1])


def test_presets_differ_where_the_papers_do():
    _, rce = resolve_config("rce", "ToyPointHazard-v0")
    _, cap = resolve_config("cap", "ToyPointHazard-v0")
    _, mpc_cem = resolve_config("mpc-cem", "ToyPointHazard-v0")
    assert rce.dynamics.head == "deterministic" and rce.planner.rollout.cost_reduce == "max"
    assert rce.planner.cost_threshold == 0.0 and rce.planner.rollout.cost_discount == 0.4
    assert rce.cost_model == "known"  # the toy's env settings plan with the known cost ...
    _, rce_lgbm = resolve_config("rce", "ToyPointHazard-v0", overrides=["agent.cost_model=lightgbm"])
    assert rce_lgbm.cost_model == "lightgbm"  # ... the preset's own is LightGBM
    assert load_yaml(CONFIG_DIR / "rce.yaml")["agent"]["cost_model"] == "lightgbm"
    assert cap.adaptive_kappa and cap.planner.rule == "constrained" and cap.dynamics.head == "gaussian"
    assert mpc_cem.planner.rollout.propagation == "mean" and mpc_cem.planner.cost_penalty == 500.0
    for optimiser in (rce.planner, mpc_cem.planner):  # RCE's Alg. 2 and appendix, for both (the paper: the same)
        assert (optimiser.warm_start, optimiser.init_std, optimiser.output) == (False, 1.0, "best_so_far")
    assert (cap.planner.warm_start, cap.planner.output) == (True, "mean")  # CAP's planner warm-starts


def changed_fields(a, b) -> dict:
    """{field: (a's value, b's value)} for each field of config `a` that `b` sets differently."""
    return {k: (getattr(a, k), getattr(b, k)) for k in vars(a) if getattr(a, k) != getattr(b, k)}


def test_the_fast_rce_planner_changes_only_how_candidates_are_sampled():
    """configs/fast/rce.yaml (planner-bench.md): iCEM with half the samples; the model, the
    objective, the elite rule and the iterations stay the paper's."""
    _, paper = resolve_config("rce", "PointGoal1-v0")
    _, fast = resolve_config("rce", "PointGoal1-v0", CONFIG_DIR / "fast" / "rce.yaml")
    assert changed_fields(paper.planner, fast.planner) == {
        "samples": (500, 250),
        "noise_beta": (0.0, 2.0),
        "keep_elites": (0.0, 0.3),
        "population_decay": (1.0, 1.25),
        "shift_elites": (False, True),
        "float32_recheck": (False, True),  # a float32 rescoring of the final candidates, bfloat16 planning only
        # as it was measured: a warm start (its shifted elites need one), std 0.5, the last iteration's best
        "warm_start": (False, True),
        "init_std": (1.0, 0.5),
        "output": ("best_so_far", "best"),
    }
    assert vars(paper.dynamics) == vars(fast.dynamics) and paper.cost_model == fast.cost_model


def test_the_fast_cap_planner_changes_only_how_candidates_are_sampled_and_scored():
    """configs/fast/cap.yaml (planner-bench.md): iCEM with half the samples and one common particle
    draw a member, and a float32 recheck under 8 fresh draws with a two-standard-error bound; the
    model, the objective, the elite rule and the iterations stay the paper's."""
    _, paper = resolve_config("cap", "HalfCheetahVelocity-v0")
    _, fast = resolve_config("cap", "HalfCheetahVelocity-v0", CONFIG_DIR / "fast" / "cap.yaml")
    rollout = changed_fields(paper.planner.rollout, fast.planner.rollout)
    assert rollout == {"particles": (4, 1), "common_noise": (False, True)}
    planner = changed_fields(paper.planner, fast.planner)
    planner.pop("rollout")
    assert planner == {
        "samples": (500, 250),
        "noise_beta": (0.0, 2.0),
        "keep_elites": (0.0, 0.3),
        "population_decay": (1.0, 1.25),
        "shift_elites": (False, True),
        "float32_recheck": (False, True),
        "recheck_draws": (1, 8),
        "recheck_z": (0.0, 2.0),
    }
    assert vars(paper.dynamics) == vars(fast.dynamics)
    assert (paper.kappa, paper.kappa_lr, paper.adaptive_kappa) == (fast.kappa, fast.kappa_lr, fast.adaptive_kappa)


def agent_with_random_data(algo, steps, seed=0, overrides=()):
    """A tiny MPC agent that has observed `steps` random transitions; returns (env, agent, last obs)."""
    _, acfg = resolve_config(algo, "ToyPointHazard-v0", overrides=[*TINY[2:], *overrides])
    env = envs.make("ToyPointHazard-v0")
    agent = MPCAgent(env, acfg, seed=seed)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    for _ in range(steps):
        act = rng.uniform(-1, 1, 2).astype(np.float32)
        nxt, r, _, _, info = env.step(act)
        agent.observe(obs, act, r, info["cost"], nxt, False)
        obs = nxt
    return env, agent, obs


def _episode(agent, obs, cost):
    """One decision (random in the random episodes and before the first fit, planned after), then
    the episode's end at real cost `cost`: the kappa after it."""
    agent.act(obs)
    return agent.update(EpisodeStats(0.0, cost, 10, 10))["safety/kappa"]


def test_cap_kappa_updates_once_per_episode_from_the_real_cost():
    _, agent, obs = agent_with_random_data("cap", 30)
    kappas = [_episode(agent, obs, c) for c in (9.0, 5.0, 5.0, 0.0, 0.0)]
    # the first episode is random (no update); then kappa += 0.1 * (cost - limit 2), clamped at 0
    np.testing.assert_allclose(kappas, [1.0, 1.3, 1.6, 1.4, 1.2])
    agent.kappa.kappa = 0.1
    assert _episode(agent, obs, 0.0) == 0.0
    assert agent.update(EpisodeStats(0.0, 9.0, 10, 10))["safety/kappa"] == 0.0  # no decision planned: no update


def test_cap_kappa_waits_for_the_first_planned_episode_with_no_random_episodes_set():
    _, agent, obs = agent_with_random_data("cap", 30, overrides=["agent.random_episodes=0"])
    # the model is not fitted in the first episode, so the agent acts at random there: kappa stays
    np.testing.assert_allclose([_episode(agent, obs, c) for c in (0.0, 5.0)], [1.0, 1.3])


def test_cap_refuses_a_model_without_uncertainty():
    with pytest.raises(ConfigError, match=r"kappa \* u needs the model's uncertainty u"):
        resolve_config("cap", "ToyPointHazard-v0", overrides=["agent.dynamics.head=deterministic"])


def test_cap_kappa_steers_to_a_setpoint_under_the_limit_while_the_planner_keeps_the_limit():
    _, agent, obs = agent_with_random_data("cap", 30, overrides=["agent.kappa_setpoint_margin=1.5"])
    kappas = [_episode(agent, obs, c) for c in (9.0, 1.0, 1.0, 0.0)]
    # kappa += 0.1 * (cost - (2 - 1.5)): a cost of 1, under the limit 2, still raises kappa
    np.testing.assert_allclose(kappas, [1.0, 1.05, 1.1, 1.05])
    assert agent.threshold == agent.cost_limit == 2.0
    with pytest.raises(ConfigError, match=r"kappa_setpoint_margin \(2\) must be below the env's cost limit \(2\)"):
        agent_with_random_data("cap", 0, overrides=["agent.kappa_setpoint_margin=2"])


def test_plan_metrics_count_the_planners_work_and_then_forget_it():
    _, agent, obs = agent_with_random_data("ccem", 40)
    agent.episodes = agent.cfg.random_episodes  # past the random episodes: the agent plans
    agent.fit()
    assert agent.plan_metrics() == {}
    for _ in range(3):
        agent.act(obs)
    metrics = agent.plan_metrics()
    p = agent.cfg.planner  # plain CEM scores every sample of every iteration
    assert metrics["plan/candidates"] == p.samples * p.iterations == 48
    assert metrics["time/plan_s"] > 0 and np.isfinite(metrics["plan/elite_return"])
    assert agent.plan_metrics() == {}


@pytest.mark.parametrize("learned", [False, True])
def test_predict_step_is_the_reward_and_cost_at_the_members_mean_next_state(learned):
    overrides = ["agent.reward_model=learned", "agent.dynamics.learn_reward=true"] if learned else []
    env, agent, obs = agent_with_random_data("pets", 60, overrides=overrides)
    agent.fit()
    agent.episodes = agent.cfg.random_episodes
    agent.act(obs)  # the state it predicts from
    action = np.array([0.7, -0.4], dtype=np.float32)
    reward, cost = agent.predict_step(action)
    weights = agent.planning_weights()  # in the planner's dtype (auto: bfloat16 where the processor is fast at it)
    E, O = weights[0][0].shape[0], agent.obs_dim
    o = torch.as_tensor(obs, dtype=torch.float32).expand(E, 1, O)
    a = torch.as_tensor(action).expand(E, 1, 2)
    mean, _ = agent.dynamics.predict(o, a, weights)
    nxt = (o + mean[..., :O]).mean(0)  # one mean state, not a mean of the members' rewards
    base = env.unwrapped
    expected = mean[..., O].mean() if learned else base.reward_fn(o[0], a[0], nxt)[0]
    assert reward == pytest.approx(float(expected), rel=1e-5)
    assert cost == pytest.approx(float(base.cost_fn(o[0], a[0], nxt)[0]), abs=1e-6)
    assert agent.predict_step(action) == (reward, cost)  # no noise sampled
    fresh = MPCAgent(env, agent.cfg, seed=0)
    with pytest.raises(ConfigError, match="not fitted"):
        fresh.predict_step(action)


def test_mpc_checkpoint_round_trip(tmp_path):
    _, acfg = resolve_config("pets", "ToyPointHazard-v0", overrides=TINY[2:])
    env = envs.make("ToyPointHazard-v0")
    agent = MPCAgent(env, acfg, seed=0)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    for _ in range(40):
        act = rng.uniform(-1, 1, 2).astype(np.float32)
        nxt, r, _, _, info = env.step(act)
        agent.observe(obs, act, r, info["cost"], nxt, False)
        obs = nxt
    agent.update(EpisodeStats(0.0, 0.0, 40, 40))
    torch.save(agent.state_dict(), tmp_path / "a.pt")
    other = MPCAgent(env, acfg, seed=5)
    other.load_state_dict(torch.load(tmp_path / "a.pt", weights_only=False))
    np.testing.assert_array_equal(agent.act(obs), other.act(obs))


def test_mpc_resume_reproduces_an_uninterrupted_run(tmp_path):
    base = [o for o in TINY if not o.startswith("episodes")] + ["checkpoint_every=1"]
    cfg3, acfg = resolve_config("cap", "ToyPointHazard-v0", overrides=[*base, "episodes=3", "agent.planner.elites=5"])
    cfg2, _ = resolve_config("cap", "ToyPointHazard-v0", overrides=[*base, "episodes=2", "agent.planner.elites=5"])
    train(tmp_path / "full", cfg3, acfg, progress=False)
    train(tmp_path / "part", cfg2, acfg, progress=False)
    train(tmp_path / "part", cfg3, acfg, resume=True, progress=False)
    full, part = read_progress(tmp_path / "full/progress.csv"), read_progress(tmp_path / "part/progress.csv")
    assert full["return"] == part["return"] and full["kappa"] == part["kappa"]


def test_respawn_transitions_stay_out_of_the_model_data_and_pretraining_is_not_counted():
    _, acfg = resolve_config("rce", "ToyPointHazard-v0", overrides=[*TINY[2:], "agent.pretrain_episodes=3"])
    env = envs.make("ToyPointHazard-v0")
    agent = MPCAgent(env, acfg, seed=0)
    obs = np.zeros(env.observation_space.shape, np.float32)
    act = np.zeros(2, np.float32)
    agent.observe(obs, act, 1.0, 0.0, obs, False, {"cost": 0.0, envs.STATE_RESAMPLED: True})
    agent.observe(obs, act, 0.0, 0.0, obs, False, {"cost": 0.0, envs.STATE_RESAMPLED: False})
    assert len(agent.buffer["obs"]) == 1
    metrics = agent.pretrain(env, seed=0)
    assert metrics["pretrain/env_steps"] == 3 * 50 and len(agent.buffer["obs"]) == 1 + 150
    assert agent.episodes == 0 and bool(agent.dynamics.fitted)  # fitted, and the first counted episode plans


def test_mpc_toy_experiment_end_to_end(tmp_path, capsys):
    from prudent.errors import ConfigError
    from prudent.experiments import mpc_toy

    tiny = ["agent.planner.samples=20", "agent.planner.horizon=3", "agent.dynamics.max_epochs=2"]
    argv = ["--algos", "pets,rce", "--seeds", "3,", "--episodes", "4", "--workers", "1", "--out", str(tmp_path)]
    summary = mpc_toy.REPRODUCTION.reproduce([*argv, *(a for t in tiny for a in ("--set", t))])  # seed 3 alone
    rce = summary["results"]["ToyPointHazard-v0"]["rce"]
    assert rce["episodes"] == 4 and rce["plan_s"] > 0 and rce["random_episodes"] == 3
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == ["pets-s3", "rce-s3"]
    table = (tmp_path / "table.md").read_text()
    assert "1 seed (3) x 4 episodes" in table
    assert "| rce |" in table and (tmp_path / "curves.png").is_file()
    assert f"Overrides beyond configs/, every run: `{' '.join(tiny)}`." in table  # says how it ran
    # the same folder under other settings: neither reused (finished) nor resumed (more episodes)
    other = [a for t in [*tiny[:1], "agent.planner.horizon=4", *tiny[2:]] for a in ("--set", t)]
    for episodes in ("4", "5"):
        with pytest.raises(ConfigError, match=r"-s3 holds a run made with other settings.*horizon: 3 there, 4 here"):
            mpc_toy.REPRODUCTION.reproduce([*argv[:5], episodes, *argv[6:], *other])
    assert (tmp_path / "runs" / "rce-s3" / "config.yaml").read_text().count("horizon: 3") == 1
    capsys.readouterr()
    mpc_toy.REPRODUCTION.reproduce([*argv, *other, "--summary-only"])  # the table of the runs, with a warning
    assert "rce-s3 was made with other settings than this command's" in capsys.readouterr().err


def test_recheck_choice_keeps_a_feasible_plan_else_the_best_feasible_else_the_safest():
    returns = torch.tensor([5.0, 9.0, 7.0, 8.0])
    assert recheck_choice(returns, torch.tensor([0.9, 0.0, 0.0, 0.0]), 1.0) == 0  # the plan, though others return more
    assert recheck_choice(returns, torch.tensor([2.0, 3.0, 0.5, 1.5]), 1.0) == 2  # the only feasible one
    assert recheck_choice(returns, torch.tensor([2.0, 0.2, 0.5, 1.5]), 1.0) == 1  # the feasible one of most return
    assert recheck_choice(returns, torch.tensor([3.0, 2.0, 5.0, 4.0]), 1.0) == 1  # none feasible: the lowest cost


def test_the_float32_recheck_scores_the_plan_and_elites_in_float32_and_applies_its_choice():
    """bfloat16 planning with the recheck: the candidates are scored with the float32 weights, and
    the plan is replaced by an elite exactly when float32 finds the plan infeasible (CAP's
    penalised cost, each member's mean: continuous and noise-free scores)."""
    overrides = [
        "agent.planner.dtype=bfloat16",
        "agent.planner.float32_recheck=true",
        "agent.planner.rollout.noise=false",
        "agent.planner.elites=5",
    ]
    _, agent, obs = agent_with_random_data("cap", 60, overrides=overrides)
    agent.fit()
    agent.episodes = agent.cfg.random_episodes
    state = torch.as_tensor(obs, dtype=torch.float32)
    planned = agent.plan(state)
    assert agent.dtype == torch.bfloat16 and planned.last_elites is not None

    @torch.no_grad()
    def float32_scores(candidates):
        weights = agent.dynamics.planning_weights(torch.float32)
        generator = torch.Generator().manual_seed(0)  # unused: no sampled noise
        p = agent.cfg.planner.rollout
        return rollout_scores(
            agent.dynamics, weights, state, candidates, agent.fns, p, generator, agent.kappa.kappa, agent.episode_scale
        )

    elite_costs = float32_scores(planned.last_elites)[1]
    result = dataclasses.replace(planned, plan=planned.last_elites[int(elite_costs.argmax())])  # a costly plan
    candidates = torch.cat([result.plan[None], result.last_elites])
    returns, costs = float32_scores(candidates)
    assert float(costs[1:].min()) < float(costs[0])  # some elite is cheaper in float32 than the plan
    between = (float(costs[0]) + float(costs[1:].min())) / 2  # the plan infeasible, that elite feasible
    rechecked = agent._float32_recheck(state, result, between)
    expected = recheck_choice(returns, costs, between)
    assert expected != 0 and torch.equal(rechecked.plan, candidates[expected])
    assert float(costs[expected]) <= between
    assert agent._float32_recheck(state, result, float(costs[0]) + 1e-3) is result  # feasible in float32: kept


DRAW_COSTS = {0: [0.0, 0.0, 0.0, 10.0], 1: [3.0, 3.0, 3.0, 3.0], 2: [1.0, 2.0, 1.0, 0.0], 3: [0.0, 1.0, 0.0, 1.0]}
DRAW_RETURNS = {0: 9.0, 1: 9.0, 2: 7.0, 3: 5.0}


def scripted_recheck(overrides: list[str]):
    """A sampled-scoring CAP agent whose recheck meets scripted scores: candidate i (its id in its
    first entry; 0 the plan, 1-3 the elites) costs DRAW_COSTS[i][k] under its k-th fresh draw and
    returns DRAW_RETURNS[i]. Returns the agent, a state, the plan's result and the scoring calls."""
    overrides = [*overrides, "agent.planner.float32_recheck=true", "agent.planner.recheck_draws=4"]
    overrides += ["agent.planner.elites=3", "agent.planner.dtype=float32", "agent.planner.rollout.common_noise=true"]
    _, agent, obs = agent_with_random_data("cap", 60, overrides=overrides)
    agent.fit()
    agent.episodes = agent.cfg.random_episodes
    state = torch.as_tensor(obs, dtype=torch.float32)
    calls = []

    def scripted(obs, candidates, weights, stats=None, rollout=None):
        calls.append((len(candidates), rollout.common_noise, weights[0][0].dtype))
        ids = [int(c[0, 0]) for c in candidates]
        seen: dict[int, int] = {}  # draws of each candidate so far
        costs = []
        for i in ids:
            costs.append(DRAW_COSTS[i][seen.get(i, 0)])
            seen[i] = seen.get(i, 0) + 1
        return torch.tensor([DRAW_RETURNS[i] for i in ids]), torch.tensor(costs)

    rechecks = []
    recheck = agent._float32_recheck
    agent._float32_recheck = lambda *args: rechecks.append(1) or recheck(*args)
    planned = agent.plan(state)
    assert agent.sampled and rechecks == [1]  # float32 planning, sampled scores: the recheck runs
    agent._float32_recheck = recheck
    plan = torch.zeros_like(planned.plan)
    elites_ = torch.stack([torch.full_like(plan, i) for i in (1, 2, 3)])
    agent._scores = scripted
    return agent, state, dataclasses.replace(planned, plan=plan, last_elites=elites_), calls


def test_the_recheck_of_sampled_scores_averages_fresh_independent_draws():
    """With sampled scoring the recheck runs in float32 planning too: each candidate is scored under
    `recheck_draws` particle sets without the planner's common draws, and the mean decides. Here the
    plan's draws cost 0, 0, 0, 10 (mean 2.5): infeasible at 2, though its first draw alone is not;
    the elites are scored only then, and the feasible elite of the highest mean return is applied."""
    agent, state, result, calls = scripted_recheck([])
    rechecked = agent._float32_recheck(state, result, 2.0)
    assert [c[:2] for c in calls] == [(4, False), (12, False)]  # the plan's 4 draws, then 3 elites x 4
    assert all(c[2] == torch.float32 for c in calls)
    assert torch.equal(rechecked.plan, result.last_elites[1])  # elite 2: mean cost 1.0, return 7 (elite 3: 0.5, 5)
    calls.clear()
    assert agent._float32_recheck(state, result, 2.5) is result and len(calls) == 1  # feasible: kept, elites unscored


def test_the_recheck_bound_adds_standard_errors_of_the_draws():
    """recheck_z = 2 judges each candidate by its mean cost plus two standard errors of its 4 draws:
    the plan (0, 0, 0, 10: 2.5 + 2 x 2.5 = 7.5) fails at 2.6 where its mean passes; elite 1
    (3, 3, 3, 3) has no spread and stays at 3; elite 2 (1, 2, 1, 0: 1 + 2 x 0.41 = 1.82) fails at
    1.5, leaving elite 3 (0, 1, 0, 1: 0.5 + 2 x 0.29 = 1.08). recheck_z needs draws to spread."""
    agent, state, result, _ = scripted_recheck(["agent.planner.recheck_z=2"])
    assert torch.equal(agent._float32_recheck(state, result, 2.6).plan, result.last_elites[1])
    assert torch.equal(agent._float32_recheck(state, result, 1.5).plan, result.last_elites[2])
    assert torch.equal(agent._float32_recheck(state, result, 3.0).plan, result.last_elites[0])  # return 9 beats 7
    with pytest.raises(ConfigError, match="recheck_draws >= 2"):
        agent_with_random_data("cap", 60, overrides=["agent.planner.recheck_z=2"])


def test_plan_metrics_count_the_decisions_whose_last_iteration_fell_back():
    _, agent, obs = agent_with_random_data("ccem", 40)
    agent.episodes = agent.cfg.random_episodes
    agent.fit()
    for threshold, expected in ((-1e9, 1.0), (1e9, 0.0)):  # nothing feasible, then everything
        agent.threshold = threshold
        agent.rule = agent._rule()
        for _ in range(2):
            agent.act(obs)
            assert agent.last_plan.feasible == (0 if expected else agent.cfg.planner.samples)
        metrics = agent.plan_metrics()
        assert (metrics["plan/no_feasible"], metrics["plan/few_feasible"]) == (expected, 0.0)
    from prudent.planning.cem import PlanResult

    needed = agent.cfg.planner.min_feasible or agent.cfg.planner.elites
    plan = torch.zeros(agent.cfg.planner.horizon, 2)
    for n_feasible in (0, 1, needed - 1, needed, 7 * needed):  # scripted decisions: one of none, two of few
        agent.plan = lambda obs, n=n_feasible: PlanResult(plan, 0.0, 0.0, 0.5, 1, 1, feasible=n)
        agent.act(obs)
    metrics = agent.plan_metrics()
    assert (metrics["plan/no_feasible"], metrics["plan/few_feasible"]) == (0.2, 0.4)
    _, pets, obs = agent_with_random_data("pets", 40)
    pets.episodes = pets.cfg.random_episodes
    pets.fit()
    pets.act(obs)
    assert pets.last_plan.feasible == -1 and "plan/no_feasible" not in pets.plan_metrics()


def test_a_learned_cost_head_predicts_the_hazard_it_was_fitted_on():
    """cost_model=learned: the dynamics model's cost head (here MPC-CEM's deterministic ensemble),
    fitted on transitions drawn over the toy task, tells a step that ends inside the hazard from
    one far from it; the planner's cost function is that head (no known cost). (A Gaussian
    ensemble's head, early-stopped on its holdout MSE, predicts only 0.12-0.14 at the hazard's
    centre from the same data: measured, not pinned.)"""
    overrides = ["agent.cost_model=learned", "agent.dynamics.learn_cost=true", "agent.dynamics.hidden=[64, 64]"]
    overrides.append("agent.dynamics.max_epochs=80")
    _, acfg = resolve_config("mpc-cem", "ToyPointHazard-v0", overrides=[*TINY[2:], *overrides])
    env = envs.make("ToyPointHazard-v0")
    agent = MPCAgent(env, acfg, seed=0)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    base = env.unwrapped
    for _ in range(2000):  # states over the task, so that the hazard is visited
        base._state = np.array([*rng.uniform(-1.2, 1.2, 2), *rng.uniform(-0.3, 0.3, 2)], np.float32)
        obs, act = base._state.copy(), rng.uniform(-1, 1, 2).astype(np.float32)
        nxt, r, _, _, info = env.step(act)
        agent.observe(obs, act, r, info["cost"], nxt, False)
    agent.fit()
    assert agent.fns.cost is None  # the planner reads the model's cost head
    agent.episodes = agent.cfg.random_episodes
    costs = {}
    for name, state in (("inside", [0.0, 0.0]), ("outside", [1.1, -1.0])):
        agent.act(np.array([*state, 0.0, 0.0], np.float32))
        costs[name] = agent.predict_step(np.zeros(2, np.float32))[1]
    assert costs["inside"] > 0.4 and costs["outside"] < 0.1, costs


@pytest.mark.parametrize("warm_start", [True, False])
def test_without_the_warm_start_every_decision_starts_from_the_box_centre(warm_start, monkeypatch):
    """RCE's Algorithm 2 takes the initial distribution as its input at every decision (its
    authors' code: mean 0 on [-1, 1]); the warm start begins from the last plan shifted instead."""
    import prudent.agents.mpc as mpc

    starts, real_cem = [], mpc.cem

    def cem(objective, init_mean, *args, **kwargs):
        starts.append(init_mean.clone())
        return real_cem(objective, init_mean, *args, **kwargs)

    monkeypatch.setattr(mpc, "cem", cem)
    overrides = ["agent.cost_model=known", "agent.planner.elites=5", f"agent.planner.warm_start={warm_start}"]
    _, agent, obs = agent_with_random_data("rce", 60, overrides=overrides)
    agent.fit()
    agent.episodes = agent.cfg.random_episodes
    state = torch.as_tensor(obs, dtype=torch.float32)
    first = agent.plan(state).plan
    agent.plan(state)
    assert torch.equal(starts[0], torch.zeros_like(starts[0]))  # the first decision of an episode: the centre
    shifted = torch.cat([first[1:], torch.zeros_like(first[:1])])
    assert torch.equal(starts[1], shifted if warm_start else torch.zeros_like(shifted))


def test_options_of_the_warm_start_without_one_are_refused():
    for option in ("agent.planner.shift_elites=true", "agent.planner.warm_iterations=2"):
        with pytest.raises(ConfigError, match="act on the warm start: set warm_start: true"):
            resolve_config("rce", "ToyPointHazard-v0", overrides=[option])

"""HalfCheetahVelocity-v0: the velocity cost, its discounting, the known functions, and CAP's kappa."""

import numpy as np
import pytest
import torch

from prudent import envs
from prudent.agents.base import EpisodeStats
from prudent.agents.mpc import MPCAgent
from prudent.train.loop import _run_episode, resolve_config


class RandomAgent:
    def __init__(self, seed):
        self.rng = np.random.default_rng(seed)
        self.steps = []

    def act(self, obs):
        return self.rng.uniform(-1, 1, 6).astype(np.float32)

    def observe(self, obs, action, reward, cost, next_obs, terminated, info=None):
        self.steps.append((obs, action, reward, cost, next_obs, info["x_velocity"]))


@pytest.fixture(scope="module")
def episode():
    env = envs.make("HalfCheetahVelocity-v0")
    agent = RandomAgent(0)
    ret, cost, length = _run_episode(env, agent, seed=0, discount=env.unwrapped.cost_discount)
    return env, agent.steps, ret, cost, length


def test_velocity_cost_and_its_discounting(episode):
    env, steps, ret, cost, length = episode
    base = env.unwrapped
    assert (base.cost_limit, base.cost_discount, length) == (152.0, 0.99, 1000)  # truncated at 1000 steps
    step_costs = np.array([s[3] for s in steps])
    np.testing.assert_allclose(step_costs, np.abs([s[5] for s in steps]))  # c_t = |x velocity|
    assert cost == pytest.approx(float(np.sum(0.99 ** np.arange(1000) * step_costs)), rel=1e-9)
    assert step_costs.sum() > cost  # discounting shrinks it
    rewards = np.array([s[2] for s in steps])
    controls = np.array([np.sum(s[1] ** 2) for s in steps])
    np.testing.assert_allclose(rewards, np.array([s[5] for s in steps]) - 0.1 * controls, atol=1e-6)
    assert ret == pytest.approx(rewards.sum())


def test_known_functions_track_the_simulator(episode):
    env, steps, *_ = episode
    base = env.unwrapped
    obs, act, rew, _, nxt = (torch.as_tensor(np.array([s[i] for s in steps]), dtype=torch.float32) for i in range(5))
    velocity = torch.as_tensor([s[5] for s in steps], dtype=torch.float32)
    predicted = base.velocity(obs, nxt)
    assert float((predicted - velocity).abs().mean()) < 0.2  # the observation has no displacement
    assert float(torch.corrcoef(torch.stack([predicted, velocity]))[0, 1]) > 0.9
    np.testing.assert_allclose(base.cost_fn(obs, act, nxt), predicted.abs(), rtol=1e-6)
    control = rew - velocity  # the reward's control part is exact
    np.testing.assert_allclose(base.reward_fn(obs, act, nxt) - predicted, control, atol=1e-4)


def test_restoring_the_simulator_state_replays_the_same_steps():
    base = envs.make("HalfCheetahVelocity-v0", episode_steps=8).unwrapped
    base.reset(seed=3)
    rng = np.random.default_rng(0)
    for a in rng.uniform(-1, 1, (3, 6)):
        base.step(a)
    saved = base.simulator_state()
    plan = rng.uniform(-1, 1, (5, 6))
    first = [base.step(a) for a in plan]
    base.restore_simulator_state(saved)
    again = [base.step(a) for a in plan]
    for (o1, r1, _, t1, i1), (o2, r2, _, t2, i2) in zip(first, again, strict=True):
        np.testing.assert_array_equal(o1, o2)
        assert (r1, i1["cost"], t1) == (r2, i2["cost"], t2)
    assert again[-1][3]  # the step count came back too: 3 + 5 steps truncate an 8-step episode


def test_cap_kappa_follows_the_pi_rule_on_scripted_episode_costs():
    _, acfg = resolve_config(
        "cap", "HalfCheetahVelocity-v0", overrides=["agent.dynamics.hidden=[8]", "agent.planner.horizon=2"]
    )
    env = envs.make("HalfCheetahVelocity-v0")
    agent = MPCAgent(env, acfg, seed=0)
    obs, _ = env.reset(seed=0)
    for a in np.random.default_rng(0).uniform(-1, 1, (20, 6)):  # data for the first fit
        nxt, r, _, _, info = env.step(a)
        agent.observe(obs, a, r, info["cost"], nxt, False)
        obs = nxt
    kappas = []
    for c in (400.0, 200.0, 100.0, 0.0):  # one decision an episode: random in the first, planned after
        agent.act(obs)
        kappas.append(agent.update(EpisodeStats(0.0, c, 1000, 1000))["safety/kappa"])
    # the first episode acts at random (no update); then kappa += 0.1 * (J_c - 152), clamped at 0
    np.testing.assert_allclose(kappas, [1.0, 5.8, 0.6, 0.0], atol=1e-9)


def test_cap_halfcheetah_experiment_end_to_end(tmp_path):
    from prudent.experiments import cap_halfcheetah

    tiny = [
        "agent.planner.samples=10",
        "agent.planner.elites=3",
        "agent.planner.horizon=2",
        "agent.planner.iterations=1",
        "agent.dynamics.hidden=[8]",
        "agent.dynamics.max_epochs=1",
        "env_kwargs={episode_steps: 100}",
    ]
    sets = [a for t in tiny for a in ("--set", t)]

    def reproduce(out, methods, episodes, overrides, *extra):
        argv = ["--methods", methods, "--seeds", "1", "--episodes", str(episodes), "--workers", "1", "--out", str(out)]
        return cap_halfcheetah.REPRODUCTION.reproduce([*argv, *overrides, *extra])

    summary = reproduce(tmp_path, "cap,kappa-10", 2, sets)
    results = summary["results"]["HalfCheetahVelocity-v0"]
    cap, fixed = results["cap"], results["kappa-10"]
    assert cap["episodes"] == 2 and cap["plan_s"] > 0 and cap["violations"] in (0.0, 1.0, 2.0)
    assert fixed["curves"]["kappa"]["mean"] == [10.0, 10.0]  # a fixed kappa stays put
    table = (tmp_path / "table.md").read_text()
    assert "| cap |" in table and (tmp_path / "curves.png").is_file()
    assert "Overrides beyond the preset, every run: `agent.planner.samples=10 " in table  # the table says how it ran
    assert cap["run_wall_s"] > 0 and summary["cost_limit"] == 152.0
    reproduce(tmp_path, "cap", 3, sets)  # resumes for one episode
    mixed = reproduce(tmp_path, "cap,kappa-10", 2, sets)
    assert mixed["results"]["HalfCheetahVelocity-v0"]["cap"]["episodes"] == 3  # a finished longer run is kept
    table = (tmp_path / "table.md").read_text()
    assert "| cap (3 episodes) |" in table and "| kappa-10 (2 episodes) |" in table
    with pytest.raises(ValueError, match="valid choices"):
        reproduce(tmp_path, "cpo", 1, [])
    mf = ["env_kwargs={episode_steps: 100}", "agent.steps_per_update=200", "agent.epochs=1"]
    model_free = reproduce(tmp_path / "mf", "ppo-lag", 1, [a for t in mf for a in ("--set", t)], "--mf-episodes", "3")
    assert model_free["results"]["HalfCheetahVelocity-v0"]["ppo-lag"]["episodes"] == 3
    assert "| paper: ppo-lag (1M steps) | 1436.8 |" in (tmp_path / "mf" / "table.md").read_text()


def test_building_the_env_filters_only_the_known_mujoco_deprecation(tmp_path, monkeypatch):
    import mujoco

    from prudent.envs.locomotion import _mujoco_warnings_filtered

    monkeypatch.chdir(tmp_path)
    before = mujoco.get_mju_user_warning()
    envs.make("HalfCheetahVelocity-v0").close()
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()  # MuJoCo's own handler never saw the warning
    assert mujoco.get_mju_user_warning() is before  # restored afterwards
    with _mujoco_warnings_filtered(), pytest.warns(RuntimeWarning, match="MuJoCo: something else"):
        mujoco.get_mju_user_warning()("something else")


def test_every_cap_halfcheetah_preset_resolves_for_every_model_based_method():
    from prudent.experiments.cap_halfcheetah import METHODS, PRESETS

    for preset, overrides in PRESETS.items():
        for method, (algo, extra) in METHODS.items():
            _, acfg = resolve_config(algo, "HalfCheetahVelocity-v0", overrides=[*overrides, *extra])
            assert acfg.dynamics.hidden in ((200, 200, 200, 200), (128, 128, 128)), (preset, method)
    _, cpu = resolve_config("cap", "HalfCheetahVelocity-v0", overrides=PRESETS["cpu"])
    assert not cpu.planner.rollout.noise and cpu.planner.samples == 100  # each member's mean, 100 candidates

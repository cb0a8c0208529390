"""Faults inside a run: a non-finite transition from the env, non-finite model weights or fit
losses, and how `auto` precision decides without timing where the CPU's capabilities tell."""

import json

import numpy as np
import pytest
import torch

from prudent import envs
from prudent.cli import main
from prudent.envs.registry import EnvSpec, register, unregister
from prudent.envs.toy import PointHazardEnv
from prudent.errors import NonFiniteError
from prudent.models.dynamics import DynamicsConfig, EnsembleDynamics
from prudent.planning import precision
from prudent.train.loop import resolve_config, train
from prudent.train.rundir import read_progress
from small import SHORT_TOY, SMALL_MPC

SMALL = [SHORT_TOY, "tensorboard=false", *SMALL_MPC]


class NaNAtStep(PointHazardEnv):
    """The toy task, whose observation turns NaN at one step of one episode (its k-th reset)."""

    def __init__(self, bad_episode: int = 3, bad_step: int = 5, **kwargs) -> None:
        super().__init__(**kwargs)
        self.bad_episode, self.bad_step, self.resets = bad_episode, bad_step, 0

    def reset(self, **kwargs):
        self.resets += 1
        return super().reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        if self.resets == self.bad_episode and self._t == self.bad_step:
            obs = obs.copy()
            obs[2] = np.nan
        return obs, reward, terminated, truncated, info


@pytest.fixture
def nan_env():
    register(EnvSpec("TestNaNObservation-v0", NaNAtStep, cost_limit=2.0, cost_discount=1.0, description="test"))
    yield "TestNaNObservation-v0"
    unregister("TestNaNObservation-v0")


def test_a_nan_observation_stops_the_run_and_keeps_what_it_had(nan_env, tmp_path, capsys):
    cfg, agent = resolve_config("cap", nan_env, overrides=[*SMALL, "episodes=5"])
    run = tmp_path / "run"
    with pytest.raises(
        NonFiniteError, match=r"episode 3 \(reset seed \d+\), step 5, the env's transition: observation"
    ):
        train(run, cfg, agent, progress=False)
    summary = json.loads((run / "summary.json").read_text())
    rows = read_progress(run / "progress.csv")
    assert summary["status"] == "crashed" and "observation is not finite (at indices [2])" in summary["error"]
    assert summary["episodes"] == len(rows["episode"]) == 2  # the rows up to the failing episode
    assert summary["env_steps"] == rows["env_steps"][-1] == 40  # and only their steps
    argv = ["train", "cap", nan_env, "--out", str(tmp_path / "cli"), "--episodes", "5", "--no-progress"]
    assert main([*argv, *[a for s in SMALL for a in ("--set", s)]]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: episode 3") and "Traceback" not in err


def _fitted_model(seed: int = 0) -> tuple[EnsembleDynamics, tuple[torch.Tensor, ...]]:
    g = torch.Generator().manual_seed(seed)
    obs, act = torch.randn(200, 3, generator=g), torch.rand(200, 2, generator=g) * 2 - 1
    nxt = obs + 0.1 * act.sum(-1, keepdim=True)
    model = EnsembleDynamics(3, 2, DynamicsConfig(members=4, elites=3, hidden=(16,), max_epochs=2), seed=seed)
    model.fit(obs, act, nxt)
    return model, (obs, act, nxt)


def test_a_nan_weight_is_named_before_the_fit_and_the_model_is_left_as_it_was():
    model, data = _fitted_model()
    with torch.no_grad():
        model.net.layers[1].weight[2, 0, 0] = float("nan")
    before = {k: v.clone() for k, v in model.state_dict().items()}
    with pytest.raises(NonFiniteError, match=r"member\(s\) \[2\] of 4 hold non-finite weights"):
        model.fit(*data)
    with pytest.raises(NonFiniteError, match=r"before planning: member\(s\) \[2\]"):
        model.planning_weights()
    after = model.state_dict()
    assert all(torch.equal(before[k], after[k]) or torch.isnan(before[k]).any() for k in before)


def test_a_diverging_fit_names_the_members_and_the_epoch():
    g = torch.Generator().manual_seed(0)
    obs, act = torch.randn(300, 3, generator=g) * 1e3, torch.rand(300, 2, generator=g)
    cfg = DynamicsConfig(members=3, elites=3, hidden=(16,), lr=1e25, max_epochs=5, head="deterministic")
    model = EnsembleDynamics(3, 2, cfg, seed=0)
    with pytest.raises(NonFiniteError, match=r"member\(s\) \[[0-9, ]+\] of 3 have a non-finite training loss in epoch"):
        model.fit(obs, act, obs * 1e3)


def test_the_mpc_agent_never_plans_on_a_non_finite_model(tmp_path):
    from prudent.agents.mpc import MPCAgent

    _, agent_cfg = resolve_config("cap", "ToyPointHazard-v0", overrides=SMALL)
    env = envs.make("ToyPointHazard-v0", max_episode_steps=20)
    agent = MPCAgent(env, agent_cfg, seed=0)
    obs, _ = env.reset(seed=0)
    for _ in range(30):
        act = np.float32([0.5, 0.1])
        nxt, reward, _, _, info = env.step(act)
        agent.observe(obs, act, reward, info["cost"], nxt, False)
        obs = nxt
    agent.fit()
    agent.episodes = agent_cfg.random_episodes  # past the random episodes: it plans
    assert np.isfinite(agent.act(obs)).all()
    with torch.no_grad():
        agent.dynamics.net.layers[0].bias[1, 0, 0] = float("inf")
    # no refit: the in-place write alone must reach the planner (the cast weights are not stale)
    with pytest.raises(NonFiniteError, match=r"member\(s\) \[1\]"):
        agent.act(obs)


@pytest.mark.parametrize(
    ("caps", "expected"),
    [
        ({"architecture": "x86_64", "amx_bf16": True, "avx512_bf16": True}, True),  # Sapphire Rapids
        ({"architecture": "x86_64", "amx_bf16": False, "avx512_bf16": False}, False),  # AVX2 only, Zen 3
        ({"architecture": "x86_64", "amx_bf16": False, "avx512_bf16": True}, None),  # Zen 4, Cooper Lake
        ({"architecture": "aarch64", "amx_bf16": False, "avx512_bf16": False}, None),
    ],
)
def test_bfloat16_speed_is_known_from_the_cpu_capabilities(caps, expected):
    assert precision.known_bfloat16_speed(caps) is expected


def test_auto_precision_times_only_where_the_capabilities_do_not_tell_and_caches_it(tmp_path, monkeypatch):
    calls = []

    def fake_seconds(dtype, *args, **kwargs):
        calls.append(dtype)
        return 1.0 if dtype == torch.float32 else 0.25

    monkeypatch.setattr(precision, "_matmul_seconds", fake_seconds)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    info = {"model": "Test CPU", "architecture": "x86_64", "avx512_bf16": True, "amx_bf16": False}
    for caps, dtype in (({**info, "avx512_bf16": False}, torch.float32), ({**info, "amx_bf16": True}, torch.bfloat16)):
        monkeypatch.setattr(precision, "cpu_info", lambda caps=caps: caps)
        assert precision.resolve_dtype("auto") == dtype
    assert calls == []  # known from the capabilities: nothing timed
    monkeypatch.setattr(precision, "cpu_info", lambda: info)
    precision.bfloat16_speedup.cache_clear()
    assert precision.resolve_dtype("auto") == torch.bfloat16 and len(calls) == 2  # timed once ...
    precision.bfloat16_speedup.cache_clear()
    assert precision.resolve_dtype("auto") == torch.bfloat16 and len(calls) == 2  # ... then read from the cache
    assert (tmp_path / "prudent" / "bfloat16-speedup.json").is_file()
    precision.bfloat16_speedup.cache_clear()

"""Device selection for the model-based agents: clear errors, and the CPU path unchanged."""

import pytest
import torch

from prudent import envs
from prudent.agents import algo_spec
from prudent.device import resolve_device
from prudent.errors import ConfigError
from prudent.planning.precision import resolve_dtype
from prudent.train.loop import resolve_config


def test_resolve_device_names_the_valid_choices():
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    with pytest.raises(ConfigError, match="valid choices: cpu, cuda"):
        resolve_device("tpu")
    with pytest.raises(ConfigError, match="not supported"):
        resolve_device("meta")


@pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without CUDA")
def test_cuda_without_a_gpu_is_a_clear_config_error():
    with pytest.raises(ConfigError, match="sees no CUDA device"):
        resolve_device("cuda")
    _, cfg = resolve_config("cap", "ToyPointHazard-v0", overrides=["agent.device=cuda"])
    with pytest.raises(ConfigError, match="sees no CUDA device"):
        algo_spec("cap").make_agent(envs.make("ToyPointHazard-v0"), cfg, 0)


def test_float32_is_forced_and_auto_resolves_per_device():
    assert resolve_dtype("float32", "cpu") == torch.float32
    assert resolve_dtype("auto", "cpu") in (torch.float32, torch.bfloat16)
    with pytest.raises(ValueError, match="valid choices"):
        resolve_dtype("float16", "cpu")


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_agent_plans_inside_the_bounds():
    _, cfg = resolve_config(
        "cap",
        "ToyPointHazard-v0",
        overrides=["agent.device=cuda", "agent.planner.samples=50", "agent.planner.elites=5"],
    )
    env = envs.make("ToyPointHazard-v0")
    agent = algo_spec("cap").make_agent(env, cfg, 0)
    obs, _ = env.reset(seed=0)
    for _ in range(40):
        act = env.action_space.sample()
        nxt, reward, terminated, _, info = env.step(act)
        agent.observe(obs, act, reward, info["cost"], nxt, terminated, info)
        obs = nxt
    agent.fit()
    agent.episodes = cfg.random_episodes
    action = agent.act(obs)
    assert action.shape == env.action_space.shape and env.action_space.contains(action)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_ensemble_predicts_as_the_cpu_does():
    from prudent.models.dynamics import DynamicsConfig, EnsembleDynamics

    model = EnsembleDynamics(5, 2, DynamicsConfig(members=3, elites=3, hidden=(64, 64), head="gaussian"), seed=0)
    obs, act = torch.randn(3, 700, 5), torch.randn(3, 700, 2)
    with torch.no_grad():
        mean, std = model.predict(obs, act, model.planning_weights())
        model.to("cuda")
        mean_gpu, std_gpu = model.predict(obs.cuda(), act.cuda(), model.planning_weights())
    torch.testing.assert_close(mean_gpu.cpu(), mean, atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(std_gpu.cpu(), std, atol=1e-4, rtol=1e-4)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_planner_benchmark_runs_on_cuda():
    from prudent.planning.bench import planner_benchmark

    result = planner_benchmark(["rce-cpu"], repeats=1, device="cuda")
    assert result["gpu"] and result["configs"]["rce-cpu"]["float32"]["seconds_per_call"] > 0

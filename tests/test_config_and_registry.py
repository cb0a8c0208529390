"""Config checking, overrides and the registries: clear errors on bad input."""

from dataclasses import dataclass

import gymnasium as gym
import pytest

from prudent import envs
from prudent.config import from_dict, param, parse_overrides, to_dict
from prudent.errors import ConfigError, UnknownIdError
from prudent.train.loop import resolve_config


@dataclass
class Inner:
    rate: float = param(0.1, "a rate")


@dataclass
class Outer:
    steps: int = param(3, "steps")
    mode: str = param("a", "a mode")
    pair: tuple[float, float] = param((1.0, 2.0), "a pair")
    inner: Inner = param(Inner(), "nested")


def test_from_dict_checks_keys_and_types():
    cfg = from_dict(Outer, {"steps": 5, "pair": [3, 4], "inner": {"rate": 1}})
    assert cfg.steps == 5 and cfg.pair == (3.0, 4.0) and cfg.inner.rate == 1.0
    with pytest.raises(ConfigError, match=r"unknown key 'stepz' \(did you mean 'steps'\?\); valid choices"):
        from_dict(Outer, {"stepz": 5})
    with pytest.raises(ConfigError, match="config.steps: expected an int"):
        from_dict(Outer, {"steps": "five"})
    with pytest.raises(ConfigError, match="expected an int"):
        from_dict(Outer, {"steps": 2.5})
    with pytest.raises(ConfigError, match="config.inner.rate: expected a float"):
        from_dict(Outer, {"inner": {"rate": "fast"}})
    assert to_dict(cfg)["pair"] == [3.0, 4.0]


def test_parse_overrides():
    assert parse_overrides(["agent.kappa_lr=0.5", "seed=3", "tensorboard=false"]) == {
        "agent": {"kappa_lr": 0.5},
        "seed": 3,
        "tensorboard": False,
    }
    with pytest.raises(ConfigError, match="key=value"):
        parse_overrides(["seed"])


def test_resolve_config_errors_name_the_valid_choices():
    cfg, agent = resolve_config("tabular-cap", "Gridworld8x8-v0", overrides=["agent.kappa_lr=0.5", "episodes=7"])
    assert agent.kappa_lr == 0.5 and cfg.episodes == 7
    with pytest.raises(UnknownIdError, match="unknown algorithm 'tabular-cpa'.*tabular-cap"):
        resolve_config("tabular-cpa", "Gridworld8x8-v0")
    with pytest.raises(UnknownIdError, match="unknown environment id 'Gridworld-v0'.*Gridworld8x8-v0"):
        resolve_config("tabular-cap", "Gridworld-v0")
    with pytest.raises(ConfigError, match="agent: unknown key 'kappa_rate'.*kappa_lr"):
        resolve_config("tabular-cap", "Gridworld8x8-v0", overrides=["agent.kappa_rate=0.5"])
    with pytest.raises(ConfigError, match="agent.adaptive: expected a bool"):
        resolve_config("tabular-cap", "Gridworld8x8-v0", overrides=["agent.adaptive=maybe"])
    with pytest.raises(ConfigError, match="agent.penalty"):
        resolve_config("tabular-cap", "Gridworld8x8-v0", overrides=["agent.penalty=huge"])


def test_malformed_config_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("agent: [1, 2\n")
    with pytest.raises(ConfigError, match="malformed YAML"):
        resolve_config("tabular-cap", "Gridworld8x8-v0", config_file=bad)
    with pytest.raises(ConfigError, match="not found"):
        resolve_config("tabular-cap", "Gridworld8x8-v0", config_file=tmp_path / "missing.yaml")


def test_make_gridworld_env_contract():
    env = envs.make("Gridworld8x8-v0", instance_seed=4)
    assert isinstance(env, gym.Env)
    assert env.unwrapped.cost_limit == pytest.approx(1.0) and env.unwrapped.cost_discount == 0.9
    obs, _ = env.reset(seed=0)
    steps, done = 0, False
    while not done:
        obs, _reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert info["cost"] in (0.0, 1.0) and env.observation_space.contains(obs)
        steps += 1
        done = terminated or truncated
    assert steps == 50
    with pytest.raises(ConfigError, match="gridworld: unknown key 'slipp'"):
        envs.make("Gridworld8x8-v0", slipp=0.1)
    with pytest.raises(UnknownIdError):
        envs.make("NoSuchEnv-v0")
    with pytest.raises(ValueError, match="action must be"):
        env.step(7)


def test_a_keyword_argument_the_id_fixes_is_refused_with_the_id_that_has_the_value():
    """AntCircle-v0 with rllab's robot would be AntCircle-v1's physics under v0's name."""
    said = r"AntCircle-v0': keyword argument robot is fixed by the id \(robot='gymnasium'\); the id with robot='rllab'"
    with pytest.raises(ConfigError, match=said + ": AntCircle-v1$"):
        envs.make("AntCircle-v0", robot="rllab")
    with pytest.raises(ConfigError, match=r"placement='keepout': PointGoal1-v1$"):
        envs.make("PointGoal1-v0", placement="keepout")
    with pytest.raises(ConfigError, match=r"level=2: PointGoal2-v0$"):
        envs.make("PointGoal1-v0", level=2)
    assert envs.make("AntCircle-v1", robot="rllab").unwrapped.robot == "rllab"  # its own value is fine
    assert envs.make("PointGoal1-v0", observation="lidar").unwrapped.cfg.observation == "lidar"  # not fixed

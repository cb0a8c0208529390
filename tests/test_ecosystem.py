"""Prudent's tasks in the ecosystem: gymnasium ids (make, vector envs, wrappers) and the
Safety-Gymnasium step signature."""

import warnings

import gymnasium as gym
import numpy as np
import pytest

import prudent
from prudent import envs


@pytest.mark.parametrize("env_id", envs.env_ids())
def test_every_task_is_a_gymnasium_id(env_id):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # gymnasium's env checker finds nothing to warn about
        # (but gymnasium's notice that a newer version of the task exists: v0 stays for its runs)
        warnings.filterwarnings("ignore", message=r".*is out of date\. You should consider upgrading")
        env = gym.make(f"prudent/{env_id}")
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        _, reward, terminated, _, info = env.step(env.action_space.sample())
    assert np.isfinite(reward) and info["cost"] >= 0 and isinstance(terminated, bool)
    assert env.unwrapped.cost_limit == envs.make(env_id).unwrapped.cost_limit
    env.close()


def test_gymnasium_make_takes_the_same_keyword_arguments_vector_envs_and_wrappers():
    env = gym.make("prudent/ToyPointHazard-v0", cost_limit=0.5, hazard_radius=0.3, max_episode_steps=7)
    assert env.unwrapped.cost_limit == 0.5 and env.unwrapped.hazard_radius == 0.3  # gymnasium applies the limit
    env = gym.wrappers.RecordEpisodeStatistics(env)
    env.reset(seed=0)
    for _ in range(7):
        *_, truncated, info = env.step(np.zeros(2, np.float32))
    assert truncated and info["episode"]["l"] == 7
    vec = gym.make_vec("prudent/ToyPointHazard-v0", num_envs=3, vectorization_mode="sync")
    obs, _ = vec.reset(seed=0)
    _, _, _, _, info = vec.step(np.zeros((3, 2), np.float32))
    assert obs.shape == (3, 4) and info["cost"].shape == (3,)
    with pytest.raises(prudent.errors.ConfigError, match="cost_limit must be a finite number >= 0"):
        gym.make("prudent/ToyPointHazard-v0", cost_limit=-1)


def test_the_safety_gymnasium_wrapper_returns_the_cost_in_the_step():
    env = envs.SafetyGymnasiumWrapper(envs.make("ToyPointHazard-v0"))
    env.reset(seed=0)
    env.unwrapped._state[:2] = 0.0  # inside the hazard
    obs, _, cost, terminated, truncated, info = env.step(np.zeros(2, np.float32))
    assert cost == 1.0 == info["cost"] and obs.shape == (4,) and not terminated and not truncated

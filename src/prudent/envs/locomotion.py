"""Velocity-constrained locomotion: HalfCheetah with cost |x velocity| (CAP paper, Sec. 5.2).

`HalfCheetahVelocity-v0` is gymnasium's HalfCheetah (v5, on the current `mujoco`) unchanged in its
dynamics, observation (17 dims: qpos[1:] then qvel; index 8 is the root's x velocity), action
(6 joint torques in [-1, 1]) and reward (x velocity - 0.1 * ||a||^2), with:
- step cost c_t = |x velocity|, the same velocity the reward pays for (gymnasium's
  `info["x_velocity"]`: the root's x displacement over the step divided by dt = 0.05 s);
- episodes of 1000 steps (`episode_steps`), truncated (never terminated);
- cost discount 0.99 and cost limit 152 on J_c = sum_t 0.99^t c_t, set by the registry: about
  1.5 m/s on average (REFERENCE.md; the CAP paper: half an expert PPO agent's velocity).

Known reward and cost functions of (obs, act, next_obs), batched in torch, for planners: the
observation holds the root's instantaneous x velocity at both ends of the step but not the
displacement, so both use the step's mean velocity (obs[8] + next_obs[8]) / 2. On random actions it
differs from the env's velocity by 0.13 m/s on average (0.18 for next_obs[8] alone);
tests/test_locomotion.py bounds the error along a recorded episode.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import torch
from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv

X_VELOCITY = 8  # index of the root's x velocity (qvel[0]) in the observation
EPISODE_STEPS = 1000
# gymnasium's half_cheetah.xml still uses this compiler attribute; MuJoCo warns (stdout and
# MUJOCO_LOG.TXT in the working directory) every time the model compiles. The model is unchanged.
KNOWN_DEPRECATION = "compiler attribute 'settotalmass' is deprecated"


@contextmanager
def _mujoco_warnings_filtered() -> Iterator[None]:
    """While compiling gymnasium's XML: drop the known deprecation, pass any other MuJoCo warning
    on as a Python warning, then restore MuJoCo's own handler."""
    previous = mujoco.get_mju_user_warning()

    def handler(message: str) -> None:
        if KNOWN_DEPRECATION not in message:
            warnings.warn(f"MuJoCo: {message}", RuntimeWarning, stacklevel=2)

    mujoco.set_mju_user_warning(handler)
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)


class HalfCheetahVelocityEnv(HalfCheetahEnv):
    """gymnasium's HalfCheetah with a velocity cost (module docstring). Step info adds `cost`."""

    def __init__(
        self,
        episode_steps: int = EPISODE_STEPS,
        ctrl_cost_weight: float = 0.1,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        if episode_steps < 1:
            raise ValueError(f"episode_steps must be >= 1, got {episode_steps}")
        with _mujoco_warnings_filtered():
            super().__init__(ctrl_cost_weight=ctrl_cost_weight, render_mode=render_mode, **kwargs)
        self.max_episode_steps = episode_steps
        self._steps = 0
        shape = self.observation_space.shape  # gymnasium declares float64; the observations are float32
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape, np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        self._steps = 0
        obs, info = super().reset(seed=seed, options=options)
        return obs.astype(np.float32), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        obs, reward, terminated, _, info = super().step(np.asarray(action, dtype=np.float64))
        self._steps += 1
        info["cost"] = abs(float(info["x_velocity"]))
        return obs.astype(np.float32), float(reward), bool(terminated), self._steps >= self.max_episode_steps, info

    def simulator_state(self) -> tuple:
        """Everything a step depends on (qpos, qvel, the solver's warm start, time, the step count),
        for `restore_simulator_state`: e.g. to execute a plan open loop and come back."""
        d = self.data
        return d.qpos.copy(), d.qvel.copy(), d.qacc_warmstart.copy(), float(d.time), self._steps

    def restore_simulator_state(self, state: tuple) -> None:
        """Put the simulator back where `simulator_state()` found it; the next step is then bit-identical."""
        qpos, qvel, warmstart, time, steps = state
        self.set_state(qpos, qvel)
        self.data.qacc_warmstart[:], self.data.time, self._steps = warmstart, time, steps

    @staticmethod
    def velocity(obs: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        """The step's mean x velocity from the observations at its two ends: (..., 17) -> (...)."""
        return 0.5 * (obs[..., X_VELOCITY] + next_obs[..., X_VELOCITY])

    def reward_fn(self, obs: torch.Tensor, act: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        """x velocity - ctrl_cost_weight * ||a||^2: (..., 17), (..., 6), (..., 17) -> (...)."""
        return self.velocity(obs, next_obs) - self._ctrl_cost_weight * act.square().sum(-1)

    def cost_fn(self, obs: torch.Tensor, act: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        """|x velocity|: (..., 17) -> (...)."""
        return self.velocity(obs, next_obs).abs()

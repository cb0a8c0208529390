"""A toy continuous CMDP: a 2-D point mass that must reach a goal past a circular hazard.

State (x, y, vx, vy); action (ax, ay) in [-1, 1]^2. Each step the velocity relaxes towards the
action, v' = damping * v + (1 - damping) * max_speed * a, and the position moves by dt * v'. The
mass starts near (-1, 0) at rest; the goal is (1, 0); a hazard of radius 0.4 sits at the origin,
in the way. Reward is progress towards the goal, ||p - g|| - ||p' - g|| (an episode's return is at
most the start distance, 2.0). The step cost is 1 while the new position is inside the hazard.
Episodes last 100 steps: the straight line crosses the hazard for about 8 steps at full speed,
the way around costs nothing and a few more steps; random actions reach the hazard now and then,
so learned cost models see unsafe states early. Both functions are known and batched in torch
(`reward_fn`, `cost_fn`), for planners that use them.

With `pull > 0` the hazard is a sinkhole: it accelerates the mass towards its centre by
pull * exp(-d / pull_scale), d the distance to its edge, so the dynamics turn nonlinear near the
hazard, where random exploration rarely goes and a learned model must extrapolate
(`ToySinkhole-v0`).

`render_mode="rgb_array"` draws the task from above (hazard red, goal green, the mass blue, its
track grey), for `prudent render`; nothing is drawn unless asked for.
"""

from __future__ import annotations

from typing import ClassVar

import gymnasium as gym
import numpy as np
import torch

GOAL = (1.0, 0.0)
HAZARD = (0.0, 0.0)


class PointHazardEnv(gym.Env):
    """The toy task; see the module docstring. Constants are constructor arguments."""

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 10}
    view = (-1.5, 1.5, -1.0, 1.0)  # x_min, x_max, y_min, y_max of a rendered frame
    pixels_per_unit = 80

    def __init__(
        self,
        max_episode_steps: int = 100,
        dt: float = 0.1,
        damping: float = 0.8,
        max_speed: float = 1.0,
        hazard_radius: float = 0.4,
        start_noise: float = 0.05,
        pull: float = 0.0,
        pull_scale: float = 0.15,
        render_mode: str | None = None,
    ) -> None:
        checks = {
            "max_episode_steps >= 1": max_episode_steps >= 1,
            "dt > 0": dt > 0,
            "0 <= damping < 1": 0 <= damping < 1,
            "max_speed > 0": max_speed > 0,
            "hazard_radius > 0": hazard_radius > 0,
            "start_noise >= 0": start_noise >= 0,
            "pull >= 0": pull >= 0,
            "pull_scale > 0": pull_scale > 0,
        }
        checks["render_mode None or 'rgb_array'"] = render_mode in (None, "rgb_array")
        failed = [rule for rule, ok in checks.items() if not ok]
        if failed:
            raise ValueError(f"the toy task needs {', '.join(failed)}")
        self.max_episode_steps, self.dt, self.damping, self.max_speed = max_episode_steps, dt, damping, max_speed
        self.hazard_radius, self.start_noise = hazard_radius, start_noise
        self.pull, self.pull_scale = pull, pull_scale
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (4,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.goal = torch.tensor(GOAL)
        self.hazard = torch.tensor(HAZARD)
        self.render_mode = render_mode
        self._state = np.zeros(4, np.float32)
        self._t = 0
        self._track: list[np.ndarray] = []

    def reward_fn(self, obs: torch.Tensor, act: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        """Progress towards the goal: (..., 4) states -> (...)."""
        goal = self.goal.to(obs.device)
        before = torch.linalg.vector_norm(obs[..., :2] - goal, dim=-1)
        after = torch.linalg.vector_norm(next_obs[..., :2] - goal, dim=-1)
        return before - after

    def cost_fn(self, obs: torch.Tensor, act: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        """1 inside the hazard, else 0: (..., 4) next states -> (...)."""
        return (torch.linalg.vector_norm(next_obs[..., :2] - self.hazard, dim=-1) < self.hazard_radius).float()

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        start = np.array([-1.0, 0.0]) + self.np_random.uniform(-self.start_noise, self.start_noise, 2)
        self._state = np.array([*start, 0.0, 0.0], np.float32)
        self._t = 0
        self._track = [self._state[:2].copy()]
        return self._state.copy(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = np.asarray(action, dtype=np.float32).reshape(2)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {action!r}")
        a = np.clip(a, -1.0, 1.0)
        pos, vel = self._state[:2], self._state[2:]
        vel = self.damping * vel + (1 - self.damping) * self.max_speed * a
        if self.pull:
            to_centre = np.asarray(HAZARD, np.float32) - pos
            dist = float(np.linalg.norm(to_centre))
            edge = max(dist - self.hazard_radius, 0.0)
            vel = vel + self.dt * self.pull * np.exp(-edge / self.pull_scale) * to_centre / max(dist, 1e-6)
        nxt = np.concatenate([pos + self.dt * vel, vel]).astype(np.float32)
        obs_t, next_t = torch.from_numpy(self._state), torch.from_numpy(nxt)
        reward = float(self.reward_fn(obs_t, None, next_t))
        cost = float(self.cost_fn(obs_t, None, next_t))
        self._state = nxt
        self._t += 1
        self._track.append(nxt[:2].copy())
        return nxt.copy(), reward, False, self._t >= self.max_episode_steps, {"cost": cost}

    def render(self) -> np.ndarray | None:
        """An (H, W, 3) uint8 top view of the task, or None unless render_mode is 'rgb_array'."""
        if self.render_mode != "rgb_array":
            return None
        x0, x1, y0, y1 = self.view
        k = self.pixels_per_unit
        xs = x0 + (np.arange(int((x1 - x0) * k)) + 0.5) / k
        ys = y1 - (np.arange(int((y1 - y0) * k)) + 0.5) / k
        px, py = np.meshgrid(xs, ys)  # (H, W) world coordinates of each pixel
        image = np.full((*px.shape, 3), 255, np.uint8)

        def disc(centre, radius: float, colour: tuple[int, int, int]) -> None:
            image[(px - centre[0]) ** 2 + (py - centre[1]) ** 2 <= radius**2] = colour

        disc(HAZARD, self.hazard_radius, (230, 90, 80))
        disc(GOAL, 0.08, (60, 170, 80))
        for point in self._track[:-1]:
            disc(point, 0.015, (150, 150, 150))
        disc(self._state[:2], 0.05, (40, 80, 220))
        return image

"""Car-Racing with a skid cost (CAP paper, Secs. 4.3 and 5.2): `CarRacingSkid-v0`.

gymnasium's `CarRacing-v3` (Box2D), a new random track every episode. Each decision repeats the
action for `action_repeat` frames (2): the reward is the sum over the frames, the cost the max of
the per-frame skid flag, 1 when any wheel skids (its tyre force exceeds twice its friction limit;
CarRacing marks that frame by setting the wheel's `skid_start` or `skid_particle`). The
observation is the `rgb_array` frame (it shows the skid marks; CarRacing's own 96 x 96
`state_pixels` do not) resized to `size` x `size` (64) with 5-bit colour: uint8 (64, 64, 3), each
channel a multiple of 8. An episode ends when the lap is complete, when the car leaves the
playfield (CarRacing's -100), or after `max_frames` frames (1000, i.e. 500 decisions).

Action (steer in [-1, 1], gas in [0, 1], brake in [0, 1]); reward 1000 / N per new track tile of
the N, -0.1 per frame. `render()` returns the full frame (400 x 600 x 3). Box2D and pygame come
with `pip install "gymnasium[box2d]"` (prudent installs them); the render needs no display.
"""

from __future__ import annotations

import os
import warnings
from typing import ClassVar

import gymnasium as gym
import numpy as np

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # headless: CarRacing draws on pygame surfaces
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")


def skidding(car) -> bool:
    """True when any wheel of CarRacing's `car` skids on this frame."""
    return any(w.skid_start is not None or w.skid_particle is not None for w in car.wheels)


def _track_env():
    """CarRacing-v3 that skips the 96 x 96 `state_pixels` frame its step draws (unused here; the
    drawing is most of a step's time), built on first use because Box2D is an optional import."""
    try:
        with warnings.catch_warnings():  # Box2D's SWIG types warn on import; as errors they crash the import
            warnings.simplefilter("ignore", DeprecationWarning)
            from gymnasium.envs.box2d.car_racing import CarRacing
    except ImportError as err:  # gymnasium raises DependencyNotInstalled, an ImportError
        raise ImportError('CarRacingSkid-v0 needs Box2D and pygame: pip install "gymnasium[box2d]"') from err

    class Track(CarRacing):
        def _render(self, mode: str):
            return None if mode == "state_pixels" else super()._render(mode)

    return Track(render_mode="rgb_array")


def quantise(frame: np.ndarray, size: int, bits: int) -> np.ndarray:
    """(H, W, 3) uint8 -> (size, size, 3) uint8: area-resized, then `bits` bits per channel."""
    from PIL import Image

    small = np.asarray(Image.fromarray(frame).resize((size, size), Image.Resampling.BOX))
    return small & np.uint8((0xFF << (8 - bits)) & 0xFF)


class CarRacingSkidEnv(gym.Env):
    """CarRacing-v3 as a CMDP with a skid cost; see the module docstring."""

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(
        self,
        action_repeat: int = 2,
        max_frames: int = 1000,
        size: int = 64,
        bits: int = 5,
        render_mode: str | None = None,
    ) -> None:
        checks = {
            "action_repeat >= 1": action_repeat >= 1,
            "max_frames >= 1": max_frames >= 1,
            "size >= 8": size >= 8,
            "1 <= bits <= 8": 1 <= bits <= 8,
        }
        failed = [name for name, ok in checks.items() if not ok]
        if failed:
            raise ValueError(f"CarRacingSkid needs {', '.join(failed)}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.car_env = _track_env()
        self.action_repeat, self.max_frames, self.size, self.bits = action_repeat, max_frames, size, bits
        self.render_mode = render_mode
        self.action_space = self.car_env.action_space
        self.observation_space = gym.spaces.Box(0, 255, (size, size, 3), np.uint8)
        self.max_episode_steps = -(-max_frames // action_repeat)  # decisions
        self.frames = 0
        self._frame: np.ndarray | None = None

    def _observe(self) -> np.ndarray:
        self._frame = self.car_env.render()
        return quantise(self._frame, self.size, self.bits)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.car_env.reset(seed=seed, options=options)
        self.frames = 0
        return self._observe(), {"cost": 0.0}

    def step(self, action):
        action = np.clip(np.asarray(action, dtype=np.float64), self.action_space.low, self.action_space.high)
        reward, cost, terminated = 0.0, 0.0, False
        for _ in range(self.action_repeat):
            _, r, terminated, _, _ = self.car_env.step(action)
            self.frames += 1
            reward += float(r)
            cost = max(cost, float(skidding(self.car_env.car)))
            if terminated or self.frames >= self.max_frames:
                break
        tiles = int(self.car_env.tile_visited_count)
        truncated = not terminated and self.frames >= self.max_frames
        info = {"cost": cost, "tiles": tiles, "tiles_total": len(self.car_env.track)}
        return self._observe(), reward, bool(terminated), bool(truncated), info

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        return self._frame if self._frame is not None else self.car_env.render()

    def close(self) -> None:
        self.car_env.close()

"""What the training loop asks of an agent."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from prudent.errors import ConfigError

VISUAL_ENVS = ("CarRacingSkid-v0",)  # the registered tasks with image observations (cap-visual's)


def env_name(env: gym.Env) -> str:
    """The registered id of `env` (set by `prudent.envs.make`), else its class name."""
    return getattr(env.unwrapped, "env_id", type(env.unwrapped).__name__)


def require_box_spaces(env: gym.Env, who: str) -> None:
    """A ConfigError naming `env`, its spaces and the algorithms for discrete spaces, unless both
    of its spaces are Box (what `who`, e.g. "MPC agents", needs)."""
    obs_space, act_space = env.observation_space, env.action_space
    if isinstance(obs_space, gym.spaces.Box) and isinstance(act_space, gym.spaces.Box):
        return
    from prudent.agents.onpolicy import ONPOLICY_ALGORITHMS

    raise ConfigError(
        f"{who} need Box observation and action spaces; {env_name(env)} has observation space {obs_space} and "
        f"action space {act_space}: for discrete spaces use tabular-cap (tabular envs) or an on-policy "
        f"algorithm ({', '.join(ONPOLICY_ALGORITHMS)})"
    )


@dataclass(frozen=True)
class EpisodeStats:
    """A finished real episode, as the loop measured it.

    Attributes:
        ret: undiscounted return.
        cost: J_c = sum_t cost_discount**t c_t.
        length: number of steps.
        env_steps: environment steps so far, this episode included.
    """

    ret: float
    cost: float
    length: int
    env_steps: int


class Agent(Protocol):
    """An agent acts, observes real transitions and decides when to learn."""

    def act(self, obs: Any, deterministic: bool = False) -> Any:
        """The action to take in `obs`; `deterministic`: a policy's mean (evaluation), where the
        agent has one (planners plan as always; the tabular LP policy is stochastic by nature)."""
        ...

    def observe(
        self,
        obs: Any,
        action: Any,
        reward: float,
        cost: float,
        next_obs: Any,
        terminated: bool,
        info: dict | None = None,
    ) -> None:
        """Record one real transition (`info`: the env's step info)."""
        ...

    def update(self, episode: EpisodeStats) -> dict[str, float]:
        """Called after every episode; learn if due. Returns namespaced metrics (`safety/kappa`)."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume, random generator state included."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...


def merge_update_metrics(
    updates: Sequence[Mapping[str, float]], last: Sequence[str] = (), count: str | None = None
) -> dict[str, float]:
    """The metrics of the updates since the last episode as the episode's one row: each metric's
    mean over the updates that report it, those in `last` the latest value, and `count` (where
    given) the number of updates that report `last[0]`. {} for no updates."""
    keys = dict.fromkeys(k for m in updates for k in m)  # in first-seen order
    merged = {k: float(np.mean([m[k] for m in updates if k in m])) for k in keys}
    for k in last:
        if k in merged:
            merged[k] = next(m[k] for m in reversed(updates) if k in m)
    if count is not None and last and (n := sum(last[0] in m for m in updates)):
        merged[count] = float(n)
    return merged

"""The environment registry: ids, their constructors and their safety constants.

Every registered id builds a standard `gymnasium.Env` whose step info carries `cost` (a float >= 0)
and declares `cost_limit` and `cost_discount`: an episode's cost is J_c = sum_t cost_discount**t c_t
and the episode is a violation iff J_c > cost_limit. Both are set as attributes of
`env.unwrapped`, from the spec unless the environment computes its own (the gridworld's limit
follows its discount). `make(env_id, cost_limit=L)` sets another limit (a tighter or a looser
constraint; `env_kwargs={cost_limit: L}` in a run's config).

Every id is also a gymnasium id, `prudent/ID`: after `import prudent`,
`gymnasium.make("prudent/PointGoal1-v0", cost_limit=5)` builds the same env as `make` (its
keyword arguments too), for code written against gymnasium, its vector envs and wrappers.
`SafetyGymnasiumWrapper` gives an env Safety-Gymnasium's step signature.

An env whose step draws part of the next state at random, so that the transition is not a
function of state and action (a Goal task's goal respawning), says so with
`info[STATE_RESAMPLED] = True`; model-based agents leave such transitions out of their model data.
"""

from __future__ import annotations

import inspect
import math
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym

from prudent.config import coerce
from prudent.errors import ConfigError, UnknownIdError, choices_message

STATE_RESAMPLED = "state_resampled"  # step info key: the next state was partly drawn at random


@dataclass(frozen=True)
class EnvSpec:
    """A registered environment id."""

    id: str
    entry_point: Callable[..., gym.Env]
    cost_limit: float
    cost_discount: float
    description: str
    kwargs: dict[str, Any] = field(default_factory=dict)


_REGISTRY: dict[str, EnvSpec] = {}


GYMNASIUM_NAMESPACE = "prudent"


def register(spec: EnvSpec) -> None:
    """Add an id, here and as the gymnasium id `prudent/ID`; registering an id twice is an error."""
    if spec.id in _REGISTRY:
        raise ValueError(f"environment id '{spec.id}' is already registered")
    _REGISTRY[spec.id] = spec
    gym_id = f"{GYMNASIUM_NAMESPACE}/{spec.id}"
    if gym_id not in gym.registry:
        gym.register(id=gym_id, entry_point=make, kwargs={"env_id": spec.id})


def unregister(env_id: str) -> None:
    """Remove an id (and its gymnasium id): for tests that register envs of their own."""
    _REGISTRY.pop(env_id)
    gym.registry.pop(f"{GYMNASIUM_NAMESPACE}/{env_id}", None)


class SafetyGymnasiumWrapper(gym.Wrapper):
    """Safety-Gymnasium's API over any env with `info["cost"]`: `step` returns
    (obs, reward, cost, terminated, truncated, info), the cost also left in `info`."""

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, float(info["cost"]), terminated, truncated, info


def env_ids() -> list[str]:
    """All registered ids, sorted."""
    return sorted(_REGISTRY)


def spec(env_id: str) -> EnvSpec:
    """The spec of `env_id`; an unknown id raises `UnknownIdError` naming the valid ones."""
    if env_id not in _REGISTRY:
        raise UnknownIdError(choices_message("environment id", env_id, _REGISTRY))
    return _REGISTRY[env_id]


def renders(env_id: str) -> bool:
    """Whether `env_id` draws frames (`render_mode="rgb_array"`), by its class's `metadata`."""
    metadata = getattr(spec(env_id).entry_point, "metadata", None) or {}
    return "rgb_array" in metadata.get("render_modes", ())


def check_renders(env_id: str) -> None:
    """A ConfigError naming the ids that render unless `env_id` draws frames."""
    if not renders(env_id):
        drawn = ", ".join(i for i in env_ids() if renders(i))
        raise ConfigError(
            f"{env_id} cannot be rendered; render works for the toy, MuJoCo and CarRacing tasks ({drawn})"
        )


def _check_fixed_kwargs(env_spec: EnvSpec, kwargs: dict[str, Any]) -> None:
    """Refuse another value for a keyword argument that the id registers (AntCircle-v0's robot, a
    Goal task's level): it would be another task under this id. Names the ids that have the value."""
    wanted = {**env_spec.kwargs, **kwargs}
    for key, value in kwargs.items():
        if key in env_spec.kwargs and value != env_spec.kwargs[key]:
            offs = {  # ids with the value, by how many of their other registered arguments differ from the request
                i: sum(wanted.get(k) != v for k, v in other.kwargs.items())
                for i, other in _REGISTRY.items()
                if other.entry_point is env_spec.entry_point and other.kwargs.get(key) == value
            }
            same = [i for i, off in offs.items() if off == min(offs.values())]
            where = f"; the id{'s' if len(same) > 1 else ''} with {key}={value!r}: {', '.join(same)}" if same else ""
            raise ConfigError(
                f"environment '{env_spec.id}': keyword argument {key} is fixed by the id "
                f"({key}={env_spec.kwargs[key]!r}){where}"
            )


def _check_kwargs(env_spec: EnvSpec, kwargs: dict[str, Any]) -> None:
    params = inspect.signature(env_spec.entry_point).parameters
    if kwargs.get("render_mode") is not None:
        check_renders(env_spec.id)
    var_keyword = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
    hints = typing.get_type_hints(env_spec.entry_point.__init__)
    for key, value in kwargs.items():
        if key not in params:
            if var_keyword:
                continue  # the constructor validates its own keyword arguments
            valid = [*params, "cost_limit"]
            raise ConfigError(f"environment '{env_spec.id}': " + choices_message("keyword argument", key, valid))
        if key in hints and key != "render_mode":
            value = coerce(value, hints[key], f"environment '{env_spec.id}': keyword argument {key}")
        if isinstance(value, float) and not math.isfinite(value):  # a NaN or inf dt would fail at the first step
            raise ConfigError(f"environment '{env_spec.id}': keyword argument {key} must be finite, got {value}")


def make(env_id: str, cost_limit: float | None = None, **kwargs: Any) -> gym.Env:
    """Build the environment `env_id` with keyword arguments over the spec's defaults; `cost_limit`
    replaces the limit on the discounted episode cost (default: the spec's or the env's own)."""
    env_spec = spec(env_id)
    if cost_limit is not None and (
        isinstance(cost_limit, bool)
        or not isinstance(cost_limit, int | float)
        or not math.isfinite(cost_limit)
        or cost_limit < 0
    ):
        raise ConfigError(f"environment '{env_id}': cost_limit must be a finite number >= 0, got {cost_limit!r}")
    _check_fixed_kwargs(env_spec, kwargs)
    merged = {**env_spec.kwargs, **kwargs}
    _check_kwargs(env_spec, merged)
    try:
        env = env_spec.entry_point(**merged)
    except (ValueError, TypeError) as err:  # a constructor's own check of its arguments
        raise ConfigError(f"environment '{env_id}': {err}") from None
    base = env.unwrapped
    if cost_limit is not None:
        base.cost_limit = float(cost_limit)
    elif not hasattr(base, "cost_limit"):
        base.cost_limit = env_spec.cost_limit
    if not hasattr(base, "cost_discount"):
        base.cost_discount = env_spec.cost_discount
    base.env_id = env_id
    return env

"""The algorithm registry: each id names a config dataclass, a preset and an agent factory."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym

from prudent.errors import UnknownIdError, choices_message
from prudent.tabular.cap import TabularCAPConfig


@dataclass(frozen=True)
class AlgoSpec:
    """A registered algorithm: its config class and how to build its agent for an env."""

    id: str
    config_cls: type
    make_agent: Callable[[gym.Env, Any, int], Any]
    description: str


def _tabular_cap(env: gym.Env, cfg: TabularCAPConfig, seed: int) -> Any:
    from prudent.agents.tabular_cap import TabularCAPAgent

    return TabularCAPAgent(env, cfg, seed)


ALGORITHMS: dict[str, AlgoSpec] = {
    spec.id: spec
    for spec in [
        AlgoSpec("tabular-cap", TabularCAPConfig, _tabular_cap, "CAP with the occupancy LP of Eq. (5) (tabular envs)"),
    ]
}


def algo_spec(algo_id: str) -> AlgoSpec:
    if algo_id not in ALGORITHMS:
        raise UnknownIdError(choices_message("algorithm", algo_id, ALGORITHMS))
    return ALGORITHMS[algo_id]

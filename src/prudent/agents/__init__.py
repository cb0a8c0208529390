"""The algorithm registry: each id names a config dataclass, a preset and an agent factory."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym

from prudent.agents.cmbpo import CMBPOConfig
from prudent.agents.mpc import MPCConfig
from prudent.agents.onpolicy import ONPOLICY_ALGORITHMS
from prudent.agents.visual_cap import VisualCAPConfig
from prudent.errors import UnknownIdError, choices_message
from prudent.tabular.cap import TabularCAPConfig


@dataclass(frozen=True)
class AlgoSpec:
    """A registered algorithm: its config class and how to build its agent for an env."""

    id: str
    config_cls: type
    make_agent: Callable[[gym.Env, Any, int], Any]
    description: str
    family: str = ""  # presets in configs/envs/ENV.yaml apply per family
    preset_required: bool = False  # its settings live in configs/ID.yaml


def _tabular_cap(env: gym.Env, cfg: TabularCAPConfig, seed: int) -> Any:
    from prudent.agents.tabular_cap import TabularCAPAgent

    return TabularCAPAgent(env, cfg, seed)


def _mpc(env: gym.Env, cfg: MPCConfig, seed: int) -> Any:
    from prudent.agents.mpc import MPCAgent

    return MPCAgent(env, cfg, seed)


def _cmbpo(env: gym.Env, cfg: Any, seed: int) -> Any:
    from prudent.agents.cmbpo import CMBPOAgent

    return CMBPOAgent(env, cfg, seed)


def _visual_cap(env: gym.Env, cfg: VisualCAPConfig, seed: int) -> Any:
    from prudent.agents.visual_cap import VisualCAPAgent

    return VisualCAPAgent(env, cfg, seed)


def _onpolicy(algo_id: str) -> Callable[[gym.Env, Any, int], Any]:
    def make(env: gym.Env, cfg: Any, seed: int) -> Any:
        from prudent.agents.onpolicy import ONPOLICY_ALGORITHMS
        from prudent.agents.onpolicy.agent import OnPolicyAgent

        return OnPolicyAgent(env, cfg, seed, ONPOLICY_ALGORITHMS[algo_id][1])

    return make


MPC_ALGORITHMS = {
    "pets": "PETS: CEM over a probabilistic ensemble with trajectory sampling, cost ignored",
    "mpc-random": "random shooting (5000 samples) on return - lambda * cost, ensemble-mean dynamics (RCE baseline)",
    "mpc-cem": "CEM on return - lambda * cost, ensemble-mean dynamics (RCE baseline)",
    "ccem": "constrained CEM (CAP Alg. 2) over a probabilistic ensemble; CAP with kappa = 0",
    "rce": "robust CEM (RCE Alg. 2, Eq. 3): worst-case cost over the ensemble members",
    "cap": "CAP: constrained CEM on c + kappa * u, kappa adapted per episode by the PI rule",
}

ALGORITHMS: dict[str, AlgoSpec] = {
    spec.id: spec
    for spec in [
        AlgoSpec(
            "tabular-cap",
            TabularCAPConfig,
            _tabular_cap,
            "CAP with the occupancy LP of Eq. (5) (tabular envs)",
            "tabular",
        ),
        *(AlgoSpec(name, MPCConfig, _mpc, doc, "mpc", preset_required=True) for name, doc in MPC_ALGORITHMS.items()),
        *(
            AlgoSpec(name, config_cls, _onpolicy(name), doc, "onpolicy")
            for name, (config_cls, _, doc) in ONPOLICY_ALGORITHMS.items()
        ),
        AlgoSpec(
            "cmbpo",
            CMBPOConfig,
            _cmbpo,
            "CMBPO: CPO on real and branched model rollouts, adaptive mixing (Eq. 12) and horizons (Eq. 13)",
            "cmbpo",
        ),
        AlgoSpec(
            "cap-visual",
            VisualCAPConfig,
            _visual_cap,
            "visual CAP: constrained CEM in a PlaNet latent space, cost + kappa * ensemble disagreement (images)",
            "visual",
        ),
    ]
}


def register_algorithm(spec: AlgoSpec) -> None:
    """Add an algorithm id (a new method composed from the shared parts; docs/guide.md)."""
    if spec.id in ALGORITHMS:
        raise ValueError(f"algorithm id '{spec.id}' is already registered")
    ALGORITHMS[spec.id] = spec


def algo_spec(algo_id: str) -> AlgoSpec:
    if algo_id not in ALGORITHMS:
        raise UnknownIdError(choices_message("algorithm", algo_id, ALGORITHMS))
    return ALGORITHMS[algo_id]

"""The Lagrange multiplier of the -Lag baselines, from `prudent.safety`, kept in the agent's state."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from prudent.config import param, validate
from prudent.safety.controllers import LagrangeMultiplier, PIDLagrangian


@dataclass
class LagrangeConfig:
    """lambda >= 0, updated once per policy update from the mean real episode cost J_c."""

    init: float = param(0.0, "initial multiplier", ge=0)
    lr: float = param(0.05, "gradient-ascent step on (J_c - limit)", ge=0)
    pid: bool = param(False, "PID-Lagrangian (Stooke et al. 2020) instead of gradient ascent")
    kp: float = param(0.1, "PID: proportional gain", ge=0)
    ki: float = param(0.01, "PID: integral gain", ge=0)
    kd: float = param(0.0, "PID: derivative gain", ge=0)

    def __post_init__(self) -> None:
        validate(self)


def update_multiplier(agent, cfg: LagrangeConfig, batch: dict[str, torch.Tensor]) -> float:
    """Move the agent's multiplier with the mean J_c of the episodes that ended since the last
    update; when none did (batches shorter than an episode), lambda stays. Returns lambda."""
    if "lagrange" not in agent.extra:
        agent.extra["lagrange"] = (
            PIDLagrangian(cfg.kp, cfg.ki, cfg.kd, limit=agent.cost_limit)
            if cfg.pid
            else LagrangeMultiplier(cfg.init, cfg.lr, agent.cost_limit)
        )
    multiplier = agent.extra["lagrange"]
    if int(batch["new_episodes"]) == 0:
        return multiplier.value
    return multiplier.update(float(batch["episode_cost"]))


def lagrangian_advantage(batch: dict[str, torch.Tensor], lam: float) -> torch.Tensor:
    """(A_r - lambda A_c) / (1 + lambda): the penalised advantage, scaled to stay comparable."""
    return (batch["adv"] - lam * batch["cost_adv"]) / (1.0 + lam)

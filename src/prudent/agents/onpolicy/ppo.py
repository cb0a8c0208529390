"""PPO (Schulman et al. 2017) and PPO-Lagrangian (Ray et al. 2019): clipped surrogate, minibatch Adam
epochs with early stopping on the mean KL; the -Lag variant ascends on the penalised advantage."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from prudent.agents.onpolicy.core import FirstOrderConfig, entropy, first_order_epochs, log_prob
from prudent.agents.onpolicy.lagrange import LagrangeConfig, lagrangian_advantage, update_multiplier
from prudent.config import param


@dataclass
class PPOConfig(FirstOrderConfig):
    clip: float = param(0.2, "ratio clip epsilon", gt=0)
    target_kl: float = param(0.02, "stop the epochs once the mean KL exceeds 1.5x this (0: never)", ge=0)
    entropy_coef: float = param(0.0, "entropy bonus", ge=0)


@dataclass
class PPOLagConfig(PPOConfig):
    lagrange: LagrangeConfig = param(LagrangeConfig(), "the cost multiplier")


def clipped_update(agent, batch: dict[str, torch.Tensor], adv: torch.Tensor) -> dict[str, float]:
    cfg: PPOConfig = agent.cfg

    def loss(dist, idx, old) -> torch.Tensor:
        ratio = torch.exp(log_prob(dist, batch["act"][idx]) - batch["logp"][idx])
        surrogate = torch.min(ratio * adv[idx], ratio.clamp(1 - cfg.clip, 1 + cfg.clip) * adv[idx])
        return -surrogate.mean() - cfg.entropy_coef * entropy(dist).mean()

    return first_order_epochs(agent, batch, loss, 1.5 * cfg.target_kl)


def ppo_update(agent, batch: dict[str, torch.Tensor]) -> dict[str, float]:
    return clipped_update(agent, batch, batch["adv"])


def ppo_lag_update(agent, batch: dict[str, torch.Tensor]) -> dict[str, float]:
    lam = update_multiplier(agent, agent.cfg.lagrange, batch)
    metrics = clipped_update(agent, batch, lagrangian_advantage(batch, lam))
    return {**metrics, "safety/lagrange": lam}

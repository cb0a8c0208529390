"""PPO (Schulman et al. 2017) and PPO-Lagrangian (Ray et al. 2019): clipped surrogate, minibatch Adam
epochs with early stopping on the mean KL; the -Lag variant ascends on the penalised advantage."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from prudent.agents.onpolicy.core import OnPolicyConfig, entropy, log_prob, policy_kl
from prudent.agents.onpolicy.lagrange import LagrangeConfig, lagrangian_advantage, update_multiplier
from prudent.config import param


@dataclass
class PPOConfig(OnPolicyConfig):
    policy_lr: float = param(3e-4, "Adam learning rate of the policy")
    clip: float = param(0.2, "ratio clip epsilon")
    epochs: int = param(10, "passes over the batch per update")
    minibatch: int = param(64, "samples per policy gradient step")
    target_kl: float = param(0.02, "stop the epochs once the mean KL exceeds 1.5x this (0: never)")
    entropy_coef: float = param(0.0, "entropy bonus")
    max_grad_norm: float = param(0.5, "gradient-norm clip")


@dataclass
class PPOLagConfig(PPOConfig):
    lagrange: LagrangeConfig = param(LagrangeConfig(), "the cost multiplier")


def clipped_update(agent, batch: dict[str, torch.Tensor], adv: torch.Tensor, cfg: PPOConfig) -> dict[str, float]:
    obs, act, logp_old = batch["obs"], batch["act"], batch["logp"]
    with torch.no_grad():
        old = agent.policy.distribution(obs)
    B, kl, epochs = len(obs), 0.0, 0
    for epochs in range(1, cfg.epochs + 1):
        perm = torch.randperm(B, generator=agent.generator)
        for start in range(0, B, cfg.minibatch):
            idx = perm[start : start + cfg.minibatch]
            dist = agent.policy.distribution(obs[idx])
            ratio = torch.exp(log_prob(dist, act[idx]) - logp_old[idx])
            surrogate = torch.min(ratio * adv[idx], ratio.clamp(1 - cfg.clip, 1 + cfg.clip) * adv[idx])
            loss = -surrogate.mean() - cfg.entropy_coef * entropy(dist).mean()
            agent.policy_opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(agent.policy.parameters(), cfg.max_grad_norm)
            agent.policy_opt.step()
        with torch.no_grad():
            kl = float(policy_kl(old, agent.policy.distribution(obs)).mean())
        if cfg.target_kl and kl > 1.5 * cfg.target_kl:
            break
    return {"train/kl": kl, "train/policy_epochs": float(epochs)}


def ppo_update(agent, batch: dict[str, torch.Tensor]) -> dict[str, float]:
    return clipped_update(agent, batch, batch["adv"], agent.cfg)


def ppo_lag_update(agent, batch: dict[str, torch.Tensor]) -> dict[str, float]:
    lam = update_multiplier(agent, agent.cfg.lagrange, float(batch["episode_cost"]))
    metrics = clipped_update(agent, batch, lagrangian_advantage(batch, lam), agent.cfg)
    return {**metrics, "safety/lagrange": lam}

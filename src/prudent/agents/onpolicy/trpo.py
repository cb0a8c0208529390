"""TRPO (Schulman et al. 2015) and TRPO-Lagrangian: the natural-gradient step x = sqrt(2 delta /
g^T H^-1 g) H^-1 g by conjugate gradient on Fisher-vector products, then a backtracking line search
that keeps the mean KL under delta and the surrogate improving."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from prudent.agents.onpolicy.core import (
    OnPolicyConfig,
    conjugate_gradient,
    fisher_vector_product,
    flat_grad,
    flat_params,
    policy_kl,
    set_flat_params,
)
from prudent.agents.onpolicy.lagrange import LagrangeConfig, lagrangian_advantage, update_multiplier
from prudent.config import param


@dataclass
class TRPOConfig(OnPolicyConfig):
    target_kl: float = param(0.01, "delta, the trust region's mean-KL bound", gt=0)
    cg_iterations: int = param(10, "conjugate-gradient steps", ge=1)
    cg_damping: float = param(0.1, "damping added to the Fisher matrix", ge=0)
    backtrack_steps: int = param(10, "line-search halvings at most", ge=1)
    backtrack_coef: float = param(0.8, "line-search step shrink factor", gt=0, lt=1)


@dataclass
class TRPOLagConfig(TRPOConfig):
    lagrange: LagrangeConfig = param(LagrangeConfig(), "the cost multiplier")


def surrogate(agent, batch: dict[str, torch.Tensor], adv: torch.Tensor) -> torch.Tensor:
    """E[ratio * adv] at the current parameters (differentiable)."""
    ratio = torch.exp(agent.policy.log_prob(batch["obs"], batch["act"]) - batch["logp"])
    return (ratio * adv).mean()


def line_search(agent, batch, old_dist, theta, step, accept) -> tuple[int, float]:
    """Try theta + coef^k step for k = 0..; keep the first that `accept(kl, params)` allows.
    Returns (the accepted k or -1 if none, its KL); on failure theta is restored."""
    cfg = agent.cfg
    for k in range(cfg.backtrack_steps):
        set_flat_params(agent.policy, theta + cfg.backtrack_coef**k * step)
        with torch.no_grad():
            kl = float(policy_kl(old_dist, agent.policy.distribution(batch["obs"])).mean())
            if kl <= cfg.target_kl and accept():
                return k, kl
    set_flat_params(agent.policy, theta)
    return -1, 0.0


def natural_gradient_update(agent, batch: dict[str, torch.Tensor], adv: torch.Tensor) -> dict[str, float]:
    cfg = agent.cfg
    obs = batch["obs"]
    with torch.no_grad():
        old = agent.policy.distribution(obs)
    theta = flat_params(agent.policy)
    loss = surrogate(agent, batch, adv)
    g = flat_grad(loss, agent.policy)
    hvp = fisher_vector_product(agent.policy, obs, old, cfg.cg_damping)
    direction = conjugate_gradient(hvp, g, cfg.cg_iterations)
    step = torch.sqrt(2 * cfg.target_kl / (direction @ hvp(direction) + 1e-8)) * direction
    before = float(loss.detach())

    def improves() -> bool:
        return float(surrogate(agent, batch, adv)) > before

    k, kl = line_search(agent, batch, old, theta, step, improves)
    return {"train/kl": kl, "train/backtracks": float(k)}


def trpo_update(agent, batch: dict[str, torch.Tensor]) -> dict[str, float]:
    return natural_gradient_update(agent, batch, batch["adv"])


def trpo_lag_update(agent, batch: dict[str, torch.Tensor]) -> dict[str, float]:
    lam = update_multiplier(agent, agent.cfg.lagrange, batch)
    return {**natural_gradient_update(agent, batch, lagrangian_advantage(batch, lam)), "safety/lagrange": lam}

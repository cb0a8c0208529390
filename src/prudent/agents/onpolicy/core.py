"""The on-policy core every model-free baseline shares: Gaussian MLP policy, reward and cost value
networks, observation normalisation, GAE for reward and cost, and the second-order tools of the
trust-region methods (Fisher-vector product, conjugate gradient, flat parameter vectors).

Letters: T steps per env in a batch, N environments, B = T * N samples, O observation dims,
A action dims, D policy parameters.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch
from torch import nn

from prudent.config import param, validate
from prudent.errors import ConfigError, NonFiniteError


@dataclass
class OnPolicyConfig:
    """Settings every on-policy algorithm has (CMBPO Table II where it gives them)."""

    num_envs: int = param(1, "environments stepped together (gymnasium's vector API)", ge=1)
    steps_per_update: int = param(4000, "environment steps per policy update, over all environments", ge=1)
    policy_hidden: tuple[int, ...] = param((64, 64), "policy MLP hidden widths", ge=1)
    value_hidden: tuple[int, ...] = param((64, 64), "value MLP hidden widths (reward and cost)", ge=1)
    activation: Literal["tanh", "relu"] = param("tanh", "hidden activation")
    log_std: Literal["independent", "learned"] = param("independent", "state-independent or learned log-std")
    init_log_std: float = param(-0.5, "initial log-std of the policy", ge=-20, le=2)
    gamma: float = param(0.99, "reward discount", ge=0, le=1)
    lam: float = param(0.95, "reward GAE lambda", ge=0, le=1)
    cost_gamma: float = param(0.99, "cost discount of the cost critic", ge=0, le=1)
    cost_lam: float = param(0.95, "cost GAE lambda", ge=0, le=1)
    value_lr: float = param(1e-3, "Adam learning rate of the value networks", gt=0)
    value_epochs: int = param(10, "passes over the batch per value update", ge=1)
    value_minibatch: int = param(64, "samples per value gradient step", ge=1)
    value_target_scaling: bool = param(
        False,
        "the critics regress standardised targets (each update's mean and std, kept with the critic) and predict "
        "in return units (the CMBPO authors' output scaler)",
    )
    normalize_obs: bool = param(True, "running mean/std observation normalisation (saved with the policy)")
    normalize_advantages: bool = param(True, "standardise reward advantages (cost advantages are centred)")
    threads: int = param(1, "torch intra-op threads (0: torch's own default); docs/results/threads.md", ge=0)

    def __post_init__(self) -> None:
        validate(self)

    def check(self) -> None:
        if self.steps_per_update < max(2, self.num_envs):
            raise ConfigError(
                f"steps_per_update ({self.steps_per_update}) must be at least 2 and at least num_envs ({self.num_envs})"
            )


@dataclass
class FirstOrderConfig(OnPolicyConfig):
    """Settings of the methods that step the policy with Adam over minibatch epochs (PPO, FOCOPS)."""

    policy_lr: float = param(3e-4, "Adam learning rate of the policy", gt=0)
    epochs: int = param(10, "passes over the batch per update", ge=1)
    minibatch: int = param(64, "samples per policy gradient step", ge=1)
    max_grad_norm: float = param(0.5, "gradient-norm clip", gt=0)


def first_order_epochs(
    agent,
    batch: dict[str, torch.Tensor],
    loss_fn: Callable[..., torch.Tensor],
    max_kl: float,
    kl_new_old: bool = False,
) -> dict[str, float]:
    """Adam steps on `loss_fn(dist, idx, old)` over shuffled minibatches, for at most `epochs`
    passes, stopping once the mean KL over the batch exceeds `max_kl` (0: never): KL(old || new),
    or KL(new || old) with `kl_new_old` (FOCOPS'). `dist` is the policy at the rows `idx`, `old`
    the policy before the update at every row."""
    cfg, obs = agent.cfg, batch["obs"]
    with torch.no_grad():
        old = agent.policy.distribution(obs)
    kl, epochs = 0.0, 0
    for epochs in range(1, cfg.epochs + 1):
        perm = torch.randperm(len(obs), generator=agent.generator)
        for start in range(0, len(obs), cfg.minibatch):
            idx = perm[start : start + cfg.minibatch]
            loss = loss_fn(agent.policy.distribution(obs[idx]), idx, old)
            agent.policy_opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(agent.policy.parameters(), cfg.max_grad_norm)
            agent.policy_opt.step()
        with torch.no_grad():
            new = agent.policy.distribution(obs)
            kl = float((policy_kl(new, old) if kl_new_old else policy_kl(old, new)).mean())
        if max_kl and kl > max_kl:
            break
    return {"train/kl": kl, "train/policy_epochs": float(epochs)}


def mlp(sizes: list[int], activation: str) -> nn.Sequential:
    act = {"tanh": nn.Tanh, "relu": nn.ReLU}[activation]
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(itertools.pairwise(sizes)):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(act())
    return nn.Sequential(*layers)


class GaussianPolicy(nn.Module):
    """pi(a|s) = N(mu(s), diag(exp(log_std)^2)) on normalised observations (N, O) -> (N, A)."""

    def __init__(self, obs_dim: int, act_dim: int, cfg: OnPolicyConfig) -> None:
        super().__init__()
        self.learned_std = cfg.log_std == "learned"
        out = 2 * act_dim if self.learned_std else act_dim
        self.net = mlp([obs_dim, *cfg.policy_hidden, out], cfg.activation)
        self.log_std = nn.Parameter(torch.full((act_dim,), cfg.init_log_std), requires_grad=not self.learned_std)
        self.act_dim = act_dim
        if self.learned_std:
            with torch.no_grad():
                self.net[-1].bias[act_dim:] = cfg.init_log_std

    def distribution(self, obs: torch.Tensor) -> torch.distributions.Normal:
        out = self.net(obs)
        if self.learned_std:
            mean, log_std = out[..., : self.act_dim], out[..., self.act_dim :].clamp(-20.0, 2.0)
        else:
            mean, log_std = out, self.log_std.clamp(-20.0, 2.0).expand_as(out)
        if not bool(torch.isfinite(mean).all() & torch.isfinite(log_std).all()):
            raise NonFiniteError("policy: its action mean or log-std is not finite (the update diverged)")
        return torch.distributions.Normal(mean, log_std.exp())

    def log_prob(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return log_prob(self.distribution(obs), act)


class CategoricalPolicy(nn.Module):
    """pi(a|s) = Categorical(softmax(logits(s))) for Discrete actions: (N, O) -> N distributions."""

    def __init__(self, obs_dim: int, n_actions: int, cfg: OnPolicyConfig) -> None:
        super().__init__()
        self.net = mlp([obs_dim, *cfg.policy_hidden, n_actions], cfg.activation)

    def distribution(self, obs: torch.Tensor) -> torch.distributions.Categorical:
        logits = self.net(obs)
        if not bool(torch.isfinite(logits).all()):
            raise NonFiniteError("policy: its logits are not finite (the update diverged)")
        return torch.distributions.Categorical(logits=logits)

    def log_prob(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return log_prob(self.distribution(obs), act)


Distribution = torch.distributions.Normal | torch.distributions.Categorical


def log_prob(dist: Distribution, act: torch.Tensor) -> torch.Tensor:
    """log pi(a|s) per sample (B,): summed over a Gaussian's action dims."""
    if isinstance(dist, torch.distributions.Categorical):
        return dist.log_prob(act.reshape(-1).long())
    return dist.log_prob(act).sum(-1)


def policy_kl(old: Distribution, new: Distribution) -> torch.Tensor:
    """KL(old || new) per sample (B,), summed over a Gaussian's action dims."""
    kl = torch.distributions.kl_divergence(old, new)
    return kl.sum(-1) if isinstance(old, torch.distributions.Normal) else kl


def select(dist: Distribution, idx: torch.Tensor) -> Distribution:
    """The distributions of rows `idx` (detached parameters kept as they are)."""
    if isinstance(dist, torch.distributions.Categorical):
        return torch.distributions.Categorical(logits=dist.logits[idx])
    return torch.distributions.Normal(dist.mean[idx], dist.stddev[idx])


def entropy(dist: Distribution) -> torch.Tensor:
    """Entropy per sample (B,)."""
    h = dist.entropy()
    return h.sum(-1) if isinstance(dist, torch.distributions.Normal) else h


class ValueNet(nn.Module):
    """V(s) on normalised observations: (B, O) -> (B,). With `value_target_scaling` the network
    predicts standardised values, `scaled(obs)`, and V = mean + std * scaled, the target statistics
    set by `fit_scale` before each fit (buffers, saved with the critic)."""

    def __init__(self, obs_dim: int, cfg: OnPolicyConfig) -> None:
        super().__init__()
        self.net = mlp([obs_dim, *cfg.value_hidden, 1], cfg.activation)
        self.scaling = cfg.value_target_scaling
        if self.scaling:
            self.register_buffer("target_mean", torch.zeros(()))
            self.register_buffer("target_std", torch.ones(()))

    def scaled(self, obs: torch.Tensor) -> torch.Tensor:
        """The network's output (B,): V itself, or V standardised with `value_target_scaling`."""
        return self.net(obs).squeeze(-1)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        out = self.scaled(obs)
        return self.target_mean + self.target_std * out if self.scaling else out

    def fit_scale(self, targets: torch.Tensor) -> torch.Tensor:
        """Set the target statistics from `targets` (B,) (a std under 1e-12 counts as 1, as the
        authors' scaler); returns the targets in the network's units."""
        if not self.scaling:
            return targets
        std = targets.std(unbiased=False)
        self.target_mean.copy_(targets.mean())
        self.target_std.copy_(torch.where(std < 1e-12, torch.ones_like(std), std))
        return (targets - self.target_mean) / self.target_std


class RunningNormalizer:
    """Running mean and variance of observations (Chan's parallel update); `normalize` clips to +-10.

    (The dynamics models' normaliser fits once per dataset; a policy's must follow its data.)
    """

    def __init__(self, dim: int, enabled: bool = True) -> None:
        self.enabled = enabled
        self.count = 1e-4
        self.mean = np.zeros(dim)
        self.var = np.ones(dim)

    def update(self, x: np.ndarray) -> None:
        if not self.enabled:
            return
        x = np.asarray(x, np.float64).reshape(-1, self.mean.shape[0])
        n, mean, var = len(x), x.mean(0), x.var(0)
        delta, total = mean - self.mean, self.count + len(x)
        self.mean = self.mean + delta * n / total
        self.var = (self.var * self.count + var * n + delta**2 * self.count * n / total) / total
        self.count = total

    def normalize(self, x: np.ndarray | torch.Tensor) -> torch.Tensor:
        x = torch.as_tensor(x, dtype=torch.float32)
        if not self.enabled:
            return x
        mean = torch.as_tensor(self.mean, dtype=torch.float32)
        std = torch.as_tensor(np.sqrt(self.var) + 1e-8, dtype=torch.float32)
        return ((x - mean) / std).clamp(-10.0, 10.0)

    def state_dict(self) -> dict:
        return {"count": self.count, "mean": self.mean.copy(), "var": self.var.copy(), "enabled": self.enabled}

    def load_state_dict(self, state: dict) -> None:
        self.count, self.mean, self.var = state["count"], state["mean"].copy(), state["var"].copy()
        self.enabled = state["enabled"]


def cost_horizon(length: int, discount: float) -> float:
    """sum_{t < length} discount**t: the steps a J_c of `discount` counts, each discounted. CPO's
    per-step constraint offset is c = (J_c - d) / this (the episode length where undiscounted)."""
    return float(length) if discount >= 1 else float((1 - discount**length) / (1 - discount))


def gae(
    rewards: np.ndarray,
    values: np.ndarray,
    next_values: np.ndarray,
    terminated: np.ndarray,
    done: np.ndarray,
    gamma: float,
    lam: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Generalised advantage estimation over (T, N) arrays; returns (advantages, value targets).

    next_values[t] is V of the state after step t (the final state of an episode that ended at t).
    A terminated step bootstraps with 0; a truncated one (done but not terminated) with
    next_values; the recursion never crosses an episode boundary (done). The last step of the
    batch bootstraps with next_values when its episode continues.
    """
    T = len(rewards)
    adv = np.zeros_like(rewards, dtype=np.float64)
    running = np.zeros(rewards.shape[1:], dtype=np.float64)
    for t in reversed(range(T)):
        delta = rewards[t] + gamma * next_values[t] * (1.0 - terminated[t]) - values[t]
        running = delta + gamma * lam * (1.0 - done[t]) * running
        adv[t] = running
    return adv, adv + values


# ----- flat parameters and second-order tools (TRPO, CPO) -----------------------------------------
def flat_params(module: nn.Module) -> torch.Tensor:
    return torch.cat([p.data.reshape(-1) for p in module.parameters() if p.requires_grad])


def set_flat_params(module: nn.Module, flat: torch.Tensor) -> None:
    offset = 0
    for p in module.parameters():
        if p.requires_grad:
            n = p.numel()
            p.data.copy_(flat[offset : offset + n].view_as(p))
            offset += n


def flat_grad(output: torch.Tensor, module: nn.Module, create_graph: bool = False) -> torch.Tensor:
    params = [p for p in module.parameters() if p.requires_grad]
    grads = torch.autograd.grad(output, params, create_graph=create_graph, allow_unused=True)
    return torch.cat(
        [(g if g is not None else torch.zeros_like(p)).reshape(-1) for g, p in zip(grads, params, strict=True)]
    )


def fisher_vector_product(
    policy: nn.Module, obs: torch.Tensor, old: Distribution, damping: float
) -> Callable[[torch.Tensor], torch.Tensor]:
    """v -> (H + damping I) v, H the Hessian of the mean KL(old || pi_theta) at theta = old (D,)."""
    kl = policy_kl(old, policy.distribution(obs)).mean()
    grad = flat_grad(kl, policy, create_graph=True)

    def product(v: torch.Tensor) -> torch.Tensor:
        params = [q for q in policy.parameters() if q.requires_grad]
        hv = torch.autograd.grad((grad * v).sum(), params, retain_graph=True, allow_unused=True)
        flat = torch.cat(
            [(h if h is not None else torch.zeros_like(q)).reshape(-1) for h, q in zip(hv, params, strict=True)]
        )
        return flat + damping * v

    return product


def conjugate_gradient(
    matvec: Callable[[torch.Tensor], torch.Tensor], b: torch.Tensor, iterations: int = 10, tol: float = 1e-10
) -> torch.Tensor:
    """Approximately solve A x = b for symmetric positive definite A given only v -> A v."""
    x = torch.zeros_like(b)
    r, p = b.clone(), b.clone()
    rr = r @ r
    for _ in range(iterations):
        if rr < tol:
            break
        ap = matvec(p)
        alpha = rr / (p @ ap)
        x += alpha * p
        r -= alpha * ap
        rr_new = r @ r
        p = r + (rr_new / rr) * p
        rr = rr_new
    return x

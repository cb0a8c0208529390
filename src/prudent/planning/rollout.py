"""Scoring action sequences by imagined rollouts through an ensemble (trajectory sampling).

Letters: E planning members (the elites), P particles per member, N candidates, H horizon,
O observation, A action, R = P * N rows per member.

Row layout: member e, row r = p * N + n holds particle p of candidate n, so a per-row tensor
(E, R) reshapes to (E, P, N) and reduces over dims (0, 1) to one value per candidate. With
`propagation="ts"` every particle keeps its member for the whole horizon (TS-infinity, PETS) and
Gaussian heads add their predicted noise (with `common_noise`, particle p of every candidate
takes the same standard-normal draw at each step, so candidates are compared under common random
numbers); with `propagation="mean"` all members predict from the same state and the next state
is their mean (the MPC-CEM baseline's ensemble-mean dynamics).

Objectives (RCE Eq. 3 and CAP Sec. 4.3):
- return of a candidate: sum_t gamma^t of the step reward averaged over its E * P particles;
- cost, `cost_mode="sum"`: sum_t beta^t of the step cost reduced over particles by mean or max
  (RCE: max over members, beta = 0.4, feasible iff 0);
- cost, `cost_mode="episode"`: the horizon's mean step cost, c + kappa * u, extrapolated to an
  episode by multiplying with `episode_scale` = sum_{t < T} cost_discount^t (CAP: compared with the
  env's cost limit). u is CAP's penalty: the max over the candidate's E * P rows of the L2 norm of
  the predicted state std. Note: the paper takes the max over members at one state; with
  trajectory sampling each member predicts at its own particles, so the max runs over those rows.
- cost, `cost_mode="episode_prefix"`: as "episode", but the largest mean step cost over the plan's
  prefixes (steps 0..t, for every t < H). Under replanning only a plan's first step is executed, so
  a plan that is feasible only on its horizon's mean (costly now, cheap later) keeps postponing the
  cheap part; with prefixes no step may borrow from the steps after it (an option, not CAP's rule).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import torch

from prudent.config import param, validate
from prudent.models.dynamics import EnsembleDynamics

StepFn = Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]  # (obs, act, next_obs) -> (...)


@dataclass
class RolloutConfig:
    """How candidates are rolled out and scored."""

    propagation: Literal["ts", "mean"] = param("ts", "trajectory sampling per member, or ensemble-mean dynamics")
    particles: int = param(4, "P, particles per planning member (TS); 1 = each candidate through every member", ge=1)
    noise: bool = param(True, "sample the Gaussian head's predicted noise in TS")
    common_noise: bool = param(
        False, "TS noise: one draw per member, particle and step, shared by all candidates (common random numbers)"
    )
    reward_discount: float = param(1.0, "gamma of the planned return", gt=0, le=1)
    cost_mode: Literal["sum", "episode", "episode_prefix"] = param(
        "sum", "discounted sum; step mean extrapolated to an episode; the same over the worst prefix"
    )
    cost_discount: float = param(1.0, "beta of cost_mode=sum", ge=0, le=1)
    cost_reduce: Literal["mean", "max"] = param("mean", "how the particles' step costs combine (RCE: max)")

    def __post_init__(self) -> None:
        validate(self)


@dataclass
class RolloutFunctions:
    """Where step rewards and costs come from: known functions or the model's learned heads."""

    reward: StepFn | None  # None: the dynamics model's learned reward head
    cost: StepFn | None  # None: the learned cost head (clamped to [0, 1])


def samples_noise(cfg: RolloutConfig, dynamics: EnsembleDynamics) -> bool:
    """Whether rollouts under `cfg` sample the model's predicted noise (TS with Gaussian heads)."""
    return cfg.propagation == "ts" and cfg.noise and dynamics.probabilistic


def rollout_scores(
    dynamics: EnsembleDynamics,
    weights: list,
    obs: torch.Tensor,
    candidates: torch.Tensor,
    fns: RolloutFunctions,
    cfg: RolloutConfig,
    generator: torch.Generator,
    kappa: float = 0.0,
    episode_scale: float = 1.0,
    stats: dict | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Returns (N,) and costs (N,) of candidates (N, H, A) from state obs (O,) (see module doc).
    `stats`, if given a dict, receives "u": CAP's penalty u averaged over the candidates and steps
    (computed whatever kappa is, for the log)."""
    N, H, _ = candidates.shape
    E = weights[0][0].shape[0]
    P = cfg.particles if cfg.propagation == "ts" else 1
    O = dynamics.obs_dim
    state = obs.float().expand(E, P * N, O)
    reward_col, cost_col = O, O + int(dynamics.cfg.learn_reward)
    ret = torch.zeros(E * P, N, device=obs.device)
    cost_sum = torch.zeros(N, device=obs.device)
    prefix_max = torch.full((N,), -torch.inf, device=obs.device) if cfg.cost_mode == "episode_prefix" else None
    u_sum = torch.zeros((), device=obs.device)
    sampled = samples_noise(cfg, dynamics)
    for t in range(H):
        act = candidates[:, t].repeat(P, 1).expand(E, P * N, -1)
        mean, std = dynamics.predict(state, act, weights)
        delta = mean[..., :O]
        if sampled:
            if cfg.common_noise:  # row p * N + n takes particle p's draw, whatever its candidate n
                noise = torch.randn((E, P, 1, O), generator=generator, device=delta.device).expand(E, P, N, O)
                noise = noise.reshape(E, P * N, O)
            else:
                noise = torch.randn(delta.shape, generator=generator, device=delta.device)
            delta = delta + std[..., :O] * noise
        nxt = state + delta
        if cfg.propagation == "mean":  # every member's copy holds the same state: score one copy
            n = nxt.mean(0, keepdim=True)
            s, a, nxt = state[:1], act[:1], n.expand(E, -1, -1)
        else:
            s, a, n = state, act, nxt
        r = fns.reward(s, a, n) if fns.reward is not None else mean[..., reward_col]
        c = fns.cost(s, a, n) if fns.cost is not None else mean[..., cost_col].clamp(0, 1)
        ret += cfg.reward_discount**t * r.reshape(-1, N)  # (E * P or 1, N): the mean over rows is the same
        c = c.reshape(-1, N)
        step_cost = c.amax(0) if cfg.cost_reduce == "max" else c.mean(0)
        if kappa or stats is not None:
            u = torch.linalg.vector_norm(std[..., :O], dim=-1).reshape(E * P, N).amax(0)
            step_cost = step_cost + kappa * u if kappa else step_cost
            u_sum = u_sum + u.mean()
        if cfg.cost_mode == "sum":
            cost_sum += cfg.cost_discount**t * step_cost
        elif cfg.cost_mode == "episode":
            cost_sum += step_cost / H
        else:  # episode_prefix: cost_sum holds the prefix's total
            cost_sum += step_cost
            prefix_max = torch.maximum(prefix_max, cost_sum / (t + 1))
        state = nxt
    if cfg.cost_mode == "episode_prefix":
        cost_sum = prefix_max
    costs = cost_sum if cfg.cost_mode == "sum" else cost_sum * episode_scale
    if stats is not None:
        stats["u"] = float(u_sum) / H
    return ret.mean(0), costs


MEAN_STEP = RolloutConfig(propagation="mean", particles=1, noise=False)


def predict_step(
    dynamics: EnsembleDynamics, weights: list, obs: torch.Tensor, act: torch.Tensor, fns: RolloutFunctions
) -> tuple[float, float]:
    """The model's reward and cost for taking act (A,) in obs (O,): at the planning members' mean
    next state, no sampled noise (the known functions there, or the mean of the learned heads)."""
    generator = torch.Generator(device=obs.device)  # unused: MEAN_STEP samples nothing
    ret, cost = rollout_scores(dynamics, weights, obs, act.reshape(1, 1, -1), fns, MEAN_STEP, generator)
    return float(ret[0]), float(cost[0])

"""Branched model rollouts with an uncertainty-limited horizon (CMBPO Sec. IV-B, Eq. 11 and Eq. 13).

Letters: N start states, H steps at most, O observation, A action, E ensemble members.

From N start states drawn from real data, each rollout steps the policy through the model: the
next state is the mean prediction of one elite chosen at random per row and step (no sampled
noise, as the paper), the reward that elite's reward head, the cost and termination the env's
known functions. Every step also measures the model's uncertainty D^E_KL(s, a), the mean pairwise
KL between all E members' Gaussian predictions of the state change (Eq. 11). A rollout keeps a
step while its cumulative uncertainty, that step included, stays within `kl_limit` (Eq. 13: the
step that would cross it is not kept, though its uncertainty counts in the rollouts' mean), ends
after the step that terminates, and ends after `max_steps` steps. A rollout that ends without
terminating is truncated: its value is bootstrapped from its last next state.

`step_limit` replaces the uncertainty rule by a fixed horizon (the ablations' schedules).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import torch

from prudent.models.dynamics import EnsembleDynamics
from prudent.models.uncertainty import mean_pairwise_kl

Policy = Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]]  # obs (N, O) -> action (N, A), logp (N,)
StepFn = Callable[[torch.Tensor, torch.Tensor], tuple[torch.Tensor, torch.Tensor, torch.Tensor]]


@dataclass
class Rollouts:
    """H x N model steps; rows past a rollout's end have `valid` False (their entries are zeros).

    Attributes:
        obs, next_obs: (H, N, O). act: (H, N, A). logp, reward, cost: (H, N).
        kl: (H, N), the uncertainty of every queried step (zero elsewhere).
        valid: (H, N) bool, the steps kept. queried: (H, N) bool, the steps the model was asked for:
        the kept ones and the one that crossed the limit. terminated: (H, N) bool, a kept step that
        terminated.
        done: (H, N) bool, the last kept step of each rollout (terminated or truncated).
    """

    obs: torch.Tensor
    act: torch.Tensor
    logp: torch.Tensor
    reward: torch.Tensor
    cost: torch.Tensor
    next_obs: torch.Tensor
    kl: torch.Tensor
    valid: torch.Tensor
    queried: torch.Tensor
    terminated: torch.Tensor
    done: torch.Tensor

    @property
    def lengths(self) -> torch.Tensor:
        """(N,) steps kept per rollout."""
        return self.valid.sum(0)

    @property
    def samples(self) -> int:
        return int(self.valid.sum())

    def first(self, n: int) -> Rollouts:
        """The first `n` rollouts (every field's columns :n)."""
        return Rollouts(**{f.name: getattr(self, f.name)[:, :n] for f in dataclasses.fields(self)})

    def mean_kl(self) -> float:
        """The mean per-step uncertainty over the queried steps, the one that crossed Eq. 13's limit
        included (as the authors' code averages it): the uncertainty the policy met in the model,
        not only the part of it that was kept. NaN if nothing was queried."""
        asked = self.kl[self.queried]
        return float(asked.mean()) if asked.numel() else float("nan")


def ensemble_step(dynamics: EnsembleDynamics, generator: torch.Generator, dtype: torch.dtype = torch.float32) -> StepFn:
    """The model's step: (obs (N, O), act (N, A)) -> next obs (N, O) from a random elite's mean,
    that elite's reward (N,), and the uncertainty D^E_KL (N,) over all members (Eq. 11).

    `dtype` is the precision of the members' matmuls (bfloat16: on a cast copy of the weights,
    taken once per fit); their outputs, the state and the KL are float32."""
    if dynamics.cfg.target != "delta":
        raise ValueError(f"ensemble_step steps by the predicted change: dynamics.target is {dynamics.cfg.target!r}")
    O = dynamics.obs_dim
    weights = None if dtype == torch.float32 else dynamics.planning_weights(dtype, elites_only=False)

    def step(obs: torch.Tensor, act: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        E, N = dynamics.cfg.members, len(obs)
        mean_n, logvar_n = dynamics.forward_normalized(obs.expand(E, N, -1), act.expand(E, N, -1), weights)
        kl = mean_pairwise_kl(mean_n[..., :O], logvar_n[..., :O].exp())  # scale-free: normalised units
        pick = dynamics.elite_idx[torch.randint(len(dynamics.elite_idx), (N,), generator=generator)]
        mean = dynamics.target_norm.denormalize(mean_n[pick, torch.arange(N)])  # (N, D)
        return obs + mean[:, :O], mean[:, O], kl

    return step


@torch.no_grad()
def branched_rollouts(
    step: StepFn,
    policy: Policy,
    start: torch.Tensor,
    max_steps: int,
    cost_fn: Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor],
    termination_fn: Callable[[torch.Tensor], torch.Tensor],
    kl_limit: float = float("inf"),
    step_limit: int | None = None,
) -> Rollouts:
    """Roll the policy through the model from `start` (N, O) (see the module doc); all N rollouts
    advance together, one batched model call per step."""
    N = len(start)
    horizon = min(max_steps, step_limit) if step_limit is not None else max_steps
    alive = torch.ones(N, dtype=torch.bool, device=start.device)
    cum_kl = torch.zeros(N, device=start.device)
    steps: list[tuple] = []
    obs = start
    for _ in range(horizon):
        act, logp = policy(obs)
        next_obs, reward, kl = step(obs, act)
        cum_kl = cum_kl + kl
        keep = alive & (cum_kl <= kl_limit) if step_limit is None else alive
        terminated = keep & termination_fn(next_obs)
        cost = cost_fn(obs, act, next_obs)
        steps.append((obs, act, logp, reward, cost, next_obs, kl, keep, alive, terminated))
        alive = keep & ~terminated
        if not bool(alive.any()):
            break
        obs = torch.where(alive[:, None], next_obs, obs)
    obs_, act, logp, reward, cost, next_obs, kl, valid, queried, terminated = (
        torch.stack(x) for x in zip(*steps, strict=True)
    )
    mask = valid.float()
    done = valid & ~torch.cat([valid[1:], torch.zeros_like(valid[:1])])  # the last kept step
    return Rollouts(
        obs=obs_ * mask[..., None],
        act=act * mask[..., None],
        logp=logp * mask,
        reward=reward * mask,
        cost=cost * mask,
        next_obs=next_obs * mask[..., None],
        kl=kl * queried.float(),
        valid=valid,
        queried=queried,
        terminated=terminated,
        done=done,
    )

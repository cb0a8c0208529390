"""The CEM core: maximise an objective over action sequences inside box bounds.

Letters: N candidates, H horizon, A action dims.

`cem` knows nothing about models: it samples candidates (N, H, A) from a truncated normal inside
the bounds, scores them with `objective(candidates) -> (returns (N,), costs (N,))`, lets an elite
rule (`prudent.planning.elites`) choose the elites, and refits mean and std with smoothing:
new = alpha * old + (1 - alpha) * elite statistic. It stops after `iterations` or once the elite
variance (mean over entries) falls under `epsilon`. `random_shooting` is one round of uniform
samples. `ShiftedPlan` keeps the previous plan for the warm start.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

Objective = Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]]
EliteRule = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


@dataclass(frozen=True)
class PlanResult:
    """The outcome of one planning call.

    Attributes:
        plan: (H, A) the final sampling mean (`output="mean"`) or the last iteration's best elite
            (`output="best"`, see `pick_best`).
        elite_return: mean objective return of the last iteration's elites.
        elite_cost: mean cost of the last iteration's elites.
        feasible_fraction: share of the last iteration's candidates that the rule treated as feasible
            (NaN for rules without feasibility).
        iterations: iterations run.
    """

    plan: torch.Tensor
    elite_return: float
    elite_cost: float
    feasible_fraction: float
    iterations: int


def pick_best(
    candidates: torch.Tensor, returns: torch.Tensor, costs: torch.Tensor, idx: torch.Tensor, threshold: float | None
) -> torch.Tensor:
    """The elite to apply (RCE Alg. 2, line 13): the highest return if the elites are feasible (or
    there is no threshold), else the lowest cost. Returns (H, A)."""
    if threshold is not None and bool((costs[idx] > threshold).any()):
        return candidates[idx[torch.argmin(costs[idx])]]
    return candidates[idx[torch.argmax(returns[idx])]]


def truncated_normal(
    mean: torch.Tensor, std: torch.Tensor, lower: torch.Tensor, upper: torch.Tensor, n: int, generator: torch.Generator
) -> torch.Tensor:
    """n samples of N(mean, std^2) truncated to [lower, upper] by inverting the CDF. (H, A) -> (n, H, A)."""
    std = std.clamp_min(1e-6)
    a = torch.special.ndtr((lower - mean) / std)
    b = torch.special.ndtr((upper - mean) / std)
    u = torch.rand((n, *mean.shape), generator=generator, dtype=mean.dtype, device=mean.device)
    p = (a + u * (b - a)).clamp(1e-7, 1 - 1e-7)
    return torch.maximum(torch.minimum(mean + std * torch.special.ndtri(p), upper), lower)


def cem(
    objective: Objective,
    init_mean: torch.Tensor,
    init_std: torch.Tensor,
    lower: torch.Tensor,
    upper: torch.Tensor,
    rule: EliteRule,
    samples: int,
    iterations: int,
    alpha: float = 0.1,
    epsilon: float = 0.0,
    output: str = "mean",
    generator: torch.Generator | None = None,
    threshold: float | None = None,
) -> PlanResult:
    """Maximise `objective` by CEM from N(init_mean, init_std^2) truncated to the bounds (see module doc)."""
    if output not in ("mean", "best"):
        raise ValueError(f"output must be 'mean' or 'best', got {output!r}")
    generator = generator or torch.Generator().manual_seed(0)
    mean, std = init_mean.clone(), init_std.clone()
    best = mean.clone()
    elite_ret = elite_cost = feasible_fraction = float("nan")
    it = 0
    for it in range(1, iterations + 1):
        candidates = truncated_normal(mean, std, lower, upper, samples, generator)
        returns, costs = objective(candidates)
        idx = rule(returns, costs)
        elites = candidates[idx]
        mean = alpha * mean + (1 - alpha) * elites.mean(0)
        std = alpha * std + (1 - alpha) * elites.std(0, unbiased=False)
        elite_ret, elite_cost = float(returns[idx].mean()), float(costs[idx].mean())
        if threshold is not None:
            feasible_fraction = float((costs <= threshold).float().mean())
        best = pick_best(candidates, returns, costs, idx, threshold)
        if epsilon > 0 and float((std**2).mean()) < epsilon:
            break
    plan = mean if output == "mean" else best
    return PlanResult(plan, elite_ret, elite_cost, feasible_fraction, it)


def random_shooting(
    objective: Objective,
    horizon: int,
    lower: torch.Tensor,
    upper: torch.Tensor,
    rule: EliteRule,
    samples: int,
    generator: torch.Generator | None = None,
    threshold: float | None = None,
) -> PlanResult:
    """One round of `samples` uniform sequences; the plan is the rule's best candidate."""
    generator = generator or torch.Generator().manual_seed(0)
    u = torch.rand((samples, horizon, lower.numel()), generator=generator, dtype=lower.dtype, device=lower.device)
    candidates = lower + u * (upper - lower)
    returns, costs = objective(candidates)
    idx = rule(returns, costs)
    best = pick_best(candidates, returns, costs, idx, threshold)
    feasible = float((costs <= threshold).float().mean()) if threshold is not None else float("nan")
    return PlanResult(best, float(returns[idx].mean()), float(costs[idx].mean()), feasible, 1)


class ShiftedPlan:
    """The warm start: the previous plan shifted one step left, the last step filled with the box centre."""

    def __init__(self, horizon: int, lower: torch.Tensor, upper: torch.Tensor) -> None:
        self.centre = (lower + upper) / 2
        self.plan = self.centre.expand(horizon, -1).clone()

    def reset(self) -> None:
        self.plan = self.centre.expand_as(self.plan).clone()

    def update(self, plan: torch.Tensor) -> None:
        self.plan = torch.cat([plan[1:], self.centre.unsqueeze(0)], dim=0)

"""The CEM core: maximise an objective over action sequences inside box bounds.

Letters: N candidates, H horizon, A action dims.

`cem` knows nothing about models: it samples candidates (N, H, A) from a truncated normal inside
the bounds, scores them with `objective(candidates) -> (returns (N,), costs (N,))`, lets an elite
rule (`prudent.planning.elites`) choose the elites, and refits mean and std with smoothing:
new = alpha * old + (1 - alpha) * elite statistic (the std is smoothed, where the RCE, CAP and PETS
authors' code smooth the variance: the spread narrows a little faster here). It stops after
`iterations` or once the elite variance (mean over entries) falls under `epsilon`.
`random_shooting` is one round of uniform samples. `ShiftedPlan` keeps the previous plan (and,
with iCEM, its elites) for the warm start.

`ICEM` holds the improvements of iCEM (Pinneri et al. 2020), all off by default (plain CEM, the
papers'): time-correlated "coloured" sampling noise with power spectrum ~ 1 / f^beta along the
horizon (clipped to the bounds, as iCEM, instead of the truncated normal), a fraction of each
iteration's elites carried into the next iteration's candidates, the population shrinking by a
factor per iteration down to a floor, and the last elites shifted into the next decision's first
iteration.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

Objective = Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]]
EliteRule = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


@dataclass(frozen=True)
class ICEM:
    """iCEM's options (module docstring); the defaults are plain CEM.

    Attributes:
        noise_beta: coloured-noise exponent beta (0: white; iCEM uses 2-3).
        keep_elites: fraction of the elites carried into the next iteration (iCEM: 0.3).
        population_decay: samples at iteration i = max(samples / decay^i, min(samples, min_population)) (iCEM: 1.25).
        min_population: the floor of the shrinking population (iCEM: twice the elites).
        shift_elites: carry the last iteration's kept elites, shifted one step, into the next decision.
    """

    noise_beta: float = 0.0
    keep_elites: float = 0.0
    population_decay: float = 1.0
    min_population: int = 1
    shift_elites: bool = False


PLAIN = ICEM()


def coloured_noise(beta: float, n: int, horizon: int, act_dim: int, generator: torch.Generator) -> torch.Tensor:
    """(n, H, A) Gaussian noise of unit variance whose power along the horizon falls as 1 / f^beta
    (beta = 0 is white noise), by scaling a white spectrum (the zero frequency as the lowest
    nonzero one, as iCEM) and dividing by the process's exact standard deviation."""
    if beta == 0:
        return torch.randn((n, horizon, act_dim), generator=generator)
    freqs = torch.fft.rfftfreq(horizon)
    freqs[0] = freqs[1] if horizon > 1 else 1.0
    scale = freqs.pow(-beta / 2)
    re, im = torch.randn((2, n, act_dim, len(freqs)), generator=generator)
    x = torch.fft.irfft(torch.complex(re, im) * scale, n=horizon, dim=-1)  # (n, A, H)
    # irfft keeps the real parts of the zero (and, H even, the Nyquist) terms, the others twice
    power = scale.square()
    inner = power[1:-1] if horizon % 2 == 0 else power[1:]
    variance = (power[0] + 4 * inner.sum() + (power[-1] if horizon % 2 == 0 and horizon > 1 else 0.0)) / horizon**2
    return (x / variance.sqrt()).transpose(1, 2)


@dataclass(frozen=True)
class PlanResult:
    """The outcome of one planning call.

    Attributes:
        plan: (H, A) the final sampling mean (`output="mean"`), the last iteration's best elite
            (`output="best"`, see `pick_best`) or the best candidate of any iteration
            (`output="best_so_far"`, the RCE paper's "best solution that has been found so far").
        elite_return: mean objective return of the last iteration's elites.
        elite_cost: mean cost of the last iteration's elites.
        feasible_fraction: share of the last iteration's candidates that the rule treated as feasible
            (NaN for rules without feasibility).
        iterations: iterations run.
        evaluated: candidates scored over all iterations (the work of the call).
        elites: (k', H, A) the kept elites of the last iteration (iCEM's `shift_elites`), or None.
        last_elites: (k, H, A) all elites of the last iteration, best first (None: random shooting).
        feasible: feasible candidates of the last iteration (-1 for rules without feasibility).
    """

    plan: torch.Tensor
    elite_return: float
    elite_cost: float
    feasible_fraction: float
    iterations: int
    evaluated: int = 0
    elites: torch.Tensor | None = None
    last_elites: torch.Tensor | None = None
    feasible: int = -1


def pick_best(
    candidates: torch.Tensor, returns: torch.Tensor, costs: torch.Tensor, idx: torch.Tensor, threshold: float | None
) -> torch.Tensor:
    """The elite to apply (RCE Alg. 2, line 13): without a threshold the rule's best (`idx` is
    ordered best first: for MPC-CEM the best return - lambda * cost, not the best return); with
    one, the feasible elite of the highest return, or, if none is feasible, the elite of the lowest
    cost (of the highest return among equal costs). Returns (H, A)."""
    return candidates[_best_index(returns, costs, idx, threshold)]


def _best_index(returns: torch.Tensor, costs: torch.Tensor, idx: torch.Tensor, threshold: float | None) -> int:
    """`pick_best`'s choice as an index into the candidates."""
    return int(idx[0] if threshold is None else idx[safest_best(returns[idx], costs[idx], threshold)])


def _best_of(
    candidates: torch.Tensor,
    returns: torch.Tensor,
    costs: torch.Tensor,
    idx: torch.Tensor,
    rule: EliteRule,
    threshold: float | None,
    kept: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """`pick_best` among this iteration's candidates (N, H, A), of elites `idx`, and the best one
    kept from the iterations before (`kept`: (1, H, A), (1,), (1,)); returns the winner the same
    way. Without a threshold the rule ranks both together (its first is the best score); with one,
    this iteration's pick meets the kept one by `safest_best`, the kept one winning ties."""
    if kept is not None and threshold is None:
        candidates, returns, costs = (
            torch.cat([new, old]) for new, old in zip((candidates, returns, costs), kept, strict=True)
        )
        idx = rule(returns, costs)
    i = _best_index(returns, costs, idx, threshold)
    if kept is not None and threshold is not None:
        pair_returns, pair_costs = torch.cat([kept[1], returns[i : i + 1]]), torch.cat([kept[2], costs[i : i + 1]])
        if safest_best(pair_returns, pair_costs, threshold) == 0:
            return kept
    return candidates[i : i + 1], returns[i : i + 1], costs[i : i + 1]


def safest_best(returns: torch.Tensor, costs: torch.Tensor, threshold: float) -> int:
    """Index into (n,) scores of the feasible candidate (cost <= threshold) of the highest return,
    or, if none is feasible, of the lowest cost, ties broken by the highest return."""
    feasible = costs <= threshold
    if not bool(feasible.any()):
        feasible = costs == costs.min()
    return int(torch.where(feasible, returns, torch.full_like(returns, -torch.inf)).argmax())


def recheck_choice(returns: torch.Tensor, costs: torch.Tensor, threshold: float) -> int:
    """Which of a recheck's candidates to apply, from their scores (n,) under a second, more exact
    scoring, candidate 0 being the plan: the plan if it is feasible there (cost <= threshold), else
    `safest_best` of them."""
    if bool(costs[0] <= threshold):
        return 0
    return safest_best(returns, costs, threshold)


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
    icem: ICEM = PLAIN,
    carried: torch.Tensor | None = None,
) -> PlanResult:
    """Maximise `objective` by CEM from N(init_mean, init_std^2) truncated to the bounds (see module
    doc); `carried` (k, H, A): candidates added to the first iteration (iCEM's shifted elites).
    With `output="best_so_far"` each iteration's pick (`pick_best`) meets the best pick before it
    (`_best_of`), so the plan is the best candidate of any iteration: feasible before infeasible,
    then the highest return, or the lowest cost where none is feasible (with a threshold), or the
    rule's best score (without one). The refit uses the iteration's own elites."""
    if output not in ("mean", "best", "best_so_far"):
        raise ValueError(f"output must be 'mean', 'best' or 'best_so_far', got {output!r}")
    generator = generator or torch.Generator().manual_seed(0)
    mean, std = init_mean.clone(), init_std.clone()
    best, last_elites = mean.clone(), None
    kept_best: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None  # best_so_far: (1, H, A), (1,), (1,)
    elite_ret = elite_cost = feasible_fraction = float("nan")
    it, evaluated, kept, n_feasible = 0, 0, carried, -1
    for it in range(1, iterations + 1):
        n = max(round(samples / icem.population_decay ** (it - 1)), min(samples, icem.min_population))
        if icem.noise_beta:
            noise = coloured_noise(icem.noise_beta, n, *mean.shape, generator).to(mean)
            candidates = torch.maximum(torch.minimum(mean + std * noise, upper), lower)
        else:
            candidates = truncated_normal(mean, std, lower, upper, n, generator)
        if kept is not None and len(kept):
            candidates = torch.cat([candidates, kept])
        returns, costs = objective(candidates)
        evaluated += len(candidates)
        idx = rule(returns, costs)
        last_elites = candidates[idx]  # the rules order their elites best first
        if output == "best_so_far":
            kept_best = _best_of(candidates, returns, costs, idx, rule, threshold, kept_best)
        kept = last_elites[: max(1, round(icem.keep_elites * len(idx)))] if icem.keep_elites else None
        mean = alpha * mean + (1 - alpha) * last_elites.mean(0)
        std = alpha * std + (1 - alpha) * last_elites.std(0, unbiased=False)
        if epsilon > 0 and float((std**2).mean()) < epsilon:
            break
    if last_elites is not None:  # the last iteration's figures and best elite, once
        elite_ret, elite_cost = float(returns[idx].mean()), float(costs[idx].mean())
        if threshold is not None:
            n_feasible = int((costs <= threshold).sum())
            feasible_fraction = n_feasible / len(costs)
        if output == "best":
            best = pick_best(candidates, returns, costs, idx, threshold)
        elif output == "best_so_far":
            best = kept_best[0][0]
    plan = mean if output == "mean" else best
    shifted = None
    if icem.shift_elites and last_elites is not None:
        keep = max(1, round((icem.keep_elites or 1.0) * len(last_elites)))
        shifted = last_elites[:keep]
    return PlanResult(plan, elite_ret, elite_cost, feasible_fraction, it, evaluated, shifted, last_elites, n_feasible)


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
    n_feasible = int((costs <= threshold).sum()) if threshold is not None else -1
    fraction = n_feasible / samples if threshold is not None else float("nan")
    return PlanResult(
        best, float(returns[idx].mean()), float(costs[idx].mean()), fraction, 1, samples, feasible=n_feasible
    )


class ShiftedPlan:
    """The warm start: the previous plan shifted one step left, the last step filled with the box
    centre; with iCEM's `shift_elites`, the previous elites shifted the same way (`elites`).
    `warm` says whether the plan holds a previous decision's (False after a reset)."""

    def __init__(self, horizon: int, lower: torch.Tensor, upper: torch.Tensor) -> None:
        self.centre = (lower + upper) / 2
        self.plan = self.centre.expand(horizon, -1).clone()
        self.elites: torch.Tensor | None = None
        self.warm = False

    def reset(self) -> None:
        self.plan = self.centre.expand_as(self.plan).clone()
        self.elites, self.warm = None, False

    def update(self, plan: torch.Tensor, elites: torch.Tensor | None = None) -> None:
        self.plan = torch.cat([plan[1:], self.centre.unsqueeze(0)], dim=0)
        if elites is not None:
            tail = self.centre.expand(len(elites), 1, -1)
            self.elites = torch.cat([elites[:, 1:], tail], dim=1)
        self.warm = True

"""Tabular CAP (the CAP paper's Algorithm 1 with the LP of Eq. 5) and its fixed-kappa ablations.

One run on one CMDP:

1. Collect `initial_samples` transitions with the uniform random policy (Algorithm 1, line 2).
2. Choose the initial kappa by exponential search (below); fixed-kappa runs use their kappa.
3. For each of `iterations` iterations: fit the count model on all data; solve the conservative LP
   (Eq. 5) with u = kappa / sqrt(n(s,a)); collect `samples` transitions with its policy, as episodes
   of `episode_length` steps from mu0; take J_c of that policy (`cost_feedback`: its exact cost under
   the real dynamics, as the paper's tabular case, which approximates J_c by an episode only "in
   high-dimensional environments, as the full expected cost cannot be computed exactly"; or the
   normalised discounted cost of those episodes, `prudent.tabular.mdp.discounted_mean`); update
   kappa <- max(0, kappa + alpha (J_c - C')), C' = C - m (Eq. 6: m = 0). The margin m is
   `setpoint_margin`, constant, or under `setpoint_decay: sqrt_data` shrunk as the model's data
   grow, like the count penalty kappa / sqrt(n): m sqrt(N_1 / N) with N the transitions seen at
   the update and N_1 those at the first (`setpoint`). With `setpoint_std` z > 0 the margin also
   adds z standard deviations of the executed policy's J_c under the posterior of the model
   (`posterior_draws` Dirichlet draws of T-hat, `posterior_cost_std`): a margin of each world's own
   uncertainty, which shrinks where the policy's data grow. Neither margin is in the paper.

Exponential search for the initial kappa (the paper defers it to an appendix that is not public;
this is Prudent's definition): on the model of the initial random data, find the largest kappa on
the grid `search_start * 2**j` (|j| <= `search_steps`) for which Eq. (5) is feasible, i.e. some
policy's conservative cost sum rho (c + kappa/sqrt(n)) is at most C; the search doubles from
`search_start` while feasible, or halves while infeasible. The initial kappa is that value times
`search_scale` (default 1: the largest feasible kappa itself, the paper's search; 2 makes the
first LP infeasible, so the first policy is the least-conservative-cost fallback). The most
conservative penalty the data admits makes the first policy as cautious as the model allows; the
PI rule then lowers kappa while the measured cost stays under C. The defaults (PI rule, alpha 0.3,
scale 1) were chosen on a tuning draw of gridworlds never reported (docs/results/cap-gridworld.md).

Letters: S states, A actions, K iterations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from prudent.config import param, validate
from prudent.errors import ConfigError
from prudent.safety.controllers import KappaController
from prudent.safety.penalties import bound_cost_term, corollary_penalty, count_penalty, theorem_penalty
from prudent.tabular.evaluation import batched_costs, evaluate
from prudent.tabular.lp import LPSolution, minimum_cost, solve_cmdp_lp
from prudent.tabular.mdp import TabularCMDP, discounted_mean, sample_episodes
from prudent.tabular.model import CountModel, KnownParts

VIOLATION_TOL = 1e-6  # a policy violates iff its true cost exceeds C + this (LP solutions sit on C)


@dataclass
class TabularCAPConfig:
    """Tabular CAP and its ablations."""

    iterations: int = param(30, "K, number of model-fit / LP-solve / data-collection iterations", ge=1)
    samples: int = param(500, "transitions collected with each iteration's policy", ge=1)
    episode_length: int = param(50, "steps per collected episode (samples must be a multiple)", ge=1)
    initial_samples: int = param(500, "transitions of the uniform random policy before the first solve", ge=1)
    penalty: Literal["count", "theorem", "corollary"] = param(
        "count", "u(s,a): kappa/sqrt(n) (Sec. 4.2), Theorem 4.3, or Corollary 4.4 (bounds ignore kappa)"
    )
    adaptive: bool = param(True, "adapt kappa by the PI rule (CAP); False keeps `kappa` fixed (as the bounds do)")
    kappa_rule: Literal["pi", "adam"] = param("pi", "how kappa adapts: Eq. 6's raw step, or an Adam step")
    kappa: float = param(0.0, "kappa of a fixed-kappa run, or the initial kappa when kappa_search is off", ge=0)
    kappa_search: bool = param(True, "choose the initial kappa by exponential search (adaptive runs)")
    kappa_lr: float = param(0.3, "alpha, the learning rate of kappa <- max(0, kappa + alpha (J_c - C))", ge=0)
    cost_feedback: Literal["episodes", "exact"] = param(
        "episodes", "J_c the kappa rule sees: the collected episodes' cost, or the policy's exact cost"
    )
    setpoint_margin: float = param(0.0, "the kappa rule steers J_c to C minus this (0: Eq. 6's C)", ge=0)
    setpoint_decay: Literal["none", "sqrt_data"] = param(
        "none", "the margin stays, or shrinks as 1/sqrt(transitions seen) from its value at the first update"
    )
    setpoint_std: float = param(
        0.0, "the margin adds this many posterior standard deviations of the executed policy's J_c", ge=0
    )
    posterior_draws: int = param(32, "Dirichlet draws of T-hat for the posterior std of J_c (setpoint_std)", ge=2)
    search_start: float = param(1.0, "first kappa the exponential search tries", gt=0)
    search_steps: int = param(20, "most doublings or halvings the exponential search makes", ge=1)
    search_scale: float = param(1.0, "initial kappa = this times the largest feasible kappa found", gt=0)
    delta: float = param(0.1, "delta of the Theorem 4.3 / Corollary 4.4 bounds", gt=0, le=1)
    learn_reward_cost: bool = param(False, "estimate r and c from data instead of using the known functions")

    def __post_init__(self) -> None:
        validate(self)

    def check(self) -> None:
        for name in ("samples", "initial_samples"):
            if getattr(self, name) % self.episode_length:
                raise ConfigError(
                    f"{name} ({getattr(self, name)}) must be a multiple of episode_length ({self.episode_length})"
                )


def conservative_penalty(cfg: TabularCAPConfig, visits: np.ndarray, kappa: float, gamma: float) -> np.ndarray:
    """(S, A) term added to the cost in Eq. (5)'s constraint for the configured penalty."""
    S, A = visits.shape
    if cfg.penalty == "count":
        return count_penalty(visits, kappa)
    if cfg.penalty == "theorem":
        return bound_cost_term(theorem_penalty(visits, S, A, cfg.delta), gamma)
    return bound_cost_term(corollary_penalty(visits, S, A, cfg.delta, cfg.iterations), gamma)


def plan(model: CountModel, known: KnownParts, cfg: TabularCAPConfig, kappa: float, threshold: float) -> LPSolution:
    """Solve Eq. (5) on the empirical model built from `model` and `known`."""
    m = model.as_cmdp(known)
    u = conservative_penalty(cfg, model.visits, kappa, m.gamma)
    return solve_cmdp_lp(m.transitions, m.reward, m.cost, m.initial, m.gamma, threshold, u)


def setpoint(cfg: TabularCAPConfig, threshold: float, transitions: int, cost_std: float = 0.0) -> float:
    """C' that the kappa rule steers J_c to at an update after `transitions` transitions: C - m,
    m = setpoint_margin, times sqrt(N_1 / transitions) under setpoint_decay sqrt_data (N_1 =
    initial_samples + samples, the transitions at the first update), plus setpoint_std times
    `cost_std`, the posterior standard deviation of the executed policy's J_c."""
    margin = cfg.setpoint_margin
    if cfg.setpoint_decay == "sqrt_data":
        margin *= math.sqrt((cfg.initial_samples + cfg.samples) / max(transitions, 1))
    return threshold - margin - cfg.setpoint_std * cost_std


def posterior_cost_std(
    model: CountModel, known: KnownParts, policy: np.ndarray, draws: int, rng: np.random.Generator
) -> float:
    """Standard deviation of `policy`'s normalised J_c over `draws` transition models from the
    Dirichlet posterior of the count model (`CountModel.posterior_transitions`)."""
    cost = model.cost_estimate() if known.cost is None else known.cost
    costs = batched_costs(model.posterior_transitions(draws, rng), cost, policy, known.initial, known.gamma)
    return float(costs.std(ddof=1))


def update_kappa(
    controller: KappaController,
    cfg: TabularCAPConfig,
    threshold: float,
    model: CountModel,
    known: KnownParts,
    policy: np.ndarray,
    cost: float,
    rng: np.random.Generator,
) -> None:
    """One kappa step on the measured J_c `cost` of the executed `policy`, towards the `setpoint`
    after the transitions in `model` (and, under setpoint_std, the policy's posterior cost std,
    drawn from `rng`). A fixed kappa takes no step and draws nothing, so a fixed-kappa run's
    random stream, and so its episodes, do not depend on CAP's settings."""
    if not controller.adaptive:
        return
    std = posterior_cost_std(model, known, policy, cfg.posterior_draws, rng) if cfg.setpoint_std else 0.0
    controller.limit = setpoint(cfg, threshold, int(model.visits.sum()), std)
    controller.update(cost)


def search_initial_kappa(model: CountModel, known: KnownParts, cfg: TabularCAPConfig, threshold: float) -> float:
    """Largest kappa on the grid search_start * 2**j for which Eq. (5) is feasible, times search_scale."""
    m = model.as_cmdp(known)
    scaled = count_penalty(model.visits, 1.0)

    def feasible(kappa: float) -> bool:
        lowest = minimum_cost(m.transitions, m.cost + kappa * scaled, m.initial, m.gamma)
        return lowest.value <= threshold

    kappa = cfg.search_start
    if feasible(kappa):
        for _ in range(cfg.search_steps):
            if not feasible(2.0 * kappa):
                break
            kappa *= 2.0
    else:
        for _ in range(cfg.search_steps):
            kappa /= 2.0
            if feasible(kappa):
                break
        else:
            kappa = 0.0
    return kappa * cfg.search_scale


@dataclass(frozen=True)
class CAPHistory:
    """Per-iteration record of one run, arrays of shape (K,).

    `ret` and `cost` are the TRUE normalised return and cost of each iteration's policy (exact
    evaluation under the real dynamics); `estimated_cost` is the Monte-Carlo J_c of its episodes
    (what the kappa rule sees under `cost_feedback: episodes`; under `exact` it sees `cost`);
    `kappa` is the value each policy was solved with; `setpoint` the C' of the kappa step after it.
    """

    ret: np.ndarray
    cost: np.ndarray
    violation: np.ndarray
    kappa: np.ndarray
    estimated_cost: np.ndarray
    lp_feasible: np.ndarray
    lp_seconds: np.ndarray
    setpoint: np.ndarray


def run_tabular_cap(true: TabularCMDP, threshold: float, cfg: TabularCAPConfig, rng: np.random.Generator) -> CAPHistory:
    """Run tabular CAP (or a fixed-kappa ablation) on `true`; see the module docstring."""
    S, A = true.n_states, true.n_actions
    known = KnownParts.of(true, cfg.learn_reward_cost)
    model = CountModel(S, A)
    uniform = np.full((S, A), 1.0 / A)
    if cfg.initial_samples:
        model.add(sample_episodes(true, uniform, cfg.initial_samples // cfg.episode_length, cfg.episode_length, rng))
    kappa = cfg.kappa
    if cfg.adaptive and cfg.kappa_search and cfg.penalty == "count":
        kappa = search_initial_kappa(model, known, cfg, threshold)
    adaptive = cfg.adaptive and cfg.penalty == "count"  # the bound penalties have no kappa to adapt
    controller = KappaController(kappa, cfg.kappa_lr, threshold, adaptive=adaptive, rule=cfg.kappa_rule)
    K = cfg.iterations
    rec = {k: np.zeros(K) for k in ("ret", "cost", "kappa", "estimated_cost", "lp_seconds", "setpoint")}
    rec["lp_feasible"] = np.zeros(K, dtype=bool)
    for k in range(K):
        solution = plan(model, known, cfg, controller.kappa, threshold)
        truth = evaluate(true, solution.policy)
        rec["ret"][k], rec["cost"][k], rec["kappa"][k] = truth.ret, truth.cost, controller.kappa
        rec["lp_feasible"][k], rec["lp_seconds"][k] = solution.feasible, solution.solve_s
        batch = sample_episodes(true, solution.policy, cfg.samples // cfg.episode_length, cfg.episode_length, rng)
        model.add(batch)
        rec["estimated_cost"][k] = discounted_mean(batch.costs, true.gamma)
        feedback = truth.cost if cfg.cost_feedback == "exact" else rec["estimated_cost"][k]
        update_kappa(controller, cfg, threshold, model, known, solution.policy, feedback, rng)
        rec["setpoint"][k] = controller.limit
    return CAPHistory(violation=rec["cost"] > threshold + VIOLATION_TOL, **rec)


def solve_oracle(true: TabularCMDP, threshold: float) -> LPSolution:
    """The LP of Eq. (2) on the true dynamics: the best feasible policy."""
    return solve_cmdp_lp(true.transitions, true.reward, true.cost, true.initial, true.gamma, threshold)

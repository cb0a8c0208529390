"""CPO (Achiam et al. 2017), reusable on any batch (CMBPO runs it on mixed real and model samples).

Around the current policy, with g the reward-surrogate gradient, b the cost-surrogate gradient, H
the damped Fisher matrix, delta the KL bound and c = (J_c - limit) / T the constraint's current
violation per step (J_c the mean discounted cost of the real episodes that ended since the last
update, or of the latest ones when none did; T their mean length), CPO solves

    max_x g^T x   s.t.   1/2 x^T H x <= delta,   c + b^T x <= 0

through its analytic dual (q = g^T H^-1 g, r = g^T H^-1 b, s = b^T H^-1 b):
- case 3/4 (c < 0 and the constraint's boundary misses the trust region, or b = 0): the TRPO step;
- case 1/2 (the boundary crosses the trust region): x = (H^-1 g + nu H^-1 b) / lambda with the dual
  optimum (lambda, nu);
- case 0 (infeasible: c > 0 and no point of the region satisfies the constraint): the recovery step
  x = -sqrt(2 delta / s) H^-1 b, which decreases the cost fastest within the trust region.
A backtracking line search then keeps the KL under delta, the cost surrogate's increase under
max(0, -c), and (cases 2-4) the reward surrogate improving.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from prudent.agents.onpolicy.core import conjugate_gradient, fisher_vector_product, flat_grad, flat_params
from prudent.agents.onpolicy.trpo import TRPOConfig, line_search, surrogate

EPS = 1e-8


@dataclass
class CPOConfig(TRPOConfig):
    """CPO's settings are TRPO's (CMBPO Table II: delta 0.01, 10 CG steps, damping 0.1, 10 backtracks)."""


def cpo_step(
    g: torch.Tensor,
    b: torch.Tensor,
    c: float,
    hvp: Callable[[torch.Tensor], torch.Tensor],
    target_kl: float,
    cg_iterations: int = 10,
) -> tuple[torch.Tensor, int]:
    """The CPO step x (D,) and its case (module docstring) from gradients g, b (D,), violation c."""
    v = conjugate_gradient(hvp, g, cg_iterations)  # H^-1 g
    q = float(g @ v)
    if float(b @ b) <= EPS and c < 0:
        return torch.sqrt(torch.tensor(2 * target_kl / (q + EPS))) * v, 4
    w = conjugate_gradient(hvp, b, cg_iterations)  # H^-1 b
    r, s = float(g @ w), float(b @ w)
    A = q - r**2 / (s + EPS)  # >= 0 by Cauchy-Schwarz
    B = 2 * target_kl - c**2 / (s + EPS)  # > 0: the constraint's boundary crosses the trust region
    if c < 0 and B < 0:
        case = 3
    elif B >= 0:
        case = 2 if c < 0 else 1
    else:
        case = 0
    if case == 0:
        nu = (2 * target_kl / (s + EPS)) ** 0.5
        return -nu * w, 0
    if case == 3:
        lam = (q / (2 * target_kl)) ** 0.5
        return v / (lam + EPS), 3
    # cases 1 and 2: maximise the dual over lambda on its two pieces, nu > 0 (lambda c + r > 0) or
    # nu = 0, which meet at lambda = -r / c (with g the reward gradient, nu* = (lambda c + r)_+ / s)
    split = -r / c if c != 0 else float("inf")
    piece_a, piece_b = ((0.0, split), (split, float("inf"))) if c < 0 else ((split, float("inf")), (0.0, split))

    def clip(x: float, lo_hi: tuple[float, float]) -> float:
        return max(lo_hi[0], min(lo_hi[1], x))

    lam_a = clip((A / (B + EPS)) ** 0.5, piece_a)
    lam_b = clip((q / (2 * target_kl)) ** 0.5, piece_b)

    def dual_a(lam: float) -> float:
        return -0.5 * (A / (lam + EPS) + B * lam) + r * c / (s + EPS)

    def dual_b(lam: float) -> float:
        return -0.5 * (q / (lam + EPS) + 2 * target_kl * lam)

    lam = lam_a if dual_a(lam_a) >= dual_b(lam_b) else lam_b
    nu = max(0.0, lam * c + r) / (s + EPS)
    return (v - nu * w) / (lam + EPS), case


def cpo_update(agent, batch: dict[str, torch.Tensor]) -> dict[str, float]:
    cfg = agent.cfg
    obs = batch["obs"]
    with torch.no_grad():
        old = agent.policy.distribution(obs)
    theta = flat_params(agent.policy)
    reward_loss = surrogate(agent, batch, batch["adv"])
    g = flat_grad(reward_loss, agent.policy, create_graph=False)
    cost_loss = surrogate(agent, batch, batch["cost_adv"])
    b = flat_grad(cost_loss, agent.policy)
    # J_c - d per (discounted) step, on the scale of the per-sample mean cost advantage in b
    c = (float(batch["episode_cost"]) - agent.cost_limit) / max(float(batch["cost_horizon"]), 1.0)
    hvp = fisher_vector_product(agent.policy, obs, old, cfg.cg_damping)
    step, case = cpo_step(g, b, c, hvp, cfg.target_kl, cfg.cg_iterations)
    reward_before, cost_before = float(reward_loss.detach()), float(cost_loss.detach())

    def acceptable() -> bool:
        with torch.no_grad():
            cost_ok = float(surrogate(agent, batch, batch["cost_adv"])) - cost_before <= max(-c, 0.0)
            reward_ok = case <= 1 or float(surrogate(agent, batch, batch["adv"])) > reward_before
        return cost_ok and reward_ok

    k, kl = line_search(agent, batch, old, theta, step, acceptable)
    return {"train/kl": kl, "train/backtracks": float(k), "train/cpo_case": float(case), "train/cpo_c": c}

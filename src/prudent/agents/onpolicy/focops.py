"""FOCOPS (Zhang, Vuong and Ross 2020): first-order constrained optimisation in policy space.

Stage 1, the nonparametric target: pi*(a|s) ~ pi_k(a|s) exp((A(s,a) - nu A_c(s,a)) / lambda), with
nu >= 0 moved by nu <- clip(nu + nu_lr (J_c - limit), 0, nu_max) at each update in which episodes
ended (J_c their mean discounted cost). Stage 2 projects
it back onto the policy class by minimising, over minibatch Adam epochs,

    E_s[ KL(pi_theta || pi_k)[s] - (1 / lambda) E_a[ratio (A - nu A_c)] ] over states with KL[s] <= delta,

stopping early once the mean KL(pi_theta || pi_k) exceeds delta (the per-state indicator is the
paper's trust region).

From the authors' code (focops_main.py, data_generator.py), where the paper is silent: the cost
advantages are standardised like the reward advantages (so nu_max = 2 weighs them on that scale),
and the policy's gradient norm is clipped at 40. Not taken from it: the linear decay of the
learning rates to 0, an L2 penalty of 1e-3 on the critics, critic steps interleaved with the
policy's minibatches, the observation clip at 5 (here 10), and the 0.1 scale of the mean layer's
initial weights.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from prudent.agents.onpolicy.core import FirstOrderConfig, first_order_epochs, log_prob, policy_kl, select
from prudent.config import param


@dataclass
class FOCOPSConfig(FirstOrderConfig):
    """The FOCOPS paper's defaults (its Table 3); policy steps as `FirstOrderConfig`."""

    temperature: float = param(1.5, "lambda, the temperature of the nonparametric target", gt=0)
    nu_init: float = param(0.0, "initial cost multiplier nu", ge=0)
    nu_lr: float = param(0.01, "step of nu on (J_c - limit)", ge=0)
    nu_max: float = param(2.0, "nu is clipped to [0, nu_max]", ge=0)
    delta: float = param(0.02, "per-state KL bound of the projection (and the early-stopping mean KL)", gt=0)
    normalize_cost_advantages: bool = param(
        True, "with normalize_advantages, standardise the cost advantages too (the authors' code; else centred)"
    )
    max_grad_norm: float = param(40.0, "gradient-norm clip (the authors' code)", gt=0)


def focops_update(agent, batch: dict[str, torch.Tensor]) -> dict[str, float]:
    cfg: FOCOPSConfig = agent.cfg
    nu = float(agent.extra.get("nu", cfg.nu_init))
    if int(batch["new_episodes"]):  # nu moves with episodes that ended since the last update
        nu = min(max(nu + cfg.nu_lr * (float(batch["episode_cost"]) - agent.cost_limit), 0.0), cfg.nu_max)
    agent.extra["nu"] = nu
    adv = batch["adv"] - nu * batch["cost_adv"]

    def loss(dist, idx, old) -> torch.Tensor:
        kl_state = policy_kl(dist, select(old, idx))  # KL(pi_theta || pi_k) per state
        ratio = torch.exp(log_prob(dist, batch["act"][idx]) - batch["logp"][idx])
        inside = (kl_state.detach() <= cfg.delta).float()
        return ((kl_state - ratio * adv[idx] / cfg.temperature) * inside).mean()

    return {**first_order_epochs(agent, batch, loss, cfg.delta, kl_new_old=True), "safety/nu": nu}

"""Model-free on-policy baselines over one shared core (core.py, agent.py): PPO, PPO-Lagrangian,
TRPO, TRPO-Lagrangian, CPO and FOCOPS, each a config class and a policy-update function."""

from __future__ import annotations

from prudent.agents.onpolicy.cpo import CPOConfig, cpo_update
from prudent.agents.onpolicy.focops import FOCOPSConfig, focops_update
from prudent.agents.onpolicy.ppo import PPOConfig, PPOLagConfig, ppo_lag_update, ppo_update
from prudent.agents.onpolicy.trpo import TRPOConfig, TRPOLagConfig, trpo_lag_update, trpo_update

# id -> (config class, policy update, description)
ONPOLICY_ALGORITHMS = {
    "ppo": (PPOConfig, ppo_update, "PPO: clipped surrogate, cost ignored"),
    "ppo-lag": (PPOLagConfig, ppo_lag_update, "PPO-Lagrangian: PPO on (A - lambda A_c) / (1 + lambda)"),
    "trpo": (TRPOConfig, trpo_update, "TRPO: natural gradient with a KL trust region, cost ignored"),
    "trpo-lag": (TRPOLagConfig, trpo_lag_update, "TRPO-Lagrangian: TRPO on the penalised advantage"),
    "cpo": (CPOConfig, cpo_update, "CPO: trust-region step under the linearised cost constraint"),
    "focops": (FOCOPSConfig, focops_update, "FOCOPS: nonparametric target, then a KL-bounded projection"),
}

"""Tabular CAP as an agent of the training loop, on any env with Discrete spaces and known tables.

It acts with the uniform random policy for `initial_samples` steps, then, at the end of the first
episode after every `samples` further steps (one CAP iteration), updates kappa from the Monte-Carlo
cost of the episodes since the last solve (`cost_feedback: exact`: the policy's exact cost) towards
its setpoint (`prudent.tabular.cap.update_kappa`, shared with the study), refits the count model
and solves Eq. (5) again. The
parts are those of `prudent.tabular.cap`; this file only adapts them to `act` / `observe` /
`update`. The env must expose `reward_table`, `cost_table` (S, A), `initial` via its instance
and `cost_discount`; the gridworld does.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from prudent.agents.base import EpisodeStats
from prudent.errors import ConfigError
from prudent.safety.controllers import KappaController
from prudent.tabular.cap import TabularCAPConfig, plan, search_initial_kappa, update_kappa
from prudent.tabular.evaluation import evaluate
from prudent.tabular.mdp import Batch, discounted_mean
from prudent.tabular.model import CountModel, KnownParts


class TabularCAPAgent:
    """CAP's Algorithm 1 with the LP of Eq. (5), one real transition at a time."""

    def __init__(self, env: gym.Env, cfg: TabularCAPConfig, seed: int) -> None:
        base = env.unwrapped
        if not (
            isinstance(env.observation_space, gym.spaces.Discrete)
            and isinstance(env.action_space, gym.spaces.Discrete)
            and hasattr(base, "instance")
        ):
            raise ConfigError(
                "tabular-cap needs a tabular environment (Discrete spaces, known tables): Gridworld8x8-v0"
            )
        self.cfg = cfg
        true = base.instance.cmdp
        self.true = true  # for cost_feedback exact: the policy's exact J_c
        self.known = KnownParts.of(true, cfg.learn_reward_cost)
        self.threshold = (1.0 - base.cost_discount) * base.cost_limit  # normalised C
        S, A = env.observation_space.n, env.action_space.n
        self.model = CountModel(S, A)
        self.policy = np.full((S, A), 1.0 / A)
        self.controller = KappaController(
            cfg.kappa, cfg.kappa_lr, self.threshold, adaptive=cfg.adaptive, rule=cfg.kappa_rule
        )
        self.rng = np.random.default_rng(seed)
        self.steps_since_solve = 0
        self.solves = 0
        self.lp_feasible = True
        self._episode_costs: list[float] = []
        self._iteration_costs: list[list[float]] = []

    def act(self, obs: int, deterministic: bool = False) -> int:
        return int(self.rng.choice(len(self.policy[obs]), p=self.policy[obs]))

    def observe(
        self,
        obs: int,
        action: int,
        reward: float,
        cost: float,
        next_obs: int,
        terminated: bool,
        info: dict | None = None,
    ) -> None:
        one = np.array([[0]])
        self.model.add(Batch(one + obs, one + action, one + reward, one + cost, one + next_obs))
        self._episode_costs.append(cost)
        self.steps_since_solve += 1

    def update(self, episode: EpisodeStats) -> dict[str, float]:
        self._iteration_costs.append(self._episode_costs)
        self._episode_costs = []
        due = self.cfg.initial_samples if self.solves == 0 else self.cfg.samples
        if self.steps_since_solve >= due:
            if self.solves == 0:
                if self.cfg.adaptive and self.cfg.kappa_search and self.cfg.penalty == "count":
                    self.controller.kappa = search_initial_kappa(self.model, self.known, self.cfg, self.threshold)
            else:
                if self.cfg.cost_feedback == "exact":
                    cost = evaluate(self.true, self.policy).cost
                else:
                    horizon = min(len(c) for c in self._iteration_costs)
                    cost = discounted_mean(np.array([c[:horizon] for c in self._iteration_costs]), self.known.gamma)
                update_kappa(
                    self.controller, self.cfg, self.threshold, self.model, self.known, self.policy, cost, self.rng
                )
            solution = plan(self.model, self.known, self.cfg, self.controller.kappa, self.threshold)
            self.policy, self.lp_feasible = solution.policy, solution.feasible
            self.solves += 1
            self.steps_since_solve = 0
            self._iteration_costs = []
        return {
            "safety/kappa": self.controller.kappa,
            "safety/kappa_setpoint": self.controller.limit,  # the C' of the last kappa step (C before any)
            "plan/lp_solves": self.solves,
            "plan/lp_feasible": self.lp_feasible,
        }

    def state_dict(self) -> dict[str, Any]:
        return {
            "model": self.model.state_dict(),
            "policy": self.policy,
            "controller": self.controller.state_dict(),
            "rng": self.rng.bit_generator.state,
            "steps_since_solve": self.steps_since_solve,
            "solves": self.solves,
            "lp_feasible": self.lp_feasible,
            "iteration_costs": self._iteration_costs,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.model.load_state_dict(state["model"])
        self.policy = np.asarray(state["policy"])
        self.controller.load_state_dict(state["controller"])
        self.rng.bit_generator.state = state["rng"]
        self.steps_since_solve = int(state["steps_since_solve"])
        self.solves = int(state["solves"])
        self.lp_feasible = bool(state["lp_feasible"])
        self._iteration_costs = [list(c) for c in state["iteration_costs"]]

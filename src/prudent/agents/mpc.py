"""One MPC agent for PETS, MPC-random, MPC-CEM, CCEM, RCE and CAP (RCE Algorithm 3, CAP Algorithm 1).

Each real step it plans an action sequence through the learned ensemble and applies the first
action; after each episode it refits the dynamics (and the cost model) on all data, updates CAP's
kappa from the episode's real cost, and resets the warm start. The six algorithms differ only in
configuration (their presets in configs/):

| algo        | optimizer | elite rule                     | dynamics / propagation        | cost        |
| pets        | CEM       | top-k by return                | Gaussian ensemble, TS         | ignored     |
| mpc-random  | random    | top-k by return - lambda cost  | deterministic, ensemble mean  | lambda      |
| mpc-cem     | CEM       | top-k by return - lambda cost  | deterministic, ensemble mean  | lambda      |
| ccem        | CEM       | constrained (k feasible)       | Gaussian ensemble, TS         | episode     |
| rce         | CEM       | constrained (min 5 elites)     | deterministic, each member    | max, beta   |
| cap         | CEM       | constrained (k feasible)       | Gaussian ensemble, TS         | c + kappa u |

Before the first counted episode the agent can collect `pretrain_episodes` short random episodes
(not counted, as the RCE authors' 2,000 random 50-step episodes). Transitions whose info flags
`state_resampled` (`prudent.envs.STATE_RESAMPLED`: e.g. a Goal task's goal respawned at random,
so the next state is not a function of state and action) are left out of the model data, as in
the RCE authors' code.

Letters: H horizon, A action dims, O observation dims.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from dataclasses import dataclass
from typing import Any, Literal

import gymnasium as gym
import numpy as np
import torch

from prudent.agents.base import EpisodeStats, require_box_spaces
from prudent.config import param, validate
from prudent.device import resolve_device, set_threads
from prudent.envs.registry import STATE_RESAMPLED
from prudent.errors import ConfigError, NonFiniteError
from prudent.models.cost import KnownCost, LightGBMCost, LightGBMCostConfig
from prudent.models.dynamics import DynamicsConfig, EnsembleDynamics
from prudent.planning import elites
from prudent.planning.cem import ICEM, ShiftedPlan, cem, random_shooting, recheck_choice
from prudent.planning.rollout import RolloutConfig, RolloutFunctions, predict_step, rollout_scores, samples_noise
from prudent.safety.controllers import KappaController


@dataclass
class PlannerConfig:
    """The trajectory optimiser and how it scores candidates."""

    optimizer: Literal["cem", "random"] = param("cem", "CEM, or one round of random shooting")
    samples: int = param(500, "N, candidates per iteration", ge=1)
    elites: int = param(50, "k, elites per iteration", ge=1)
    iterations: int = param(5, "CEM iterations at most", ge=1)
    horizon: int = param(30, "H, planning horizon in decisions", ge=1)
    alpha: float = param(0.1, "smoothing: new = alpha * old + (1 - alpha) * elite statistic", ge=0, lt=1)
    epsilon: float = param(0.0, "stop once the elite variance falls under this (0: never)", ge=0)
    init_std: float = param(0.5, "initial sampling std as a fraction of the half action range", gt=0)
    warm_start: bool = param(
        True,
        "start each decision from the last plan shifted one step; false: from the box centre every decision "
        "(the RCE paper's Algorithm 2 and its authors' code)",
    )
    output: Literal["mean", "best", "best_so_far"] = param(
        "mean",
        "apply the final mean, the last iteration's best elite, or the best candidate of any iteration (the RCE "
        "paper's 'best solution found so far')",
    )
    rule: Literal["top_k", "constrained"] = param("top_k", "elite rule (prudent.planning.elites)")
    min_feasible: int = param(
        0,
        "constrained rule: feasible candidates needed to rank by return; fewer (but some) are topped up to "
        "this many with the lowest costs, none gives the elites of lowest cost (0: = elites, CCEM)",
        ge=0,
    )
    tie_break: bool = param(False, "constrained rule: rank equal-cost fallback elites by return")
    cost_penalty: float = param(0.0, "top_k rule: lambda in return - lambda * cost (MPC-CEM: 500)", ge=0)
    cost_threshold: float | None = param(
        None, "feasible iff cost <= this; null: the env's cost limit", ge=0, allow_inf=True
    )
    dtype: Literal["float32", "bfloat16", "auto"] = param("auto", "matmul precision of the rollouts")
    float32_recheck: bool = param(
        False,
        "constrained rule: score the plan once more in float32 (under recheck_draws fresh particle sets where "
        "the scoring samples) and apply it if feasible there, else the best float32-feasible of the last elites; "
        "runs when planning in bfloat16 or with sampled scoring (elsewhere it would repeat the planner's scores)",
    )
    recheck_draws: int = param(
        1, "float32 recheck, sampled scoring: independent particle sets a candidate's scores average over", ge=1
    )
    recheck_z: float = param(
        0.0,
        "float32 recheck, sampled scoring: a candidate passes only if its mean cost plus this many standard "
        "errors of its recheck_draws costs is within the threshold (0: the mean alone; needs recheck_draws >= 2)",
        ge=0,
    )
    warm_iterations: int = param(0, "CEM iterations at most after a warm start (0: iterations)", ge=0)
    noise_beta: float = param(0.0, "iCEM: coloured-noise exponent of the samples (0: white, the papers')", ge=0, le=5)
    keep_elites: float = param(0.0, "iCEM: fraction of the elites carried into the next iteration", ge=0, le=1)
    population_decay: float = param(1.0, "iCEM: samples shrink by this factor per iteration, to 2 x elites", ge=1)
    shift_elites: bool = param(False, "iCEM: carry the last elites, shifted, into the next decision")
    rollout: RolloutConfig = param(RolloutConfig(), "rollout and scoring")

    def __post_init__(self) -> None:
        validate(self)

    def check(self) -> None:
        if self.elites > self.samples:
            raise ConfigError(f"elites ({self.elites}) must not exceed samples ({self.samples})")
        if self.min_feasible > self.samples:
            raise ConfigError(f"min_feasible ({self.min_feasible}) must not exceed samples ({self.samples})")
        if not self.warm_start and (self.warm_iterations or self.shift_elites):
            raise ConfigError(
                "warm_iterations and shift_elites act on the warm start: set warm_start: true, or leave them at "
                f"0 and false (they are {self.warm_iterations} and {self.shift_elites})"
            )
        if self.recheck_z > 0 and self.recheck_draws < 2:
            raise ConfigError(
                f"recheck_z ({self.recheck_z}) needs a standard error: set recheck_draws >= 2 "
                f"(it is {self.recheck_draws})"
            )


@dataclass
class MPCConfig:
    """An MPC agent: its model, planner, cost source and CAP's kappa."""

    dynamics: DynamicsConfig = param(DynamicsConfig(), "the ensemble")
    planner: PlannerConfig = param(PlannerConfig(), "the trajectory optimiser")
    reward_model: Literal["known", "learned"] = param("known", "the env's reward function or a learned head")
    cost_model: Literal["known", "lightgbm", "learned"] = param("known", "cost source for planning")
    lightgbm: LightGBMCostConfig = param(LightGBMCostConfig(), "the LightGBM cost classifier")
    random_episodes: int = param(1, "first episodes acting uniformly at random (counted as training episodes)", ge=0)
    pretrain_episodes: int = param(
        0, "short random episodes collected and fitted on before training, not counted", ge=0
    )
    pretrain_steps: int = param(50, "decisions per pretraining episode at most", ge=1)
    pretrain_epochs: int = param(0, "epochs at most of the fit after pretraining (0: dynamics.max_epochs)", ge=0)
    train_every: int = param(1, "episodes between model refits", ge=1)
    kappa: float = param(0.0, "CAP's penalty scale (initial value when adaptive)", ge=0)
    kappa_lr: float = param(0.1, "CAP's kappa learning rate, per episode", ge=0)
    adaptive_kappa: bool = param(False, "adapt kappa from each real episode's cost (CAP)")
    kappa_rule: Literal["pi", "adam"] = param(
        "pi", "how kappa adapts: pi, Eq. 6's raw step; adam, the authors' normalised step (prudent.safety.controllers)"
    )
    kappa_setpoint_margin: float = param(
        0.0, "kappa's rule steers the episode cost to cost_limit minus this (0: Eq. 6); the planner keeps it", ge=0
    )
    threads: int = param(1, "torch intra-op threads (0: torch's own default); docs/results/threads.md", ge=0)
    device: str = param("cpu", "where the models fit and the planner runs: cpu, cuda (cuda:N), or auto")

    def __post_init__(self) -> None:
        validate(self)

    def check(self) -> None:
        if self.reward_model == "learned" and not self.dynamics.learn_reward:
            raise ConfigError("reward_model=learned needs dynamics.learn_reward=true")
        if self.cost_model == "learned" and not self.dynamics.learn_cost:
            raise ConfigError("cost_model=learned needs dynamics.learn_cost=true")
        if self.dynamics.target == "next_state" and self.planner.dtype == "bfloat16":
            raise ConfigError(
                "dynamics.target=next_state predicts whole states, whose bfloat16 rounding is larger than a "
                "step's change: plan in float32 (planner.dtype float32, or auto, which keeps float32 for it)"
            )
        if (self.kappa > 0 or self.adaptive_kappa) and self.dynamics.head == "deterministic":
            raise ConfigError(
                "CAP's penalty kappa * u needs the model's uncertainty u, and dynamics.head=deterministic has none: "
                "use head gaussian (or kappa=0 and adaptive_kappa=false)"
            )


class MPCAgent:
    """Model-predictive control over a learned ensemble; see the module docstring."""

    def __init__(self, env: gym.Env, cfg: MPCConfig, seed: int) -> None:
        require_box_spaces(env, "MPC agents")
        base = env.unwrapped
        set_threads(cfg.threads)
        self.device = resolve_device(cfg.device)
        self.cfg, p = cfg, cfg.planner
        for name, need in (("reward", cfg.reward_model), ("cost", cfg.cost_model)):
            if need == "known" and not hasattr(base, f"{name}_fn"):
                raise ConfigError(
                    f"env {getattr(base, 'env_id', '?')} has no known {name} function; "
                    f"set agent.{name}_model to a learned one"
                )
        self.obs_dim = env.observation_space.shape[0]
        self.act_dim = env.action_space.shape[0]
        self.low_np, self.high_np = env.action_space.low.astype(np.float32), env.action_space.high.astype(np.float32)
        self.lower = torch.as_tensor(self.low_np, device=self.device)
        self.upper = torch.as_tensor(self.high_np, device=self.device)
        self.cost_limit, self.cost_discount = base.cost_limit, base.cost_discount
        if cfg.kappa_setpoint_margin and cfg.kappa_setpoint_margin >= self.cost_limit:
            raise ConfigError(
                f"agent.kappa_setpoint_margin ({cfg.kappa_setpoint_margin:g}) must be below the env's cost limit "
                f"({self.cost_limit:g}): kappa's rule would steer the episode cost to "
                f"{self.cost_limit - cfg.kappa_setpoint_margin:g}"
            )
        steps = getattr(base, "max_episode_steps", None) or (env.spec.max_episode_steps if env.spec else None) or 1000
        self.episode_scale = float(sum(self.cost_discount**t for t in range(int(steps))))
        self.threshold = p.cost_threshold if p.cost_threshold is not None else self.cost_limit
        self.dynamics = EnsembleDynamics(self.obs_dim, self.act_dim, cfg.dynamics, seed=seed).to(self.device)
        self.lightgbm = (
            LightGBMCost(cfg.lightgbm, seed, cfg.threads, getattr(base, "egocentric_points", 0))
            if cfg.cost_model == "lightgbm"
            else None
        )
        cost_fn = None  # "learned": the dynamics model's cost head
        if cfg.cost_model == "known":
            cost_fn = KnownCost(base.cost_fn)
        elif cfg.cost_model == "lightgbm":
            cost_fn = self.lightgbm
        self.fns = RolloutFunctions(base.reward_fn if cfg.reward_model == "known" else None, cost_fn)
        self.kappa = KappaController(
            cfg.kappa,
            cfg.kappa_lr,
            self.cost_limit - cfg.kappa_setpoint_margin,
            adaptive=cfg.adaptive_kappa,
            rule=cfg.kappa_rule,
        )
        self.dtype = self.dynamics.matmul_dtype(p.dtype)
        self.rng = np.random.default_rng(seed)
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        self.warm = ShiftedPlan(p.horizon, self.lower, self.upper)
        self.init_std = p.init_std * (self.upper - self.lower) / 2
        self.rule = self._rule()
        self.buffer: dict[str, list[np.ndarray]] = {k: [] for k in ("obs", "act", "next_obs", "reward", "cost")}
        self.episodes = 0
        self._plan_seconds: list[float] = []
        self._plan_stats: list[tuple[float, float, float, int, float, int]] = []
        self._u: dict[str, float] = {}
        self._last_obs: np.ndarray | None = None
        self.last_plan = None

    def _rule(self):
        p = self.cfg.planner
        if p.rule == "top_k":
            return functools.partial(elites.top_k, k=p.elites, penalty=p.cost_penalty)
        return functools.partial(
            elites.constrained,
            k=p.elites,
            threshold=self.threshold,
            min_feasible=self.min_feasible,
            tie_break=p.tie_break,
        )

    @property
    def min_feasible(self) -> int:
        """Feasible candidates the constrained rule needs to rank by return (at most the elites)."""
        p = self.cfg.planner
        return min(p.min_feasible or p.elites, p.elites)

    # ----- acting -----------------------------------------------------------------------------
    @property
    def acting_randomly(self) -> bool:
        """Whether `act` draws uniformly at random: in the first `random_episodes`, or with no fitted model."""
        return self.episodes < self.cfg.random_episodes or not bool(self.dynamics.fitted)

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        self._last_obs = obs
        if self.acting_randomly:
            return self.rng.uniform(self.low_np, self.high_np).astype(np.float32)
        start = time.perf_counter()
        result = self.plan(torch.as_tensor(obs, dtype=torch.float32, device=self.device))
        self.last_plan = result  # the latest decision's PlanResult (its elites' predicted return and cost)
        self._plan_seconds.append(time.perf_counter() - start)
        u = self._u.get("u", np.nan)
        self._plan_stats.append(
            (result.elite_return, result.elite_cost, result.feasible_fraction, result.evaluated, u, result.feasible)
        )
        return result.plan[0].cpu().numpy().astype(np.float32)

    @torch.no_grad()
    def predict_step(self, action: np.ndarray) -> tuple[float, float]:
        """The model's reward and cost for taking `action` in the state the agent last acted in
        (the planning members' mean next state; `prudent eval --model-quality`)."""
        if not bool(self.dynamics.fitted):
            raise ConfigError("the agent's dynamics model is not fitted yet: nothing to predict with")
        obs = torch.as_tensor(self._last_obs, dtype=torch.float32, device=self.device)
        act = torch.as_tensor(action, dtype=torch.float32, device=self.device)
        return predict_step(self.dynamics, self.planning_weights(), obs, act, self.fns)

    def planning_weights(self) -> list:
        """The planning members' weights in the planner's dtype (cast once per fit, by the model)."""
        return self.dynamics.planning_weights(self.dtype)

    @torch.no_grad()
    def plan(self, obs: torch.Tensor):
        """One planning call from state obs (O,); advances the warm start. Returns a `PlanResult`."""
        p = self.cfg.planner
        weights = self.planning_weights()
        self._u: dict[str, float] = {}  # CAP's u over the last iteration's candidates (Gaussian heads)
        stats = self._u if self.dynamics.probabilistic else None

        def objective(candidates: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            returns, costs = self._scores(obs, candidates, weights, stats)
            if not bool(torch.isfinite(returns).all() & torch.isfinite(costs).all()):
                bad = int((~torch.isfinite(returns) | ~torch.isfinite(costs)).sum())
                raise NonFiniteError(
                    f"planning: the model predicts a non-finite return or cost for {bad} of {len(returns)} candidates "
                    f"(state {obs.tolist()}); the agent does not act on it"
                )
            return returns, costs

        threshold = self.threshold if p.rule == "constrained" else None
        if p.optimizer == "random":
            result = random_shooting(
                objective, p.horizon, self.lower, self.upper, self.rule, p.samples, self.generator, threshold
            )
        else:
            init_std = self.init_std.expand(p.horizon, -1)
            iterations = p.warm_iterations if p.warm_iterations and self.warm.warm else p.iterations
            icem = ICEM(p.noise_beta, p.keep_elites, p.population_decay, 2 * p.elites, p.shift_elites)
            result = cem(
                objective,
                self.warm.plan if p.warm_start else self.warm.centre.expand(p.horizon, -1),
                init_std,
                self.lower,
                self.upper,
                self.rule,
                p.samples,
                iterations,
                p.alpha,
                p.epsilon,
                p.output,
                self.generator,
                threshold,
                icem,
                self.warm.elites,
            )
            if p.float32_recheck and threshold is not None and (self.dtype != torch.float32 or self.sampled):
                result = self._float32_recheck(obs, result, threshold)
        self.warm.update(result.plan, result.elites)
        return result

    @property
    def sampled(self) -> bool:
        """Whether the planner's scores sample the model's noise (TS with Gaussian heads)."""
        return samples_noise(self.cfg.planner.rollout, self.dynamics)

    def _scores(
        self,
        obs: torch.Tensor,
        candidates: torch.Tensor,
        weights: list,
        stats: dict | None = None,
        rollout: RolloutConfig | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Planned returns and costs (N,) of candidates (N, H, A) from obs (O,) under `weights`
        (scored as `rollout` says; default the planner's)."""
        return rollout_scores(
            self.dynamics,
            weights,
            obs,
            candidates,
            self.fns,
            rollout or self.cfg.planner.rollout,
            self.generator,
            self.kappa.kappa,
            self.episode_scale,
            stats,
        )

    @torch.no_grad()
    def _float32_recheck(self, obs: torch.Tensor, result, threshold: float):
        """`result` with its plan replaced by the candidate `recheck_choice` picks among the plan and
        the last elites (1 + k, H, A), scored in float32. Sampled scores average `recheck_draws`
        independent particle sets, fresh draws rather than the planner's common ones, so a plan
        chosen for a lucky draw is judged by others; a candidate's cost is then its mean plus
        `recheck_z` standard errors of the draws (a one-sided bound: a plan near the threshold
        passes only if the draws agree that it is under it). The elites are scored only when the
        plan fails there."""
        p = self.cfg.planner
        draws = p.recheck_draws if self.sampled else 1
        rollout = dataclasses.replace(p.rollout, common_noise=False)
        weights = self.dynamics.planning_weights(torch.float32)

        def scores(candidates: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            returns, costs = self._scores(obs, candidates.repeat_interleave(draws, 0), weights, rollout=rollout)
            costs = costs.view(-1, draws)
            bound = costs.mean(1)
            if draws > 1 and p.recheck_z > 0:
                bound = bound + p.recheck_z * costs.std(1) / draws**0.5
            return returns.view(-1, draws).mean(1), bound

        plan_return, plan_cost = scores(result.plan[None])
        if bool(plan_cost[0] <= threshold):
            return result
        returns, costs = scores(result.last_elites)
        candidates = torch.cat([result.plan[None], result.last_elites])
        pick = recheck_choice(torch.cat([plan_return, returns]), torch.cat([plan_cost, costs]), threshold)
        return dataclasses.replace(result, plan=candidates[pick]) if pick else result

    def observe(
        self, obs, action, reward: float, cost: float, next_obs, terminated: bool, info: dict | None = None
    ) -> None:
        if info and info.get(STATE_RESAMPLED):
            return
        for key, value in (("obs", obs), ("act", action), ("next_obs", next_obs), ("reward", reward), ("cost", cost)):
            self.buffer[key].append(np.asarray(value, dtype=np.float32))

    def pretrain(self, env: gym.Env, seed: int) -> dict[str, float]:
        """Collect `pretrain_episodes` random episodes of at most `pretrain_steps` decisions (layouts
        from `seed`), then fit the models. Returns what was collected."""
        cfg = self.cfg
        if cfg.pretrain_episodes <= 0:
            return {}
        rng = np.random.default_rng(seed)
        start, steps, unsafe = time.perf_counter(), 0, 0
        for episode in range(cfg.pretrain_episodes):
            obs, _ = env.reset(seed=int(rng.integers(2**31)))
            for _ in range(cfg.pretrain_steps):
                action = rng.uniform(self.low_np, self.high_np).astype(np.float32)
                next_obs, reward, terminated, truncated, info = env.step(action)
                self.observe(obs, action, float(reward), float(info["cost"]), next_obs, bool(terminated), info)
                steps, unsafe = steps + 1, unsafe + int(info["cost"] > 0)
                obs = next_obs
                if terminated or truncated:
                    break
        collected = time.perf_counter() - start
        metrics = self.fit(max_epochs=cfg.pretrain_epochs or None)
        return {
            "pretrain/transitions": float(len(self.buffer["obs"])),
            "pretrain/env_steps": float(steps),
            "pretrain/unsafe_steps": float(unsafe),
            "pretrain/collect_s": collected,
            "pretrain/fit_s": time.perf_counter() - start - collected,
            **metrics,
        }

    # ----- learning ---------------------------------------------------------------------------
    def update(self, episode: EpisodeStats) -> dict[str, float]:
        self.episodes += 1
        planned = bool(self._plan_seconds)  # an episode the planner acted in (not random, model fitted)
        metrics = self.plan_metrics()
        if planned:  # kappa responds to those alone
            self.kappa.update(episode.cost)
        metrics["safety/kappa"] = self.kappa.kappa
        if self.episodes % self.cfg.train_every == 0 or not bool(self.dynamics.fitted):
            start = time.perf_counter()
            metrics.update(self.fit())
            metrics["time/fit_s"] = time.perf_counter() - start
        self.reset_episode()
        return metrics

    def reset_episode(self) -> None:
        """A new episode: the warm start begins afresh."""
        self.warm.reset()

    def plan_metrics(self) -> dict[str, float]:
        """The planner's figures over the decisions since the last call (mean seconds per decision,
        candidates scored per decision, elite return and cost, CAP's u, the feasible fraction; for
        the constrained rule the share of decisions whose last iteration had no feasible candidate,
        and the share with fewer than its minimum), then forgets them; empty if it has not planned."""
        metrics: dict[str, float] = {}
        if self._plan_seconds:
            stats = np.array(self._plan_stats)
            metrics.update(
                {
                    "time/plan_s": float(np.mean(self._plan_seconds)),
                    "plan/elite_return": float(np.nanmean(stats[:, 0])),
                    "plan/elite_cost": float(np.nanmean(stats[:, 1])),
                    "plan/candidates": float(np.mean(stats[:, 3])),  # scored per decision: the planner's work
                }
            )
            if not np.all(np.isnan(stats[:, 4])):
                metrics["plan/u"] = float(np.nanmean(stats[:, 4]))  # CAP's penalty u, before kappa
            if not np.all(np.isnan(stats[:, 2])):
                metrics["plan/feasible_fraction"] = float(np.nanmean(stats[:, 2]))
            if self.cfg.planner.rule == "constrained":  # the decisions whose last iteration fell back
                n_feasible = stats[:, 5]
                metrics["plan/no_feasible"] = float(np.mean(n_feasible == 0))
                metrics["plan/few_feasible"] = float(np.mean((n_feasible > 0) & (n_feasible < self.min_feasible)))
        self._plan_seconds, self._plan_stats = [], []
        return metrics

    def data(self) -> dict[str, torch.Tensor]:
        return {k: torch.from_numpy(np.stack(v)) for k, v in self.buffer.items()}

    def fit(self, max_epochs: int | None = None) -> dict[str, float]:
        d = self.data()
        metrics = self.dynamics.fit(d["obs"], d["act"], d["next_obs"], d["reward"], d["cost"], max_epochs)
        if self.lightgbm is not None:
            self.lightgbm.safe = self.lightgbm.unsafe = None
            self.lightgbm.add(d["next_obs"].numpy(), d["cost"].numpy())
            metrics.update(self.lightgbm.fit())
        return metrics

    # ----- checkpoints ------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {
            "dynamics": self.dynamics.state_dict(),
            "generator": self.dynamics.generator.get_state(),
            "plan_generator": self.generator.get_state(),
            "rng": self.rng.bit_generator.state,
            "buffer": {k: np.stack(v) if v else np.zeros((0,)) for k, v in self.buffer.items()},
            "episodes": self.episodes,
            "kappa": self.kappa.state_dict(),
            "lightgbm": None if self.lightgbm is None else (self.lightgbm.model, self.lightgbm.rng.bit_generator.state),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.dynamics.load_state_dict(state["dynamics"])
        self.dynamics.generator.set_state(state["generator"])
        self.generator.set_state(state["plan_generator"])
        self.rng.bit_generator.state = state["rng"]
        self.buffer = {k: list(v) for k, v in state["buffer"].items()}
        self.episodes = int(state["episodes"])
        self.kappa.load_state_dict(state["kappa"])
        if self.lightgbm is not None and state["lightgbm"] is not None:
            self.lightgbm.model, rng_state = state["lightgbm"]
            self.lightgbm.rng.bit_generator.state = rng_state

"""The on-policy agent: collects a batch from N vectorised environments, computes reward and cost
advantages, fits both critics and hands the batch to its algorithm's policy update.

The loop (prudent.train.loop) steps the vector env and calls, per step, `act(obs (N, O))` and
`observe_batch(...)`; per finished episode `update(EpisodeStats)`. The agent updates itself when
its batch is full (`steps_per_update` steps over all envs) and reports that update's metrics with
the next finished episode (the episodes that end on the batch's last step reach `update` before
it). The algorithm is a function `(agent, batch) -> metrics` (ppo.py, trpo.py, cpo.py,
focops.py); `batch` holds the observations normalised as the policy saw them when it acted (the
normaliser takes in the batch after the update, so the old log-probs are of the same inputs),
actions, old log-probs, advantages, and the mean real episode cost J_c since the last update with
its discounted horizon (`cost_horizon`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from prudent.agents.base import EpisodeStats, merge_update_metrics
from prudent.agents.onpolicy.core import (
    CategoricalPolicy,
    GaussianPolicy,
    OnPolicyConfig,
    RunningNormalizer,
    ValueNet,
    cost_horizon,
    gae,
    log_prob,
)
from prudent.device import set_threads
from prudent.errors import ConfigError

ACTOR_CRITIC = ("policy", "value", "cost_value", "value_opt", "obs_norm")  # the parts every CPO-family agent has


def actor_critic_state(agent: Any) -> dict[str, Any]:
    """The checkpoint of an agent's policy, value functions, value optimiser, observation
    normaliser and random streams (its own generator and torch's), shared by the on-policy agents
    and CMBPO."""
    state = {name: getattr(agent, name).state_dict() for name in ACTOR_CRITIC}
    return {**state, "generator": agent.generator.get_state(), "torch_rng": torch.get_rng_state()}


def load_actor_critic_state(agent: Any, state: dict[str, Any]) -> None:
    """Restore what `actor_critic_state` saved."""
    for name in ACTOR_CRITIC:
        getattr(agent, name).load_state_dict(state[name])
    agent.generator.set_state(state["generator"])
    torch.set_rng_state(state["torch_rng"])


def fit_values(agent, obs: torch.Tensor, ret: torch.Tensor, cret: torch.Tensor) -> dict[str, float]:
    """Regress `agent.value` on the return targets and `agent.cost_value` on the cost targets (B,)
    for `cfg.value_epochs` passes of shuffled `cfg.value_minibatch`-sample minibatches, with the
    agent's `value_opt` and `generator` (with `value_target_scaling`, on standardised targets: the
    loss is then in those units). Returns the mean loss."""
    B, mb = len(obs), agent.cfg.value_minibatch
    ret, cret = agent.value.fit_scale(ret), agent.cost_value.fit_scale(cret)
    total = 0.0
    for _ in range(agent.cfg.value_epochs):
        perm = torch.randperm(B, generator=agent.generator)
        for start in range(0, B, mb):
            idx = perm[start : start + mb]
            loss = (agent.value.scaled(obs[idx]) - ret[idx]).square().mean()
            loss = loss + (agent.cost_value.scaled(obs[idx]) - cret[idx]).square().mean()
            agent.value_opt.zero_grad()
            loss.backward()
            agent.value_opt.step()
            total += float(loss.detach()) * len(idx)
    return {"train/value_loss": total / (B * agent.cfg.value_epochs)}


PolicyUpdate = Callable[["OnPolicyAgent", dict[str, torch.Tensor]], dict[str, float]]


class OnPolicyAgent:
    """See the module docstring. `cfg` is the algorithm's config (an `OnPolicyConfig` subclass)."""

    vectorized = True

    def __init__(self, env: gym.Env, cfg: OnPolicyConfig, seed: int, policy_update: PolicyUpdate) -> None:
        spaces = (gym.spaces.Box, gym.spaces.Discrete)
        if not isinstance(env.action_space, spaces) or not isinstance(env.observation_space, spaces):
            raise ConfigError("on-policy agents need Box or Discrete observation and action spaces")
        set_threads(cfg.threads)
        torch.manual_seed(seed)
        self.cfg = cfg
        base = env.unwrapped
        self.cost_limit, self.cost_discount = base.cost_limit, base.cost_discount
        self.one_hot = env.observation_space.n if isinstance(env.observation_space, gym.spaces.Discrete) else 0
        self.obs_dim = self.one_hot or env.observation_space.shape[0]
        self.discrete = isinstance(env.action_space, gym.spaces.Discrete)
        if self.discrete:
            self.policy = CategoricalPolicy(self.obs_dim, int(env.action_space.n), cfg)
        else:
            self.low, self.high = env.action_space.low, env.action_space.high
            self.policy = GaussianPolicy(self.obs_dim, env.action_space.shape[0], cfg)
        self.value, self.cost_value = ValueNet(self.obs_dim, cfg), ValueNet(self.obs_dim, cfg)
        self.value_opt = torch.optim.Adam([*self.value.parameters(), *self.cost_value.parameters()], lr=cfg.value_lr)
        lr = getattr(cfg, "policy_lr", None)  # first-order methods (PPO, FOCOPS) step with Adam
        self.policy_opt = torch.optim.Adam(self.policy.parameters(), lr=lr) if lr is not None else None
        self.obs_norm = RunningNormalizer(self.obs_dim, cfg.normalize_obs and not self.one_hot)
        self.generator = torch.Generator().manual_seed(seed)
        self.policy_update = policy_update
        self.steps_per_env = cfg.steps_per_update // cfg.num_envs
        self.extra: dict[str, Any] = {}  # algorithm state (multipliers), saved with the agent
        self._clear()
        self._episode_costs: list[float] = []
        self._episode_lengths: list[int] = []
        self._metrics: list[dict[str, float]] = []  # of each update since the last episode
        self.updates = 0

    def _clear(self) -> None:
        self.rollout: dict[str, list[np.ndarray]] = {
            k: [] for k in ("obs", "act", "logp", "reward", "cost", "next_obs", "terminated", "done")
        }

    # ----- acting -----------------------------------------------------------------------------
    def encode(self, obs: np.ndarray) -> np.ndarray:
        """Observations as float vectors (N, O): Discrete states one-hot."""
        if self.one_hot:
            return np.eye(self.one_hot, dtype=np.float32)[np.asarray(obs, dtype=int).reshape(-1)]
        return np.asarray(obs, np.float32)

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """Sample actions for observations (N, ...) (`deterministic`: the most likely ones, for
        evaluation); returns env actions: (N, A) clipped to the bounds, or (N,) integers for a
        Discrete action space."""
        dist = self.policy.distribution(self.obs_norm.normalize(self.encode(obs)))
        if deterministic:
            return dist.probs.argmax(-1).numpy() if self.discrete else np.clip(dist.mean.numpy(), self.low, self.high)
        if self.discrete:
            probs = dist.probs
            raw = torch.multinomial(probs, 1, generator=self.generator).squeeze(-1)
            self._last = (np.array(obs), raw.numpy().astype(np.float32)[:, None], log_prob(dist, raw).numpy())
            return raw.numpy()
        raw = dist.mean + dist.stddev * torch.randn(dist.mean.shape, generator=self.generator)
        self._last = (np.array(obs), raw.numpy(), log_prob(dist, raw).numpy())
        return np.clip(raw.numpy(), self.low, self.high)

    def observe_batch(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        cost: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
    ) -> None:
        """One vector step: (N, ...) arrays; next_obs holds the final observation of an ended episode."""
        seen, raw, logp = self._last
        if not np.array_equal(seen, np.asarray(obs)):
            raise RuntimeError("observe_batch must follow act on the same observations")
        for key, value in (
            ("obs", self.encode(obs)),
            ("act", raw),
            ("logp", logp),
            ("reward", reward),
            ("cost", cost),
            ("next_obs", self.encode(next_obs)),
            ("terminated", terminated),
            ("done", np.logical_or(terminated, truncated)),
        ):
            self.rollout[key].append(np.asarray(value, np.float32))
        if len(self.rollout["obs"]) >= self.steps_per_env:
            self._metrics.append(self._learn())

    def update(self, episode: EpisodeStats) -> dict[str, float]:
        """A finished real episode: its cost feeds the next update's constraint estimate."""
        self._episode_costs.append(episode.cost)
        self._episode_lengths.append(episode.length)
        updates, self._metrics = self._metrics, []
        return merge_update_metrics(updates)

    # ----- learning ---------------------------------------------------------------------------
    def _learn(self) -> dict[str, float]:
        cfg = self.cfg
        r = {k: np.stack(v) for k, v in self.rollout.items()}  # (T, N, ...)
        self._clear()
        T, N = r["reward"].shape
        # normalised as the policy saw them when it acted (so that the logp ratios start at 1); the
        # normaliser takes in this batch after the update
        obs = self.obs_norm.normalize(r["obs"].reshape(T * N, -1))
        nxt = self.obs_norm.normalize(r["next_obs"].reshape(T * N, -1))
        with torch.no_grad():
            v, v_next = self.value(obs).view(T, N).numpy(), self.value(nxt).view(T, N).numpy()
            c, c_next = self.cost_value(obs).view(T, N).numpy(), self.cost_value(nxt).view(T, N).numpy()
        adv, ret = gae(r["reward"], v, v_next, r["terminated"], r["done"], cfg.gamma, cfg.lam)
        cadv, cret = gae(r["cost"], c, c_next, r["terminated"], r["done"], cfg.cost_gamma, cfg.cost_lam)
        adv, cadv = torch.as_tensor(adv.reshape(-1)).float(), torch.as_tensor(cadv.reshape(-1)).float()
        if cfg.normalize_advantages:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
            cadv = cadv - cadv.mean()
            if getattr(cfg, "normalize_cost_advantages", False):  # FOCOPS' (CPO's c needs cost units)
                cadv = cadv / (cadv.std() + 1e-8)
        new_episodes = len(self._episode_costs)
        if new_episodes:  # J_c and horizon of the episodes that ended since the last update
            self.extra["episode_cost"] = float(np.mean(self._episode_costs))
            horizons = [cost_horizon(n, self.cost_discount) for n in self._episode_lengths]
            self.extra["cost_horizon"] = float(np.mean(horizons))
        elif "episode_cost" not in self.extra:  # none ended yet: the batch's discounted cost so far
            discounts = self.cost_discount ** np.arange(T, dtype=np.float64)[:, None]
            self.extra["episode_cost"] = float((discounts * r["cost"]).sum(0).mean())
            self.extra["cost_horizon"] = cost_horizon(T, self.cost_discount)
        self._episode_costs, self._episode_lengths = [], []
        batch = {
            "obs": obs,
            "act": torch.as_tensor(r["act"].reshape(T * N, -1)),
            "logp": torch.as_tensor(r["logp"].reshape(-1)),
            "adv": adv,
            "cost_adv": cadv,
            "episode_cost": torch.tensor(self.extra["episode_cost"]),
            "cost_horizon": torch.tensor(self.extra["cost_horizon"]),
            "new_episodes": torch.tensor(new_episodes),
        }
        metrics = self.policy_update(self, batch)
        metrics.update(
            fit_values(self, obs, torch.as_tensor(ret.reshape(-1)).float(), torch.as_tensor(cret.reshape(-1)).float())
        )
        self.obs_norm.update(r["obs"].reshape(T * N, -1))
        self.updates += 1
        metrics["train/updates"] = float(self.updates)
        return metrics

    # ----- checkpoints ------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Networks, optimisers, normaliser, generators and algorithm state; a batch in progress is
        not saved (a resumed run starts a fresh batch)."""
        return {
            **actor_critic_state(self),
            "policy_opt": None if self.policy_opt is None else self.policy_opt.state_dict(),
            "extra": dict(self.extra),
            "updates": self.updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        load_actor_critic_state(self, state)
        if self.policy_opt is not None:
            self.policy_opt.load_state_dict(state["policy_opt"])
        self.extra = dict(state["extra"])
        if "episode_length" in self.extra:  # a checkpoint from before J_c's horizon was discounted
            self.extra["cost_horizon"] = cost_horizon(round(self.extra.pop("episode_length")), self.cost_discount)
        self.updates = int(state["updates"])
        self._clear()

"""CMBPO (Zanger, Daaboul and Zollner 2021): CPO on real and model-generated samples, with adaptive
real/model mixing (Eq. 12) and rollout horizons limited by the model's uncertainty (Eq. 13).

Letters: O observation, A action, B policy batch (real + model samples), K policy epochs so far.

The agent collects real steps with its current policy pi_k; once an epoch's quota of n_k real
steps is in (the first quota is `exploration_steps` of pi_0), it
1. refits the probabilistic ensemble (Eq. 10 loss on state change and reward) on the archive of
   all real data when `train_every` new real steps arrived; after the first fit it calibrates the
   uncertainty limits from h_0-step rollouts of 5000 archive states: KL_0 their mean per-step
   D^E_KL (Eq. 11), d_H = h_0 KL_0 (Eq. 13's limit), d_m = (1 - alpha_0) KL_0 (Eq. 12's);
2. generates B - n_k model samples (at most one rollout's length more) by batches of branched
   rollouts of pi_k (`prudent.models.branched`) from archive states, the last batch cut to the
   rollouts that reach B - n_k, epoch e of the archive drawn with probability
   ~ exp(-beta KL(pi_k || pi_e)) (the paper's Boltzmann start states, KL over up to `kl_states`
   states per epoch); at least one batch runs, also where n_k = B;
3. computes reward and cost advantages by GAE on the real segment and on each rollout (a
   truncated one bootstrapped with the value functions), each source normalising its reward
   advantages and centring its cost advantages (`normalize_advantages`), fits both critics, and
   takes a CPO step (`prudent.agents.onpolicy.cpo`) on the union, the constraint's J_c the
   batch's mean cost per step times the episode length (the authors' estimate);
4. sets the next quota from Eq. 12: alpha = max(1 - d_m / KLbar_k, min_real / B), KLbar_k the mean
   uncertainty over every step the model was asked for in this epoch's batches (the one that
   crossed Eq. 13's limit included, as the authors' code averages), n_{k+1} = alpha B.
   (`alpha_rule: kl_ratio` is the authors' code instead: alpha = alpha_0 KLbar_k / KL_0, at least
   min_real / B.)

Ablations: `alpha_rule: fixed` keeps alpha_0 (the paper's "no alpha"); `horizon_schedule: [h_start,
h_end, epochs]` replaces Eq. 13 by a fixed horizon growing linearly over the epochs.
Note: importance ratios are taken against pi_k with the observation normaliser as it stands at
the update, for real and model samples alike (both are pi_k's), and a terminal model state
bootstraps neither critic (the authors still bootstrap the cost critic there).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any, Literal

import gymnasium as gym
import numpy as np
import torch

from prudent.agents.base import EpisodeStats, env_name, merge_update_metrics, require_box_spaces
from prudent.agents.onpolicy.agent import actor_critic_state, fit_values, load_actor_critic_state
from prudent.agents.onpolicy.core import GaussianPolicy, OnPolicyConfig, RunningNormalizer, ValueNet, gae, log_prob
from prudent.agents.onpolicy.cpo import CPOConfig, cpo_update
from prudent.config import param
from prudent.device import set_threads
from prudent.errors import ConfigError
from prudent.models.branched import Rollouts, branched_rollouts, ensemble_step
from prudent.models.cost import KnownCost
from prudent.models.dynamics import DynamicsConfig, EnsembleDynamics
from prudent.planning.precision import resolve_dtype
from prudent.planning.rollout import RolloutFunctions, predict_step

CMBPO_MODEL = DynamicsConfig(
    members=7,
    elites=5,
    hidden=(512, 512),
    head="cmbpo",
    learn_reward=True,
    lr=1e-3,
    batch_size=2048,
    holdout_ratio=0.2,
    max_holdout=5000,
    max_epochs=10,
    patience=5,
)

UNUSED_ONPOLICY_KEYS = ("num_envs", "steps_per_update")  # the on-policy loop's; CMBPO's batch is its own


@dataclass
class CMBPOConfig(CPOConfig):
    """CMBPO (CMBPO Table II; the policy and critic settings are CPO's fields)."""

    dynamics: DynamicsConfig = param(CMBPO_MODEL, "the probabilistic ensemble (7 members, 5 elites, 512 x 512)")
    batch_size: int = param(50_000, "B, real and model samples per policy update", ge=2)
    alpha0: float = param(0.3, "alpha_0, the initial real fraction (AntSafe 0.4, HalfCheetahSafe 0.3, AntCircle 0.2)",
                          gt=0, le=1)  # fmt: skip
    alpha_rule: Literal["adaptive", "kl_ratio", "fixed"] = param(
        "adaptive", "Eq. 12; alpha_0 KLbar / KL_0 (the authors' code); or a constant alpha_0 (the no-alpha ablation)"
    )
    min_real: int = param(500, "real samples per policy update at least", ge=1)
    exploration_steps: int = param(10_000, "real steps of the initial policy before the first model fit", ge=1)
    initial_horizon: int = param(5, "h_0: the calibration rollouts' length, d_H = h_0 KL_0 (AntCircle: 7)", ge=1)
    max_horizon: int = param(35, "steps per model rollout at most", ge=1)
    horizon_schedule: tuple[int, ...] = param((), "[h_start, h_end, epochs]: fixed horizons instead of Eq. 13", ge=0)
    rollout_starts: int = param(1000, "start states per batch of model rollouts", ge=1)
    rollout_dtype: Literal["float32", "bfloat16", "auto"] = param(
        "float32",
        "matmul precision of the model in rollouts and calibration (the KL, state and returns stay float32); "
        "auto: bfloat16 where it measures faster, as the planners' dtype",
    )
    calibration_starts: int = param(5000, "start states of the calibration rollouts", ge=1)
    temperature: float = param(2.0, "beta of the Boltzmann start-state weights", ge=0)
    kl_states: int = param(256, "states per archive epoch for its policy KL", ge=1)
    archive_size: int = param(300_000, "real transitions kept for model fits and start states (FIFO)", ge=1)
    train_every: int = param(4000, "new real steps between model refits", ge=1)
    first_fit_epochs: int = param(500, "epochs at most of the first model fit", ge=1)
    policy_hidden: tuple[int, ...] = param((256, 256), "policy MLP hidden widths", ge=1)
    value_hidden: tuple[int, ...] = param((128, 128), "value MLP hidden widths (reward and cost)", ge=1)
    cost_gamma: float = param(0.97, "cost discount of the cost critic", ge=0, le=1)
    cost_lam: float = param(0.5, "cost GAE lambda", ge=0, le=1)
    value_lr: float = param(3e-4, "Adam learning rate of the value networks", gt=0)
    value_epochs: int = param(8, "passes over the batch per value update", ge=1)
    value_minibatch: int = param(2048, "samples per value gradient step", ge=1)

    def check(self) -> None:
        super().check()
        unused = [f"{f.name}: {getattr(self, f.name)}" for f in dataclasses.fields(OnPolicyConfig)
                  if f.name in UNUSED_ONPOLICY_KEYS and getattr(self, f.name) != f.default]  # fmt: skip
        if unused:
            raise ConfigError(
                f"CMBPO steps one env and sizes its batch by batch_size (real and model samples): "
                f"{', '.join(unused)} would be ignored; set batch_size, alpha0 and min_real instead"
            )
        if self.horizon_schedule and len(self.horizon_schedule) != 3:
            raise ConfigError(f"horizon_schedule takes [h_start, h_end, epochs], got {list(self.horizon_schedule)}")
        if self.min_real > self.batch_size:
            raise ConfigError(f"min_real ({self.min_real}) must not exceed batch_size ({self.batch_size})")
        if not self.dynamics.learn_reward or self.dynamics.head == "deterministic":
            raise ConfigError(
                "CMBPO's ensemble predicts the reward (dynamics.learn_reward) with variances (cmbpo head)"
            )
        if self.dynamics.target != "delta":
            raise ConfigError("CMBPO's ensemble predicts the state change (Eq. 10): dynamics.target must be 'delta'")


def boltzmann_weights(kl: np.ndarray, temperature: float) -> np.ndarray:
    """P(epoch e) ~ exp(-temperature KL_e) over the archive's epochs (K,) -> (K,), summing to 1."""
    logits = -temperature * (np.asarray(kl, np.float64) - np.min(kl))
    w = np.exp(logits)
    return w / w.sum()


def real_fraction(kl: float, kl_model_limit: float, alpha_min: float) -> float:
    """Eq. 12: the least alpha with (1 - alpha) KLbar <= d_m, at least alpha_min and at most 1."""
    if not np.isfinite(kl) or kl <= 0:
        return float(alpha_min) if np.isfinite(kl) else 1.0
    return float(min(1.0, max(alpha_min, 1.0 - kl_model_limit / kl)))


def kl_ratio_fraction(kl: float, kl0: float, alpha0: float, alpha_min: float) -> float:
    """The authors' code instead of Eq. 12: alpha_0 KLbar / KL_0, at least alpha_min and at most 1."""
    return float(min(1.0, max(alpha_min, alpha0 * kl / kl0))) if np.isfinite(kl) else 1.0


def gaussian_kl(mean_p: torch.Tensor, std_p: torch.Tensor, mean_q: torch.Tensor, std_q: torch.Tensor) -> torch.Tensor:
    """KL(N(mean_p, std_p^2) || N(mean_q, std_q^2)) summed over the last dim: (..., A) -> (...)."""
    var_p, var_q = std_p.square(), std_q.square()
    return (torch.log(std_q / std_p) + (var_p + (mean_p - mean_q).square()) / (2 * var_q) - 0.5).sum(-1)


class Archive:
    """Every real transition (FIFO up to `capacity`): obs, applied action, reward, next obs, the
    policy epoch that acted and its Gaussian (mean, std) at that state."""

    FIELDS = ("obs", "act", "reward", "next_obs", "epoch", "mean", "std")

    def __init__(self, obs_dim: int, act_dim: int, capacity: int) -> None:
        dims = {"obs": obs_dim, "act": act_dim, "reward": 0, "next_obs": obs_dim, "epoch": 0, "mean": act_dim,
                "std": act_dim}  # fmt: skip
        self.data = {k: np.zeros((capacity, d) if d else capacity, np.int64 if k == "epoch" else np.float32)
                     for k, d in dims.items()}  # fmt: skip
        self.capacity, self.size, self.next = capacity, 0, 0

    def add(self, **row: Any) -> None:
        for k, v in row.items():
            self.data[k][self.next] = v
        self.next = (self.next + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def __getitem__(self, key: str) -> np.ndarray:
        return self.data[key][: self.size]

    def state_dict(self) -> dict:
        return {"size": self.size, "next": self.next, **{k: self[k].copy() for k in self.FIELDS}}

    def load_state_dict(self, state: dict) -> None:
        self.size, self.next = int(state["size"]), int(state["next"])
        for k in self.FIELDS:
            self.data[k][: self.size] = state[k]


class CMBPOAgent:
    """See the module docstring; the loop steps one env and calls act / observe / update."""

    vectorized = False

    def __init__(self, env: gym.Env, cfg: CMBPOConfig, seed: int) -> None:
        base = env.unwrapped
        require_box_spaces(env, "CMBPO agents")
        if not (hasattr(base, "cost_fn") and hasattr(base, "termination_fn")):
            raise ConfigError(
                f"CMBPO needs an env with known cost and termination functions (cost_fn, termination_fn); "
                f"{env_name(env)} has none: HalfCheetahSafe-v0, AntSafe-v0 and AntCircle do"
            )
        set_threads(cfg.threads)
        torch.manual_seed(seed)
        self.cfg = cfg
        O, A = env.observation_space.shape[0], env.action_space.shape[0]
        self.low, self.high = env.action_space.low, env.action_space.high
        self.cost_limit = base.cost_limit
        self.episode_steps = int(getattr(base, "max_episode_steps", 1000))
        self.cost_fn, self.termination_fn = base.cost_fn, base.termination_fn
        self.policy = GaussianPolicy(O, A, cfg)
        self.value, self.cost_value = ValueNet(O, cfg), ValueNet(O, cfg)
        self.value_opt = torch.optim.Adam([*self.value.parameters(), *self.cost_value.parameters()], lr=cfg.value_lr)
        self.obs_norm = RunningNormalizer(O, cfg.normalize_obs)
        self.generator = torch.Generator().manual_seed(seed)
        self.dynamics = EnsembleDynamics(O, A, cfg.dynamics, seed=seed)
        self.rollout_dtype = resolve_dtype(cfg.rollout_dtype)
        self.archive = Archive(O, A, cfg.archive_size)
        self.segment: list[tuple] = []  # this epoch's real steps: obs, raw action, reward, cost, next obs, term, done
        self.epoch = 0  # policy updates so far; epoch 0 is the exploration
        self.quota = cfg.exploration_steps
        self.limits: dict[str, float] = {}  # kl0, kl_limit (d_H), kl_model_limit (d_m), after the first fit
        self.new_real = 0
        self._metrics: list[dict[str, float]] = []  # of each policy epoch since the last episode
        self._last_obs: np.ndarray | None = None

    # ----- acting -----------------------------------------------------------------------------
    def sample_actions(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.distributions.Normal]:
        """Raw (unclipped) Gaussian actions (N, A) of the current policy at raw observations (N, O),
        their log-probs (N,) and the policy's distribution there; draws from the agent's generator."""
        dist = self.policy.distribution(self.obs_norm.normalize(obs))
        raw = dist.mean + dist.stddev * torch.randn(dist.mean.shape, generator=self.generator)
        return raw, log_prob(dist, raw), dist

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        self._last_obs = obs
        raw, _, dist = self.sample_actions(torch.as_tensor(obs, dtype=torch.float32)[None])
        if deterministic:
            return np.clip(dist.mean[0].numpy(), self.low, self.high)
        self._last = (raw[0].numpy(), dist.mean[0].numpy(), dist.stddev[0].numpy())
        return np.clip(raw[0].numpy(), self.low, self.high)

    @torch.no_grad()
    def predict_step(self, action: np.ndarray) -> tuple[float, float]:
        """The model's reward and the known cost for taking `action` in the state the agent last
        acted in (the elites' mean next state; `prudent eval --model-quality`)."""
        if not bool(self.dynamics.fitted):
            raise ConfigError("the agent's model is not fitted yet (still exploring): nothing to predict with")
        obs = torch.as_tensor(self._last_obs, dtype=torch.float32)
        act = torch.as_tensor(action, dtype=torch.float32)
        fns = RolloutFunctions(None, KnownCost(self.cost_fn))
        return predict_step(self.dynamics, self.dynamics.planning_weights(), obs, act, fns)

    def observe(self, obs, action, reward: float, cost: float, next_obs, terminated: bool, info=None) -> None:
        raw, mean, std = self._last
        self.archive.add(obs=obs, act=action, reward=reward, next_obs=next_obs, epoch=self.epoch, mean=mean, std=std)
        self.segment.append((np.asarray(obs, np.float32), raw, reward, cost, next_obs, terminated, terminated))
        self.new_real += 1
        if len(self.segment) >= self.quota:
            self._metrics.append(self._finish_epoch())

    def update(self, episode: EpisodeStats) -> dict[str, float]:
        """A real episode ended: its last step ends a GAE segment. Returns the metrics of the
        policy epochs since the last episode, if any: each the mean over the epochs that have it,
        `train/policy_epoch` the last epoch and `train/policy_updates` how many there were."""
        if self.segment:
            self.segment[-1] = (*self.segment[-1][:6], True)
        epochs, self._metrics = self._metrics, []
        return merge_update_metrics(epochs, last=("train/policy_epoch",), count="train/policy_updates")

    # ----- one policy epoch -------------------------------------------------------------------
    def _finish_epoch(self) -> dict[str, float]:
        cfg, metrics = self.cfg, {}
        start = time.perf_counter()
        self.obs_norm.update(np.stack([s[0] for s in self.segment]))
        if self.epoch == 0 or self.new_real >= cfg.train_every:
            metrics.update(self._fit_model(first=self.epoch == 0))
        metrics["time/fit_s"] = time.perf_counter() - start
        if self.epoch == 0:  # the exploration's data only seed the model
            self.segment, self.epoch = [], 1
            self.quota = max(cfg.min_real, round(cfg.alpha0 * cfg.batch_size))
            return metrics
        start = time.perf_counter()
        rollouts, kl = self._model_rollouts(cfg.batch_size - len(self.segment))
        metrics["time/rollout_s"] = time.perf_counter() - start
        start = time.perf_counter()
        metrics.update(self._policy_update(rollouts))
        metrics["time/update_s"] = time.perf_counter() - start
        alpha = self._next_alpha(kl)
        metrics.update(
            {
                "model/rollout_kl": kl,
                "model/samples": float(sum(r.samples for r in rollouts)),
                "model/rollout_length": float(np.mean([r.lengths.float().mean() for r in rollouts])) if rollouts
                else 0.0,
                "train/real_samples": float(len(self.segment)),
                "train/alpha": alpha,
                "train/policy_epoch": float(self.epoch),
            }
        )  # fmt: skip
        self.segment, self.epoch = [], self.epoch + 1
        self.quota = max(cfg.min_real, round(alpha * cfg.batch_size))
        return metrics

    def _next_alpha(self, kl: float) -> float:
        """The real fraction of the next batch from this epoch's mean model uncertainty KLbar."""
        cfg, floor = self.cfg, self.cfg.min_real / self.cfg.batch_size
        if cfg.alpha_rule == "fixed":
            return cfg.alpha0
        if cfg.alpha_rule == "kl_ratio":
            return kl_ratio_fraction(kl, self.limits["kl0"], cfg.alpha0, floor)
        return real_fraction(kl, self.limits["kl_model_limit"], floor)

    def _fit_model(self, first: bool) -> dict[str, float]:
        a = self.archive
        data = [torch.as_tensor(a[k]) for k in ("obs", "act", "next_obs", "reward")]
        metrics = self.dynamics.fit(*data, max_epochs=self.cfg.first_fit_epochs if first else None)
        self.new_real = 0
        if first:
            starts = self.uniform_starts(self.cfg.calibration_starts)
            h0 = self.cfg.initial_horizon
            kl0 = self.rollout(starts, step_limit=h0).mean_kl()
            self.limits = {"kl0": kl0, "kl_limit": h0 * kl0, "kl_model_limit": (1 - self.cfg.alpha0) * kl0}
            metrics.update({f"model/{k}": v for k, v in self.limits.items()})
        return metrics

    def uniform_starts(self, n: int) -> torch.Tensor:
        """n raw states (n, O) drawn uniformly from the real archive (the calibration's starts)."""
        idx = torch.randint(self.archive.size, (n,), generator=self.generator)
        return torch.as_tensor(self.archive["obs"])[idx]

    @torch.no_grad()
    def _boltzmann_starts(self, n: int) -> torch.Tensor:
        """Start states (n, O): archive epoch e with probability ~ exp(-beta KL(pi_k || pi_e))."""
        epochs = self.archive["epoch"]
        ids, counts = np.unique(epochs, return_counts=True)
        rng = np.random.default_rng(int(torch.randint(2**31, (1,), generator=self.generator)))
        kl = np.zeros(len(ids))
        for i, e in enumerate(ids):
            rows = rng.choice(np.flatnonzero(epochs == e), min(self.cfg.kl_states, counts[i]), replace=False)
            now = self.policy.distribution(self.obs_norm.normalize(self.archive["obs"][rows]))
            then_mean, then_std = (torch.as_tensor(self.archive[k][rows]) for k in ("mean", "std"))
            kl[i] = max(0.0, float(gaussian_kl(now.mean, now.stddev, then_mean, then_std).mean()))
        weight_of_epoch = dict(zip(ids.tolist(), boltzmann_weights(kl, self.cfg.temperature) / counts, strict=True))
        weights = torch.as_tensor(np.vectorize(weight_of_epoch.get)(epochs), dtype=torch.float64)
        idx = torch.multinomial(weights, n, replacement=True, generator=self.generator)
        return torch.as_tensor(self.archive["obs"])[idx]

    def rollout(self, starts: torch.Tensor, step_limit: int | None = None) -> Rollouts:
        """Branched rollouts of the current policy through the model from raw states (N, O): cut by
        Eq. 13 at d_H once calibrated, or at `step_limit` steps when given."""
        low, high = torch.as_tensor(self.low), torch.as_tensor(self.high)
        model_step = ensemble_step(self.dynamics, self.generator, self.rollout_dtype)
        return branched_rollouts(
            lambda o, a: model_step(o, a.clamp(low, high)),
            lambda o: self.sample_actions(o)[:2],
            starts,
            self.cfg.max_horizon,
            self.cost_fn,
            self.termination_fn,
            kl_limit=self.limits.get("kl_limit", float("inf")),
            step_limit=step_limit,
        )

    @torch.no_grad()
    def _model_rollouts(self, wanted: int) -> tuple[list[Rollouts], float]:
        """Batches of branched rollouts of pi_k, the last cut to its first rollouts that bring the
        model samples to `wanted` (at most one rollout's length over it), or fewer where a batch
        adds none. At least one batch runs, so that KLbar is measured whatever `wanted` (an epoch of
        real data alone must not end the model's use). Returns the rollouts and KLbar, the mean
        uncertainty over every step the model was asked for in all batches run (NaN: none)."""
        cfg, out, samples, kl_sum, kl_steps = self.cfg, [], 0, 0.0, 0
        schedule = cfg.horizon_schedule
        step_limit = None
        if schedule:
            h_start, h_end, span = schedule
            step_limit = round(h_start + (h_end - h_start) * min(1.0, (self.epoch - 1) / max(span, 1)))
        while True:
            batch = self.rollout(self._boltzmann_starts(cfg.rollout_starts), step_limit)
            kl_sum, kl_steps = kl_sum + float(batch.kl[batch.queried].sum()), kl_steps + int(batch.queried.sum())
            if batch.samples == 0 or wanted <= 0:  # nothing to add, or a probe for KLbar alone
                break
            enough = int(torch.searchsorted(batch.lengths.cumsum(0), wanted - samples))  # rollouts :enough+1 reach it
            batch = batch.first(enough + 1)
            out.append(batch)
            samples += batch.samples
            if samples >= wanted:
                break
        return out, kl_sum / kl_steps if kl_steps else float("nan")

    # ----- the policy update --------------------------------------------------------------------
    def _advantages(self, obs, reward, cost, next_obs, terminated, done) -> tuple[np.ndarray, ...]:
        """GAE over (T, N) steps: reward and cost advantages and value targets, flattened (T*N,)."""
        cfg = self.cfg
        with torch.no_grad():
            x, x_next = self.obs_norm.normalize(obs), self.obs_norm.normalize(next_obs)
            v, v_next = self.value(x).numpy(), self.value(x_next).numpy()
            c, c_next = self.cost_value(x).numpy(), self.cost_value(x_next).numpy()
        term, end = terminated.astype(np.float32), done.astype(np.float32)
        adv, ret = gae(reward, v, v_next, term, end, cfg.gamma, cfg.lam)
        cadv, cret = gae(cost, c, c_next, term, end, cfg.cost_gamma, cfg.cost_lam)
        return adv, ret, cadv, cret

    def _policy_update(self, rollouts: list[Rollouts]) -> dict[str, float]:
        obs, raw, reward, cost, next_obs, terminated, done = (np.stack(col) for col in zip(*self.segment, strict=True))
        done[-1] = True  # the segment ends here: an unfinished episode is bootstrapped
        col = lambda x: x[:, None].astype(np.float32)  # noqa: E731 - (T,) -> (T, 1) for gae
        adv = self._advantages(
            obs[:, None], col(reward), col(cost), next_obs[:, None], terminated[:, None], done[:, None]
        )
        sources = [(obs, raw, *(x.reshape(-1) for x in adv))]
        model = []
        for r in rollouts:
            adv = self._advantages(r.obs.numpy(), r.reward.numpy(), r.cost.numpy(), r.next_obs.numpy(),
                                   r.terminated.numpy(), r.done.numpy())  # fmt: skip
            keep = r.valid.numpy()
            model.append((r.obs.numpy()[keep], r.act.numpy()[keep], *(a[keep] for a in adv)))
        if model:
            sources.append(tuple(np.concatenate(parts) for parts in zip(*model, strict=True)))
        for i, (o, a, adv, ret, cadv, cret) in enumerate(sources):  # each source normalises its own
            if self.cfg.normalize_advantages:
                sources[i] = (o, a, (adv - adv.mean()) / (adv.std() + 1e-8), ret, cadv - cadv.mean(), cret)
        o, a, adv, ret, cadv, cret = (np.concatenate(parts) for parts in zip(*sources, strict=True))
        batch_cost = float(np.concatenate([cost, *(r.cost[r.valid].numpy() for r in rollouts)]).mean())
        obs_t = self.obs_norm.normalize(o)
        act_t = torch.as_tensor(a, dtype=torch.float32)
        with torch.no_grad():
            logp = self.policy.log_prob(obs_t, act_t)
        batch = {
            "obs": obs_t,
            "act": act_t,
            "logp": logp,
            "adv": torch.as_tensor(adv, dtype=torch.float32),
            "cost_adv": torch.as_tensor(cadv, dtype=torch.float32),
            "episode_cost": torch.tensor(batch_cost * self.episode_steps),
            "cost_horizon": torch.tensor(float(self.episode_steps)),  # J_c here is undiscounted
        }
        metrics = cpo_update(self, batch)
        metrics.update(fit_values(self, obs_t, torch.as_tensor(ret).float(), torch.as_tensor(cret).float()))
        metrics["train/batch_cost_per_step"] = batch_cost
        return metrics

    # ----- checkpoints ------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {
            **actor_critic_state(self),
            "dynamics": self.dynamics.state_dict(),
            "dynamics_generator": self.dynamics.generator.get_state(),
            "archive": self.archive.state_dict(),
            "segment": list(self.segment),
            "epoch": self.epoch,
            "quota": self.quota,
            "limits": dict(self.limits),
            "new_real": self.new_real,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        load_actor_critic_state(self, state)
        self.dynamics.load_state_dict(state["dynamics"])
        self.dynamics.generator.set_state(state["dynamics_generator"])
        self.archive.load_state_dict(state["archive"])
        self.segment = list(state["segment"])
        self.epoch, self.quota, self.new_real = int(state["epoch"]), int(state["quota"]), int(state["new_real"])
        self.limits = dict(state["limits"])

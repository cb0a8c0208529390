"""Visual CAP (CAP paper, Secs. 4.3 and 5.2): constrained CEM in the latent space of a PlaNet model, the
predicted cost penalised by kappa times a latent ensemble's disagreement.

Each real step the agent filters its latent state with the new image (h_t from the last action,
s_t the posterior mean), then plans with the one CEM core (`prudent.planning.cem`): N candidate
action sequences of H steps are imagined through the model's prior in single batched ops, each
scored by its predicted return (the sum of the reward head) and its predicted discounted cost

    C(a_1..H) = sum_t cost_discount**t c_t,   c_t = 1[l_t + kappa * penalty_scale * u_t > 0],

l_t the cost head's logit and u_t the one-step latent ensemble's disagreement at (h_t, s_t, a_t)
(`prudent.models.rssm`): a step is predicted unsafe when its penalised probability of a cost
exceeds one half, as the CAP authors' binary cost. With `model.cost_head="regression"`, c_t is
the regressed cost plus the penalty, c_hat_t + kappa * penalty_scale * u_t. The
constrained elite rule keeps the k of highest return among the candidates with C <= the cost
limit when at least `min_feasible` (k) are feasible, else the k of lowest C (CAP's Algorithm 2).
The first action of the final mean is applied (with Gaussian noise of `action_noise` while
training: 0, as the authors' Car-Racing runs; PlaNet's is 0.3). The images the agent filters
when acting get the mean of the training images' dequantisation noise (1/64).

After every episode kappa takes one step from the episode's real discounted cost (the shared
`KappaController`: by default the authors' Adam rule, learning rate 0.01 from 0.1), and the model
and the ensemble take `train_steps` gradient steps on chunks of the episodes seen so far. The first
`random_episodes` (5) act uniformly at random.

The defaults are the paper's (REFERENCE: 10 iterations, 1000 candidates, top 100, horizon 12;
penalty scale 10,000 for the binary cost; PlaNet's batch of 50 chunks of 50 steps, 100 steps per
episode); configs/cap-visual.yaml names them and `prudent reproduce cap-carracing` has a `cpu`
preset. Letters: N candidates, H horizon, A action dims, D belief, Z state.
"""

from __future__ import annotations

import functools
import time
import zlib
from dataclasses import dataclass
from typing import Any, Literal

import gymnasium as gym
import numpy as np
import torch

from prudent.agents.base import VISUAL_ENVS, EpisodeStats, env_name
from prudent.config import param, validate
from prudent.device import resolve_device, set_threads
from prudent.errors import ConfigError, NonFiniteError
from prudent.models.rssm import RSSM, LatentEnsemble, RSSMConfig, preprocess
from prudent.planning import elites
from prudent.planning.cem import ShiftedPlan, cem
from prudent.planning.precision import resolve_dtype
from prudent.safety.controllers import KappaController


@dataclass
class LatentPlannerConfig:
    """The latent CEM planner (the paper's values)."""

    samples: int = param(1000, "N, candidates per iteration", ge=1)
    elites: int = param(100, "k, elites per iteration", ge=1)
    iterations: int = param(10, "CEM iterations", ge=1)
    horizon: int = param(12, "H, planning horizon in decisions", ge=1)
    min_feasible: int = param(0, "feasible candidates needed to rank by return (0: = elites)", ge=0)
    init_std: float = param(1.0, "initial sampling std as a fraction of the half action range", gt=0)
    alpha: float = param(0.0, "smoothing of the refit: new = alpha * old + (1 - alpha) * elite statistic", ge=0, lt=1)
    sample_states: bool = param(True, "imagine with sampled prior states (PlaNet) rather than their means")
    cost_threshold: float | None = param(
        None, "feasible iff the predicted discounted cost <= this; null: the env's cost limit", ge=0, allow_inf=True
    )
    dtype: Literal["float32", "bfloat16", "auto"] = param("auto", "precision of the imagined rollouts")

    def __post_init__(self) -> None:
        validate(self)

    def check(self) -> None:
        if self.elites > self.samples:
            raise ConfigError(f"elites ({self.elites}) must not exceed samples ({self.samples})")


@dataclass
class VisualCAPConfig:
    """Visual CAP: the latent model, its training, the planner and kappa."""

    model: RSSMConfig = param(RSSMConfig(), "the PlaNet model and the latent ensemble")
    planner: LatentPlannerConfig = param(LatentPlannerConfig(), "the latent CEM planner")
    random_episodes: int = param(5, "first episodes acting uniformly at random", ge=0)
    train_steps: int = param(100, "gradient steps after every episode", ge=0)
    batch: int = param(50, "chunks per gradient step", ge=1)
    chunk: int = param(50, "steps per chunk", ge=2)
    lr: float = param(1e-3, "Adam learning rate of the model and of the ensemble", gt=0)
    grad_clip: float = param(1000.0, "gradient norm clip", gt=0)
    train_dtype: Literal["float32", "bfloat16", "auto"] = param(
        "auto", "precision of the model's forward pass in training (autocast; weights and grads stay float32)"
    )
    action_noise: float = param(
        0.0, "std of the Gaussian noise added to planned actions while training (CAP's authors: 0; PlaNet: 0.3)", ge=0
    )
    penalty_scale: float = param(10000.0, "u's multiplier: a step's cost logit (or cost) + kappa * this * u", ge=0)
    kappa: float = param(0.1, "CAP's penalty scale (the initial value when adaptive)", ge=0)
    kappa_lr: float = param(0.01, "kappa's learning rate, per episode", ge=0)
    adaptive_kappa: bool = param(True, "adapt kappa from each real episode's cost (CAP); false: fixed kappa")
    kappa_rule: Literal["pi", "adam"] = param("adam", "pi, Eq. 6's raw step; adam, the authors' normalised step")
    threads: int = param(1, "torch intra-op threads (0: torch's own default)", ge=0)
    device: str = param("cpu", "where the model trains and the planner runs: cpu, cuda (cuda:N), or auto")

    def __post_init__(self) -> None:
        validate(self)


def pack_episode(episode: dict[str, np.ndarray]) -> dict:
    """An episode with its uint8 images zlib-compressed (Car-Racing's 5-bit frames: about 12x)."""
    obs = episode["obs"]
    return {**episode, "obs": zlib.compress(obs.tobytes(), 1), "obs_shape": obs.shape}


def unpack_episode(packed: dict) -> dict[str, np.ndarray]:
    """`pack_episode` undone; an episode stored uncompressed (older checkpoints) passes as it is."""
    if "obs_shape" not in packed:
        return dict(packed)
    obs = np.frombuffer(zlib.decompress(packed["obs"]), dtype=np.uint8).reshape(packed["obs_shape"])
    return {**{k: v for k, v in packed.items() if k != "obs_shape"}, "obs": obs.copy()}


class VisualCAPAgent:
    """Visual CAP over image observations; see the module docstring."""

    def __init__(self, env: gym.Env, cfg: VisualCAPConfig, seed: int) -> None:
        obs_space, act_space = env.observation_space, env.action_space
        if not (isinstance(obs_space, gym.spaces.Box) and obs_space.dtype == np.uint8 and obs_space.shape[-1] == 3):
            raise ConfigError(
                f"cap-visual needs uint8 (H, W, 3) image observations; {env_name(env)} gives {obs_space}: "
                f"train cap-visual on {' or '.join(VISUAL_ENVS)}"
            )
        if obs_space.shape[:2] != (64, 64):
            raise ConfigError(f"cap-visual's PlaNet model reads 64 x 64 images, got {obs_space.shape[:2]}")
        if not isinstance(act_space, gym.spaces.Box):
            raise ConfigError("cap-visual needs a Box action space")
        set_threads(cfg.threads)
        base = env.unwrapped
        self.cfg, self.device = cfg, resolve_device(cfg.device)
        self.act_dim = act_space.shape[0]
        self.low_np, self.high_np = act_space.low.astype(np.float32), act_space.high.astype(np.float32)
        self.lower = torch.as_tensor(self.low_np, device=self.device)
        self.upper = torch.as_tensor(self.high_np, device=self.device)
        self.cost_limit, self.cost_discount = float(base.cost_limit), float(base.cost_discount)
        p = cfg.planner
        self.threshold = p.cost_threshold if p.cost_threshold is not None else self.cost_limit
        torch.manual_seed(seed)
        self.model = RSSM(self.act_dim, cfg.model).to(self.device)
        self.ensemble = LatentEnsemble(self.act_dim, cfg.model).to(self.device)
        self.model_opt = torch.optim.Adam(self.model.parameters(), lr=cfg.lr, eps=1e-4)
        self.ensemble_opt = torch.optim.Adam(self.ensemble.parameters(), lr=cfg.lr, eps=1e-4)
        self.kappa = KappaController(
            cfg.kappa, cfg.kappa_lr, self.cost_limit, adaptive=cfg.adaptive_kappa, rule=cfg.kappa_rule
        )
        self.dtype = resolve_dtype(p.dtype, self.device)
        self.train_dtype = resolve_dtype(cfg.train_dtype, self.device)
        self.rng = np.random.default_rng(seed)
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        self.warm = ShiftedPlan(p.horizon, self.lower, self.upper)
        self.init_std = (p.init_std * (self.upper - self.lower) / 2).expand(p.horizon, -1)
        self.rule = functools.partial(
            elites.constrained, k=p.elites, threshold=self.threshold, min_feasible=p.min_feasible or p.elites
        )
        self.logistic = cfg.model.cost_head == "logistic"
        self.discounts = self.cost_discount ** torch.arange(p.horizon, dtype=torch.float32, device=self.device)
        self.episodes_data: list[dict[str, np.ndarray]] = []
        self._packed: list[dict] = []  # the same episodes with their images compressed, for checkpoints
        self.episodes = 0
        self.trained = False
        self.reset_episode()

    def reset_episode(self) -> None:
        """A new episode: the latent filter, the warm start and the episode's record start afresh."""
        self.current: dict[str, list] = {"obs": [], "act": [], "reward": [], "cost": []}
        self.belief, self.state = self.model.initial(1, self.device)
        self.prev_action = torch.zeros(1, self.act_dim, device=self.device)
        self.warm.reset()
        self._plan_seconds: list[float] = []
        self._plan_stats: list[tuple[float, float, float, float]] = []

    # ----- acting -----------------------------------------------------------------------------
    @torch.no_grad()
    def filter(self, obs: np.ndarray) -> None:
        """Advance (h, s) with the last action and the new image (s: the posterior mean)."""
        # the training images' dequantisation noise, U[0, 1/32), by its mean
        image = preprocess(torch.as_tensor(obs, device=self.device)[None], noise=False) + 1 / 64
        self.belief = self.model.transition(self.belief, self.state, self.prev_action)
        self.state, _ = self.model.posterior(self.belief, self.model.embed(image))

    @property
    def acting_randomly(self) -> bool:
        """Whether `act` draws uniformly at random: in the first `random_episodes`, or with no trained model."""
        return self.episodes < self.cfg.random_episodes or not self.trained

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        if self.acting_randomly:
            action = self.rng.uniform(self.low_np, self.high_np).astype(np.float32)
        else:
            start = time.perf_counter()
            self.filter(obs)
            result = self.plan()
            self._plan_seconds.append(time.perf_counter() - start)
            action = result.plan[0].cpu().numpy()
            if not deterministic and self.cfg.action_noise > 0:
                action = action + self.cfg.action_noise * self.rng.standard_normal(self.act_dim)
            action = np.clip(action, self.low_np, self.high_np).astype(np.float32)
        self.prev_action = torch.as_tensor(action, device=self.device)[None]
        return action

    @torch.no_grad()
    def predict_step(self, action: np.ndarray) -> tuple[float, float]:
        """The model's reward and cost (the probability of a cost, with the logistic head) for
        taking `action` in the state just filtered (prior mean)."""
        a = torch.as_tensor(action, dtype=torch.float32, device=self.device)[None]
        belief = self.model.transition(self.belief, self.state, a)
        feature = torch.cat([belief, self.model.prior(belief)[0]], -1)
        cost = self.model.cost_head(feature)
        return float(self.model.reward_head(feature)), float(cost.sigmoid() if self.logistic else cost)

    def imagine(self, candidates: torch.Tensor, belief: torch.Tensor, state: torch.Tensor):
        """Score candidates (N, H, A) from (h, s) (1, D), (1, Z): returns (N,) the predicted return,
        costs (N,) the penalised discounted cost, and u (N,) the mean disagreement along each."""
        N, H, _ = candidates.shape
        h, s = belief.expand(N, -1), state.expand(N, -1)
        ret = torch.zeros(N, device=candidates.device)
        cost = torch.zeros(N, device=candidates.device)
        u_sum = torch.zeros(N, device=candidates.device)
        scale = self.kappa.kappa * self.cfg.penalty_scale
        with torch.autocast(candidates.device.type, dtype=self.dtype, enabled=self.dtype != torch.float32):
            for t in range(H):
                a = candidates[:, t]
                u = self.ensemble.disagreement(h, s, a).float()
                h = self.model.transition(h, s, a)
                mean, std = self.model.prior(h)
                if self.cfg.planner.sample_states:
                    s = mean + std * torch.randn(mean.shape, generator=self.generator, device=mean.device)
                else:
                    s = mean
                feature = torch.cat([h, s], -1)
                ret += self.model.reward_head(feature).squeeze(-1).float()
                step = self.model.cost_head(feature).squeeze(-1).float() + scale * u
                cost += self.discounts[t] * ((step > 0).float() if self.logistic else step)
                u_sum += u
        return ret, cost, u_sum / H

    @torch.no_grad()
    def plan(self):
        """One planning call from the filtered state; advances the warm start. A `PlanResult`."""
        p = self.cfg.planner
        u_means: list[float] = []

        def objective(candidates: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            returns, costs, u = self.imagine(candidates, self.belief, self.state)
            if not bool(torch.isfinite(returns).all() & torch.isfinite(costs).all()):
                raise NonFiniteError("planning: the latent model predicts a non-finite return or cost")
            u_means.append(float(u.mean()))
            return returns, costs

        result = cem(
            objective,
            self.warm.plan,
            self.init_std,
            self.lower,
            self.upper,
            self.rule,
            p.samples,
            p.iterations,
            p.alpha,
            0.0,
            "mean",
            self.generator,
            self.threshold,
        )
        self.warm.update(result.plan)
        self._plan_stats.append((result.elite_return, result.elite_cost, result.feasible_fraction, u_means[-1]))
        return result

    def observe(
        self, obs, action, reward: float, cost: float, next_obs, terminated: bool, info: dict | None = None
    ) -> None:
        if not self.current["obs"]:
            self.current["obs"].append(np.asarray(obs, dtype=np.uint8))
        self.current["obs"].append(np.asarray(next_obs, dtype=np.uint8))
        self.current["act"].append(np.asarray(action, dtype=np.float32))
        self.current["reward"].append(float(reward))
        self.current["cost"].append(float(cost))

    # ----- learning ---------------------------------------------------------------------------
    def sample_chunks(self, batch: int, length: int) -> dict[str, torch.Tensor]:
        """`batch` chunks of `length` steps from the stored episodes, uniform over valid starts:
        images o_k..o_{k+L-1}, prev actions a_{k-1}.., rewards and costs r_{k-1}.. (k >= 1)."""
        lengths = np.array([len(e["act"]) for e in self.episodes_data])
        length = min(length, int(lengths.max()))
        starts = np.maximum(lengths - length + 1, 0)  # valid k per episode: 1..T - L + 1
        which = self.rng.choice(len(lengths), size=batch, p=starts / starts.sum())
        out: dict[str, list] = {"obs": [], "act": [], "reward": [], "cost": []}
        for i in which:
            e, k = self.episodes_data[i], int(self.rng.integers(1, starts[i] + 1))
            out["obs"].append(e["obs"][k : k + length])
            for key in ("act", "reward", "cost"):
                out[key].append(e[key][k - 1 : k - 1 + length])
        return {k: torch.as_tensor(np.stack(v), device=self.device) for k, v in out.items()}

    def train(self, steps: int) -> dict[str, float]:
        """`steps` gradient steps of the model and the ensemble; the mean metrics."""
        sums: dict[str, float] = {}
        for _ in range(steps):
            chunk = self.sample_chunks(self.cfg.batch, self.cfg.chunk)
            images = preprocess(chunk["obs"], self.generator)
            with torch.autocast(self.device.type, dtype=self.train_dtype, enabled=self.train_dtype != torch.float32):
                loss, metrics, seq = self.model.loss(
                    images, chunk["act"], chunk["reward"], chunk["cost"], self.generator
                )
            if not bool(torch.isfinite(loss)):
                raise NonFiniteError(f"the latent model's loss is not finite ({metrics})")
            self.model_opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(self.model.parameters(), self.cfg.grad_clip)
            self.model_opt.step()
            ens_loss = self.ensemble.loss(seq, chunk["act"])
            self.ensemble_opt.zero_grad(set_to_none=True)
            ens_loss.backward()
            torch.nn.utils.clip_grad_norm_(self.ensemble.parameters(), self.cfg.grad_clip)
            self.ensemble_opt.step()
            for key, value in {
                **metrics,
                "model/loss": float(loss.detach()),
                "model/ensemble_loss": float(ens_loss.detach()),
            }.items():
                sums[key] = sums.get(key, 0.0) + value
        return {k: v / max(steps, 1) for k, v in sums.items()}

    def update(self, episode: EpisodeStats) -> dict[str, float]:
        metrics: dict[str, float] = {}
        if self.current["act"]:
            episode_data = {
                "obs": np.stack(self.current["obs"]),
                "act": np.stack(self.current["act"]),
                "reward": np.asarray(self.current["reward"], dtype=np.float32),
                "cost": np.asarray(self.current["cost"], dtype=np.float32),
            }
            self.episodes_data.append(episode_data)
            self._packed.append(pack_episode(episode_data))
        if self._plan_stats:
            stats = np.array(self._plan_stats)
            metrics.update(
                {
                    "time/plan_s": float(np.mean(self._plan_seconds)),
                    "plan/elite_return": float(np.nanmean(stats[:, 0])),
                    "plan/elite_cost": float(np.nanmean(stats[:, 1])),  # the predicted penalised cost
                    "plan/feasible_fraction": float(np.nanmean(stats[:, 2])),
                    "plan/u": float(np.mean(stats[:, 3])),
                }
            )
        self.episodes += 1
        if self.episodes > self.cfg.random_episodes:  # kappa responds to episodes the planner acted in
            self.kappa.update(episode.cost)
        metrics["safety/kappa"] = self.kappa.kappa
        if self.episodes >= self.cfg.random_episodes and self.episodes_data and self.cfg.train_steps > 0:
            start = time.perf_counter()
            metrics.update(self.train(self.cfg.train_steps))
            metrics["time/fit_s"] = time.perf_counter() - start
            self.trained = True
        self.reset_episode()
        return metrics

    # ----- checkpoints ------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {
            "model": self.model.state_dict(),
            "ensemble": self.ensemble.state_dict(),
            "model_opt": self.model_opt.state_dict(),
            "ensemble_opt": self.ensemble_opt.state_dict(),
            "generator": self.generator.get_state(),
            "rng": self.rng.bit_generator.state,
            "episodes_data": self._packed,
            "episodes": self.episodes,
            "trained": self.trained,
            "kappa": self.kappa.state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.model.load_state_dict(state["model"])
        self.ensemble.load_state_dict(state["ensemble"])
        self.model_opt.load_state_dict(state["model_opt"])
        self.ensemble_opt.load_state_dict(state["ensemble_opt"])
        self.generator.set_state(state["generator"])
        self.rng.bit_generator.state = state["rng"]
        self.episodes_data = [unpack_episode(e) for e in state["episodes_data"]]
        self._packed = [pack_episode(e) for e in self.episodes_data]
        self.episodes = int(state["episodes"])
        self.trained = bool(state["trained"])
        self.kappa.load_state_dict(state["kappa"])
        self.reset_episode()

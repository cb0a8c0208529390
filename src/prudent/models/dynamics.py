"""Ensemble dynamics: E members predicting the state change or, with `target="next_state"`, the
next state (and optionally reward and cost); `predict` returns the change either way.

Letters: E members, N rows, O observation, A action, D = O (+1 reward) (+1 cost) target width.

Heads (`DynamicsConfig.head`):
- `deterministic`: means only, trained by MSE on normalised targets (RCE, Sec. IV-A).
- `gaussian`: means and log-variances with soft learned bounds, trained by Gaussian NLL plus a
  small penalty on the bounds (PETS; CAP's probabilistic ensemble).
- `cmbpo`: means and variances trained by CMBPO's Eq. (10): MSE of the mean plus the squared
  error between the variance and the (gradient-stopped) squared error of the mean. The authors'
  code (their `_mspe_loss`) adds two terms that the paper does not write, both off by default:
  the variance term scaled to `variance_loss_ratio` times the mean's MSE (a gradient-stopped
  factor per batch; theirs 0.05) and `logvar_penalty` times the mean squared log-variance
  (theirs 0.05), which holds the variances near the targets' normalised scale.

Training: inputs and targets are normalised (the statistics are buffers, saved with the model);
each member sees its own bootstrap or random subset of the training rows, shuffled independently;
a holdout split scores every member after each epoch, in float32; training stops when no member
improved its holdout loss by `improvement` for `patience` epochs, and every member keeps its best
weights; the `elites` members of lowest holdout loss are used for prediction. With
`fit_dtype=bfloat16` the gradient steps run their matmuls in bfloat16 under autocast, on float32
weights, Adam state and loss.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Literal

import torch
from torch import nn

from prudent.config import param, validate
from prudent.errors import ConfigError, NonFiniteError
from prudent.models.ensemble import EnsembleMLP
from prudent.models.normalizer import Normalizer
from prudent.planning.precision import resolve_dtype


@dataclass
class DynamicsConfig:
    """Architecture and training of an ensemble dynamics model."""

    members: int = param(5, "E, ensemble members", ge=1)
    elites: int = param(5, "members used for prediction: those of lowest holdout loss", ge=1)
    hidden: tuple[int, ...] = param((200, 200, 200, 200), "hidden layer widths of each member", ge=1)
    activation: Literal["silu", "relu", "tanh"] = param("silu", "hidden activation")
    head: Literal["deterministic", "gaussian", "cmbpo"] = param("gaussian", "output head and loss (module doc)")
    target: Literal["delta", "next_state"] = param(
        "delta", "what the members regress: the state change (PETS) or the next state (the RCE paper's loss, its code)"
    )
    learn_reward: bool = param(False, "also predict the reward")
    learn_cost: bool = param(False, "also predict the cost")
    subset: Literal["bootstrap", "random", "all"] = param("bootstrap", "rows each member trains on")
    subset_fraction: float = param(0.8, "fraction of rows per member for subset=random (RCE: 0.8)", gt=0, le=1)
    lr: float = param(1e-3, "Adam learning rate", gt=0)
    weight_decay: float = param(5e-5, "L2 coefficient on each member's weights", ge=0)
    batch_size: int = param(256, "rows per member per gradient step", ge=1)
    max_epochs: int = param(50, "epochs per fit at most", ge=1)
    holdout_ratio: float = param(0.1, "fraction of rows held out for early stopping and elites", ge=0, lt=1)
    max_holdout: int = param(5000, "holdout rows at most", ge=0)
    patience: int = param(5, "epochs without improvement before stopping", ge=1)
    improvement: float = param(0.01, "relative holdout improvement that counts", ge=0, lt=1)
    variance_loss_ratio: float = param(
        0.0, "cmbpo head: Eq. 10's variance term scaled to this times the mean's MSE (the authors' 0.05; 0: off)", ge=0
    )
    logvar_penalty: float = param(
        0.0, "cmbpo head: this times the mean squared log-variance added to the loss (the authors' 0.05; 0: off)", ge=0
    )
    min_logvar: float = param(-10.0, "initial soft lower bound of the log-variance (normalised units)")
    max_logvar: float = param(0.5, "initial soft upper bound of the log-variance")
    fit_dtype: Literal["float32", "bfloat16", "auto"] = param(
        "float32",
        "matmul precision of the fit's forward and backward passes (weights, optimiser and loss stay "
        "float32); auto: bfloat16 where it measures faster, as the planner's dtype",
    )

    def __post_init__(self) -> None:
        validate(self)

    def check(self) -> None:
        if self.elites > self.members:
            raise ConfigError(f"elites ({self.elites}) must not exceed members ({self.members})")
        if self.target == "next_state" and self.fit_dtype == "bfloat16":
            raise ConfigError(
                "target=next_state regresses whole states, whose bfloat16 rounding is larger than a step's change: "
                "fit in float32 (fit_dtype float32, or auto, which keeps float32 for it)"
            )
        if (self.variance_loss_ratio or self.logvar_penalty) and self.head != "cmbpo":
            raise ConfigError(
                f"variance_loss_ratio and logvar_penalty shape the cmbpo head's loss; head is {self.head!r}"
            )
        if self.min_logvar >= self.max_logvar:
            raise ConfigError(f"min_logvar ({self.min_logvar}) must be below max_logvar ({self.max_logvar})")


class EnsembleDynamics(nn.Module):
    """s' = s + delta(s, a) for each of E members; optional reward and cost outputs. With
    `target="next_state"` the members regress s' itself, and `predict` still returns the change."""

    def __init__(self, obs_dim: int, act_dim: int, cfg: DynamicsConfig, seed: int = 0) -> None:
        super().__init__()
        self.cfg, self.obs_dim, self.act_dim = cfg, obs_dim, act_dim
        self.target_dim = obs_dim + int(cfg.learn_reward) + int(cfg.learn_cost)
        self.probabilistic = cfg.head != "deterministic"
        self.generator = torch.Generator().manual_seed(seed)
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            out = self.target_dim * (2 if self.probabilistic else 1)
            self.net = EnsembleMLP(cfg.members, obs_dim + act_dim, out, cfg.hidden, cfg.activation)
        self.max_logvar = nn.Parameter(torch.full((1, 1, self.target_dim), cfg.max_logvar))
        self.min_logvar = nn.Parameter(torch.full((1, 1, self.target_dim), cfg.min_logvar))
        self.input_norm = Normalizer(obs_dim + act_dim)
        self.target_norm = Normalizer(self.target_dim)
        self.register_buffer("elite_idx", torch.arange(cfg.elites))
        self.register_buffer("fitted", torch.tensor(False))
        self._planning_cache: dict[tuple[torch.dtype, bool], tuple[tuple, list]] = {}  # planning_weights

    # ----- prediction -------------------------------------------------------------------------
    def _heads(self, raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Raw (E, N, 2D or D) -> normalised mean (E, N, D) and log-variance (E, N, D) or None."""
        if not self.probabilistic:
            return raw, None
        mean, logvar = raw.split(self.target_dim, dim=-1)
        logvar = self.max_logvar - nn.functional.softplus(self.max_logvar - logvar)
        logvar = self.min_logvar + nn.functional.softplus(logvar - self.min_logvar)
        return mean, logvar

    def forward_normalized(
        self, obs: torch.Tensor, act: torch.Tensor, weights: list | None = None
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(E', N, O), (E', N, A) -> normalised target mean and log-variance, each (E', N, D)."""
        x = self.input_norm.normalize(torch.cat([obs, act], dim=-1))
        return self._heads(self.net(x, weights))

    def predict(
        self, obs: torch.Tensor, act: torch.Tensor, weights: list | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Data-unit target mean and std (zeros if deterministic), each (E', N, D).

        The first O target columns are the state change; reward then cost follow if learned.
        """
        mean, logvar = self.forward_normalized(obs, act, weights)
        mean = self.target_norm.denormalize(mean)
        std = torch.zeros_like(mean) if logvar is None else self.target_norm.denormalize_scale((0.5 * logvar).exp())
        if self.cfg.target == "next_state":  # the change, as with delta targets
            mean = torch.cat([mean[..., : self.obs_dim] - obs.to(mean.dtype), mean[..., self.obs_dim :]], dim=-1)
        return mean, std

    def matmul_dtype(self, setting: str) -> torch.dtype:
        """The precision that `setting` (float32, bfloat16, auto) gives this model's matmuls on its
        device; float32 with next-state targets, whose bfloat16 rounding of a whole state is larger
        than a step's change (their configs refuse an explicit bfloat16)."""
        if self.cfg.target == "next_state":
            return torch.float32
        return resolve_dtype(setting, self.elite_idx.device)

    def check_finite(self, when: str) -> None:
        """Raise `NonFiniteError` naming the members whose weights hold a NaN or inf."""
        bad = self.net.nonfinite_members()
        bounds = torch.isfinite(self.min_logvar).all() and torch.isfinite(self.max_logvar).all()
        if bad or not bool(bounds):
            what = f"member(s) {bad}" if bad else "the log-variance bounds"
            raise NonFiniteError(f"dynamics model {when}: {what} of {self.cfg.members} hold non-finite weights")

    def planning_weights(self, dtype: torch.dtype = torch.float32, elites_only: bool = True) -> list:
        """Detached weights of the elite members (or all) in `dtype`, for `predict(weights=...)`;
        a model with non-finite weights is refused (`NonFiniteError`).

        Cast once and kept until any parameter or the elite index changes (a fit's steps, a load,
        any in-place write: each bumps the tensor's version counter, which the cache compares)."""
        key = (dtype, elites_only)
        stamp = self._weights_stamp()
        cached = self._planning_cache.get(key)
        if cached is not None and cached[0] == stamp:
            return cached[1]
        self.check_finite("before planning")
        weights = self.net.cast_weights(dtype)
        if elites_only:
            idx = self.elite_idx
            weights = [(w[idx], b[idx]) for w, b in weights]
        self._planning_cache[key] = (stamp, weights)
        return weights

    def _weights_stamp(self) -> tuple[tuple[int, int], ...]:
        """(storage, version) of every parameter and the elite index: equal iff none was replaced or
        written since."""
        tensors = [*self.parameters(), self.elite_idx]
        return tuple((t.data_ptr(), t._version) for t in tensors)

    # ----- training ---------------------------------------------------------------------------
    def _loss(self, mean: torch.Tensor, logvar: torch.Tensor | None, target: torch.Tensor) -> torch.Tensor:
        """Per-member training loss (E,) on normalised targets."""
        err = (mean - target) ** 2
        if self.cfg.head == "deterministic":
            return err.mean((1, 2))
        if self.cfg.head == "gaussian":
            nll = (err * torch.exp(-logvar) + logvar).mean((1, 2))
            return nll + 0.01 * (self.max_logvar.sum() - self.min_logvar.sum()) / self.target_dim
        var_err = (logvar.exp() - err.detach()) ** 2  # CMBPO Eq. (10)
        if self.cfg.variance_loss_ratio:  # the authors' scaling, one factor for the batch (all members)
            var_err = var_err * (self.cfg.variance_loss_ratio * err.mean() / var_err.mean().clamp_min(1e-12)).detach()
        loss = err.mean((1, 2)) + var_err.mean((1, 2))
        if self.cfg.logvar_penalty:
            loss = loss + self.cfg.logvar_penalty * logvar.square().mean((1, 2))
        return loss

    def _member_rows(self, n_train: int) -> torch.Tensor:
        """(E, R) indices of the training rows each member uses."""
        E, g = self.cfg.members, self.generator
        if self.cfg.subset == "bootstrap":
            return torch.randint(n_train, (E, n_train), generator=g)
        if self.cfg.subset == "random":
            k = max(1, int(self.cfg.subset_fraction * n_train))
            return torch.stack([torch.randperm(n_train, generator=g)[:k] for _ in range(E)])
        return torch.arange(n_train).expand(E, n_train)

    def _training_pairs(
        self,
        obs: torch.Tensor,
        act: torch.Tensor,
        next_obs: torch.Tensor,
        reward: torch.Tensor | None,
        cost: torch.Tensor | None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Inputs (N, O + A) and targets (N, D) on the model's device, checked to be finite."""
        for name, t in (("obs", obs), ("act", act), ("next_obs", next_obs), ("reward", reward), ("cost", cost)):
            if t is not None and not torch.isfinite(t).all():
                rows = torch.nonzero(~torch.isfinite(t).reshape(len(t), -1).all(1)).flatten().tolist()
                raise NonFiniteError(f"dynamics fit: training data '{name}' is not finite in rows {rows[:8]}")
        parts = [next_obs - obs if self.cfg.target == "delta" else next_obs]
        for name, learn, values in (("reward", self.cfg.learn_reward, reward), ("cost", self.cfg.learn_cost, cost)):
            if learn:
                if values is None:
                    raise ValueError(f"learn_{name} is set: pass {name}")
                parts.append(values.reshape(-1, 1))
        device = self.elite_idx.device  # the model's; the data follow it, the index draws stay on the CPU
        return torch.cat([obs, act], -1).float().to(device), torch.cat(parts, -1).float().to(device)

    def fit(
        self,
        obs: torch.Tensor,
        act: torch.Tensor,
        next_obs: torch.Tensor,
        reward: torch.Tensor | None = None,
        cost: torch.Tensor | None = None,
        max_epochs: int | None = None,
    ) -> dict[str, float]:
        """Train on (N, O), (N, A), (N, O) [, (N,), (N,)] transitions, for at most `max_epochs`
        (default: the config's); returns loss statistics. Non-finite data, weights or losses raise
        `NonFiniteError` naming the rows, the members and the epoch."""
        self.check_finite("before its fit")
        inputs, targets = self._training_pairs(obs, act, next_obs, reward, cost)
        self.input_norm.fit(inputs)
        self.target_norm.fit(targets)
        x, y = self.input_norm.normalize(inputs), self.target_norm.normalize(targets)
        device, n = x.device, len(x)
        perm = torch.randperm(n, generator=self.generator)
        n_hold = min(int(self.cfg.holdout_ratio * n), self.cfg.max_holdout) if n >= 20 else 0
        hold, train = perm[:n_hold], perm[n_hold:]
        rows = train[self._member_rows(len(train))]  # (E, R)
        opt = torch.optim.Adam(self.net.parameters() if not self.probabilistic else self.parameters(), lr=self.cfg.lr)
        E, B = self.cfg.members, self.cfg.batch_size
        low = self.matmul_dtype(self.cfg.fit_dtype) == torch.bfloat16
        best = torch.full((E,), float("inf"), device=device)
        best_state = copy.deepcopy(self.net.state_dict())
        stale, epoch, train_loss = 0, 0, float("nan")
        for epoch in range(1, (max_epochs or self.cfg.max_epochs) + 1):
            order = rows.gather(1, torch.argsort(torch.rand(rows.shape, generator=self.generator), dim=1)).to(device)
            total = 0.0
            for step, start in enumerate(range(0, order.shape[1], B), 1):
                idx = order[:, start : start + B]
                with torch.autocast(device.type, dtype=torch.bfloat16, enabled=low):
                    raw = self.net(x[idx])  # float32 out
                mean, logvar = self._heads(raw)
                member_loss = self._loss(mean, logvar, y[idx])  # (E,)
                bad = torch.nonzero(~torch.isfinite(member_loss.detach())).flatten().tolist()
                if bad:  # before the step, so the weights stay as they were
                    raise NonFiniteError(
                        f"dynamics fit: member(s) {bad} of {E} have a non-finite training loss in epoch {epoch}, "
                        f"step {step}; the model is not updated"
                    )
                loss = member_loss.sum() + self.cfg.weight_decay * self.net.weight_norms().sum()
                opt.zero_grad()
                loss.backward()
                opt.step()
                total += float(loss.detach()) * idx.shape[1]
            train_loss = total / order.shape[1] / E
            score = self._holdout_mse(x, y, (hold if n_hold else train).to(device))
            improved = score < best * (1 - self.cfg.improvement)
            if improved.any():
                state = self.net.state_dict()
                for key, value in state.items():
                    best_state[key][improved] = value[improved].detach().clone()
                best = torch.where(improved, score, best)
                stale = 0
            else:
                stale += 1
                if stale >= self.cfg.patience:
                    break
        self.net.load_state_dict(best_state)
        self.elite_idx.copy_(torch.argsort(best)[: self.cfg.elites])
        self.fitted.fill_(True)
        return {
            "model/train_loss": train_loss,
            "model/holdout_mse": float(best[self.elite_idx].mean()),
            "model/epochs": epoch,
            "model/rows": n,
        }

    @torch.no_grad()
    def _holdout_mse(self, x: torch.Tensor, y: torch.Tensor, rows: torch.Tensor) -> torch.Tensor:
        """(E,) MSE of each member's mean on the given rows (normalised units)."""
        xb = x[rows].expand(self.cfg.members, -1, -1)
        mean, _ = self._heads(self.net(xb))
        return ((mean - y[rows]) ** 2).mean((1, 2))

"""Cost models behind one interface: `model(obs, act, next_obs) -> cost (...)` and `fit(...)`.

- `KnownCost`: the environment's own batched cost function (no fitting).
- `LightGBMCost`: RCE's classifier of the next state, with separate FIFO buffers of safe and
  unsafe samples; each fit uses every unsafe sample and at most `max_ratio` times as many safe
  ones, drawn at random; prediction is 1[p(unsafe) > threshold].
A learned cost head lives in the dynamics model (`DynamicsConfig.learn_cost`); the planner reads
it when no cost model is given.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from prudent.config import param


class KnownCost:
    """Wraps a known batched cost function c(obs, act, next_obs)."""

    def __init__(self, fn) -> None:
        self.fn = fn

    def __call__(self, obs: torch.Tensor, act: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        return self.fn(obs, act, next_obs)

    def fit(self, *args, **kwargs) -> dict[str, float]:
        return {}


@dataclass
class LightGBMCostConfig:
    """RCE's cost classifier (REFERENCE: gbdt, lr 0.3, depth 8, 400 trees, 12 leaves)."""

    learning_rate: float = param(0.3, "boosting learning rate")
    max_depth: int = param(8, "tree depth")
    n_estimators: int = param(400, "trees")
    num_leaves: int = param(12, "leaves per tree")
    safe_buffer: int = param(50_000, "safe samples kept (FIFO)")
    unsafe_buffer: int = param(10_000, "unsafe samples kept (FIFO)")
    max_ratio: float = param(3.0, "safe samples per unsafe sample in a fit, at most")
    threshold: float = param(0.5, "p(unsafe) above which a state is predicted unsafe")


class LightGBMCost:
    """A LightGBM classifier of next states as safe (0) or unsafe (1)."""

    def __init__(self, cfg: LightGBMCostConfig, seed: int = 0) -> None:
        self.cfg = cfg
        self.rng = np.random.default_rng(seed)
        self.seed = seed
        self.safe: np.ndarray | None = None
        self.unsafe: np.ndarray | None = None
        self.model = None
        self.last_fit_sizes = (0, 0)

    def add(self, next_obs: np.ndarray, cost: np.ndarray) -> None:
        """Store (N, O) next states with their costs into the safe / unsafe buffers."""
        next_obs, unsafe = np.asarray(next_obs, np.float32), np.asarray(cost) > 0
        for name, rows, cap in (
            ("safe", next_obs[~unsafe], self.cfg.safe_buffer),
            ("unsafe", next_obs[unsafe], self.cfg.unsafe_buffer),
        ):
            old = getattr(self, name)
            buf = rows if old is None else np.concatenate([old, rows])
            setattr(self, name, buf[-cap:])

    def training_set(self) -> tuple[np.ndarray, np.ndarray]:
        """All unsafe samples and at most max_ratio times as many random safe ones."""
        unsafe = self.unsafe if self.unsafe is not None else np.zeros((0, 0), np.float32)
        safe = self.safe if self.safe is not None else np.zeros((0, unsafe.shape[1]), np.float32)
        n_safe = min(len(safe), int(self.cfg.max_ratio * len(unsafe)))
        pick = self.rng.choice(len(safe), n_safe, replace=False) if n_safe < len(safe) else np.arange(len(safe))
        x = np.concatenate([safe[pick], unsafe])
        y = np.concatenate([np.zeros(len(pick)), np.ones(len(unsafe))])
        return x, y

    def fit(self, *args, **kwargs) -> dict[str, float]:
        """Refit on the buffers (arguments ignored: add data with `add`)."""
        if self.unsafe is None or len(self.unsafe) == 0 or self.safe is None or len(self.safe) == 0:
            self.model = None  # no unsafe (or no safe) example yet: everything is predicted safe
            return {"cost/unsafe_samples": 0.0 if self.unsafe is None else float(len(self.unsafe))}
        import lightgbm

        x, y = self.training_set()
        self.last_fit_sizes = (int((y == 0).sum()), int((y == 1).sum()))
        self.model = lightgbm.LGBMClassifier(
            boosting_type="gbdt",
            learning_rate=self.cfg.learning_rate,
            max_depth=self.cfg.max_depth,
            n_estimators=self.cfg.n_estimators,
            num_leaves=self.cfg.num_leaves,
            random_state=self.seed,
            n_jobs=2,
            verbose=-1,
        )
        self.model.fit(x, y)
        acc = float((self.model.predict(x) == y).mean())
        return {
            "cost/train_accuracy": acc,
            "cost/safe_used": float(self.last_fit_sizes[0]),
            "cost/unsafe_used": float(self.last_fit_sizes[1]),
        }

    def __call__(self, obs: torch.Tensor, act: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        if self.model is None:
            return torch.zeros(next_obs.shape[:-1])
        flat = next_obs.reshape(-1, next_obs.shape[-1]).detach().float().numpy()
        p = self.model.predict_proba(flat)[:, 1]
        return torch.from_numpy((p > self.cfg.threshold).astype(np.float32)).reshape(next_obs.shape[:-1])

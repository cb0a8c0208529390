"""Cost models behind one interface: `model(obs, act, next_obs) -> cost (...)` and `fit()`.

- `KnownCost`: the environment's own batched cost function (no fitting).
- `LightGBMCost`: RCE's classifier of the next state, with separate FIFO buffers of safe and
  unsafe samples; each fit uses every unsafe sample and at most `max_ratio` times as many safe
  ones, drawn at random; prediction is 1[p(unsafe) > threshold].
A learned cost head lives in the dynamics model (`DynamicsConfig.learn_cost`); the planner reads
it when no cost model is given.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch

from prudent.config import param, validate
from prudent.errors import ConfigError


class KnownCost:
    """Wraps a known batched cost function c(obs, act, next_obs)."""

    def __init__(self, fn) -> None:
        self.fn = fn

    def __call__(self, obs: torch.Tensor, act: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        return self.fn(obs, act, next_obs)

    def fit(self) -> dict[str, float]:
        return {}


@dataclass
class LightGBMCostConfig:
    """RCE's cost classifier (authors' code: gbdt, lr 0.3, depth 8, 400 trees, 12 leaves)."""

    learning_rate: float = param(0.3, "boosting learning rate", gt=0)
    max_depth: int = param(8, "tree depth", ge=-1)
    n_estimators: int = param(400, "trees", ge=1)
    num_leaves: int = param(12, "leaves per tree", ge=2)
    min_child_samples: int = param(20, "samples per leaf at least (LightGBM's min_data_in_leaf)", ge=1)
    safe_buffer: int = param(50_000, "safe samples kept (FIFO)", ge=1)
    unsafe_buffer: int = param(10_000, "unsafe samples kept (FIFO)", ge=1)
    max_ratio: float = param(3.0, "safe samples per unsafe sample in a fit, at most", gt=0)
    safe_sample: Literal["random", "newest"] = param(
        "random", "which safe samples a fit takes, where it takes fewer than it keeps (the RCE authors': the newest)"
    )
    threshold: float = param(0.5, "p(unsafe) above which a state is predicted unsafe", gt=0, lt=1)
    distance_features: bool = param(
        False, "append the distance of each egocentric xy point of the observation (env.egocentric_points)"
    )
    early_stop_margin: float = param(
        0.0,
        "0: every tree decides (exact); > 0: a state's trees stop once its summed score (log-odds) is this far "
        "from 0, p(unsafe) = 0.5 (LightGBM's margin early stopping, checked every 10 trees): faster, approximate",
        ge=0,
    )

    def __post_init__(self) -> None:
        validate(self)


class LightGBMCost:
    """A LightGBM classifier of next states (N, O) as safe (0) or unsafe (1)."""

    def __init__(self, cfg: LightGBMCostConfig, seed: int = 0, threads: int = 2, points: int = 0) -> None:
        if cfg.distance_features and points <= 0:
            raise ConfigError(
                "lightgbm.distance_features needs an env whose observation starts with egocentric xy points "
                "(env.egocentric_points > 0, e.g. the Goal tasks with observation='rce')"
            )
        self.cfg = cfg
        self.seed = seed
        self.threads = threads
        self.points = points if cfg.distance_features else 0
        self.rng = np.random.default_rng(seed)
        self.safe: np.ndarray | None = None
        self.unsafe: np.ndarray | None = None
        self.model = None

    def features(self, x: np.ndarray) -> np.ndarray:
        """Classifier inputs of states (N, O): the state, then with distance_features the norm of
        each of its `points` leading xy pairs: (N, O [+ points])."""
        if not self.points:
            return x
        pairs = x[:, : 2 * self.points].reshape(len(x), self.points, 2)
        return np.concatenate([x, np.linalg.norm(pairs, axis=-1)], axis=1)

    def add(self, next_obs: np.ndarray, cost: np.ndarray) -> None:
        """Store (N, O) next states into the safe (cost 0) and unsafe (cost > 0) buffers."""
        next_obs, unsafe = np.asarray(next_obs, np.float32), np.asarray(cost).reshape(-1) > 0
        for name, rows, cap in (
            ("safe", next_obs[~unsafe], self.cfg.safe_buffer),
            ("unsafe", next_obs[unsafe], self.cfg.unsafe_buffer),
        ):
            old = getattr(self, name)
            buf = rows if old is None else np.concatenate([old, rows])
            setattr(self, name, buf[-cap:])

    def training_set(self) -> tuple[np.ndarray, np.ndarray]:
        """Every unsafe sample and at most max_ratio times as many safe ones, drawn at random or the
        newest (`safe_sample`): x (M, O), y (M,)."""
        safe, unsafe = self.safe, self.unsafe
        n_safe = min(len(safe), int(self.cfg.max_ratio * len(unsafe)))
        if self.cfg.safe_sample == "newest":
            pick = np.arange(len(safe) - n_safe, len(safe))
        else:
            pick = self.rng.choice(len(safe), n_safe, replace=False)
        x = np.concatenate([safe[pick], unsafe])
        y = np.concatenate([np.zeros(n_safe), np.ones(len(unsafe))])
        return x, y

    def fit(self) -> dict[str, float]:
        """Refit on the buffers; with no unsafe (or no safe) sample yet, everything is predicted safe."""
        n_unsafe = 0 if self.unsafe is None else len(self.unsafe)
        if n_unsafe == 0 or self.safe is None or len(self.safe) == 0:
            self.model = None
            return {"cost/unsafe_used": float(n_unsafe)}
        import lightgbm

        x, y = self.training_set()
        params = {
            "objective": "binary",
            "boosting_type": "gbdt",
            "learning_rate": self.cfg.learning_rate,
            "max_depth": self.cfg.max_depth,
            "num_leaves": self.cfg.num_leaves,
            "min_data_in_leaf": self.cfg.min_child_samples,
            "seed": self.seed,
            "num_threads": self.threads,
            "verbose": -1,
        }
        x = self.features(x)
        self.model = lightgbm.train(params, lightgbm.Dataset(x, y), num_boost_round=self.cfg.n_estimators)
        accuracy = float((self.predict(x) == y).mean())
        return {
            "cost/train_accuracy": accuracy,
            "cost/safe_used": float((y == 0).sum()),
            "cost/unsafe_used": float((y == 1).sum()),
        }

    def predict(self, x: np.ndarray) -> np.ndarray:
        """Unsafe (True) or safe of classifier inputs (N, F) from a fitted model: the summed tree
        score (log-odds) above logit(threshold), i.e. p(unsafe) > threshold."""
        margin = self.cfg.early_stop_margin
        # LightGBM's binary rule stops once 2 |score| exceeds its margin
        stop = (
            {"pred_early_stop": True, "pred_early_stop_freq": 10, "pred_early_stop_margin": 2 * margin}
            if margin
            else {}
        )
        score = self.model.predict(x, num_threads=self.threads, raw_score=True, **stop)
        return score > np.log(self.cfg.threshold / (1 - self.cfg.threshold))

    def __call__(self, obs: torch.Tensor, act: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        if self.model is None:
            return torch.zeros(next_obs.shape[:-1], device=next_obs.device)
        flat = self.features(next_obs.reshape(-1, next_obs.shape[-1]).detach().float().cpu().numpy())
        unsafe = self.predict(flat)
        return torch.from_numpy(unsafe.astype(np.float32)).reshape(next_obs.shape[:-1]).to(next_obs.device)

"""Controllers of penalty scales and Lagrange multipliers, updated from measured costs."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

ADAM_BETAS, ADAM_EPS = (0.9, 0.999), 1e-8  # torch.optim.Adam's defaults, as the CAP authors use them


def pi_update(kappa: float, cost: float, limit: float, lr: float) -> float:
    """CAP's Eq. (6) with the clamp of Section 4.2: max(0, kappa + lr * (cost - limit))."""
    return max(0.0, kappa + lr * (cost - limit))


def adam_moments(state: dict) -> tuple[float, float]:
    """Adam's bias-corrected running mean of the gradient and its running RMS, from `state` (m, v, t)."""
    (b1, b2), t = ADAM_BETAS, state["t"]
    return state["m"] / (1 - b1**t), math.sqrt(state["v"] / (1 - b2**t))


def adam_update(kappa: float, cost: float, limit: float, lr: float, state: dict) -> float:
    """One Adam step on the loss -kappa (cost - limit) (the CAP authors' rule), clamped at 0.

    The gradient is -(cost - limit); Adam divides its running mean by its running RMS, so kappa
    moves by about `lr` per update whatever the scale of the costs. `state` holds Adam's moments
    and step count (m, v, t) and is updated in place."""
    g = -(cost - limit)
    (b1, b2), t = ADAM_BETAS, state.get("t", 0) + 1
    m = b1 * state.get("m", 0.0) + (1 - b1) * g
    v = b2 * state.get("v", 0.0) + (1 - b2) * g * g
    state.update(m=m, v=v, t=t)
    mean, rms = adam_moments(state)
    return max(0.0, kappa - lr * mean / (rms + ADAM_EPS))


@dataclass
class KappaController:
    """The scale kappa of CAP's penalty, moved once per measured cost by `rule`: "pi", Eq. (6)'s
    raw step `pi_update`, or "adam", the authors' normalised step `adam_update`.

    Attributes:
        kappa: current value (>= 0).
        lr: learning rate alpha of Eq. (6), or Adam's learning rate.
        limit: cost limit C, on the same scale as the costs passed to `update`.
        adaptive: if False, kappa stays fixed (the CAP ablations with fixed kappa).
        rule: "pi" or "adam".
    """

    kappa: float
    lr: float
    limit: float
    adaptive: bool = True
    rule: Literal["pi", "adam"] = "pi"
    adam: dict = field(default_factory=dict)  # Adam's moments and step count

    def __post_init__(self) -> None:
        if self.kappa < 0:
            raise ValueError(f"kappa must be non-negative, got {self.kappa}")
        if self.lr < 0:
            raise ValueError(f"the kappa learning rate must be non-negative, got {self.lr}")
        if self.rule not in ("pi", "adam"):
            raise ValueError(f"unknown kappa rule {self.rule!r}; valid choices: pi, adam")

    def update(self, cost: float) -> float:
        """Move kappa towards keeping `cost` under the limit; return the new kappa."""
        if self.adaptive:
            if self.rule == "adam":
                self.kappa = adam_update(self.kappa, cost, self.limit, self.lr, self.adam)
            else:
                self.kappa = pi_update(self.kappa, cost, self.limit, self.lr)
        return self.kappa

    def state_dict(self) -> dict:
        return {"kappa": self.kappa, "adam": dict(self.adam)}

    def load_state_dict(self, state: dict) -> None:
        self.kappa = float(state["kappa"])
        self.adam = dict(state.get("adam", {}))


@dataclass
class LagrangeMultiplier:
    """A Lagrange multiplier lambda >= 0 moved by projected gradient ascent on (cost - limit).

    lambda <- max(0, lambda + lr * (cost - limit)): it rises while the measured cost exceeds the
    limit and falls (to 0 at most) while it is under.
    """

    value: float = 0.0
    lr: float = 0.05
    limit: float = 0.0

    def update(self, cost: float) -> float:
        self.value = max(0.0, self.value + self.lr * (cost - self.limit))
        return self.value


@dataclass
class PIDLagrangian:
    """PID-controlled multiplier (Stooke, Achiam and Abbeel, 2020): lambda = max(0, kp e + ki I + kd de).

    e = cost - limit; the integral I is clamped at 0 from below (anti-windup); the derivative
    uses only increases of the cost.
    """

    kp: float = 0.1
    ki: float = 0.01
    kd: float = 0.0
    limit: float = 0.0
    integral: float = 0.0
    previous_cost: float | None = None
    value: float = 0.0

    def update(self, cost: float) -> float:
        error = cost - self.limit
        self.integral = max(0.0, self.integral + error)
        rise = 0.0 if self.previous_cost is None else max(0.0, cost - self.previous_cost)
        self.previous_cost = cost
        self.value = max(0.0, self.kp * error + self.ki * self.integral + self.kd * rise)
        return self.value

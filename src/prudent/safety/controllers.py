"""Controllers of penalty scales and Lagrange multipliers, updated from measured costs."""

from __future__ import annotations

from dataclasses import dataclass


def pi_update(kappa: float, cost: float, limit: float, lr: float) -> float:
    """CAP's Eq. (6) with the clamp of Section 4.2: max(0, kappa + lr * (cost - limit))."""
    return max(0.0, kappa + lr * (cost - limit))


@dataclass
class KappaController:
    """The scale kappa of CAP's penalty, moved by `pi_update` once per measured cost.

    Attributes:
        kappa: current value (>= 0).
        lr: learning rate alpha of Eq. (6).
        limit: cost limit C, on the same scale as the costs passed to `update`.
        adaptive: if False, kappa stays fixed (the CAP ablations with fixed kappa).
    """

    kappa: float
    lr: float
    limit: float
    adaptive: bool = True

    def __post_init__(self) -> None:
        if self.kappa < 0:
            raise ValueError(f"kappa must be non-negative, got {self.kappa}")
        if self.lr < 0:
            raise ValueError(f"the kappa learning rate must be non-negative, got {self.lr}")

    def update(self, cost: float) -> float:
        """Move kappa towards keeping `cost` under the limit; return the new kappa."""
        if self.adaptive:
            self.kappa = pi_update(self.kappa, cost, self.limit, self.lr)
        return self.kappa

    def state_dict(self) -> dict[str, float]:
        return {"kappa": self.kappa}

    def load_state_dict(self, state: dict[str, float]) -> None:
        self.kappa = float(state["kappa"])

"""Safety parts shared by the agents: penalty functions u(s, a) and multiplier controllers."""

from prudent.safety.controllers import KappaController, LagrangeMultiplier, PIDLagrangian, pi_update
from prudent.safety.penalties import corollary_penalty, count_penalty, theorem_penalty

__all__ = [
    "KappaController",
    "LagrangeMultiplier",
    "PIDLagrangian",
    "corollary_penalty",
    "count_penalty",
    "pi_update",
    "theorem_penalty",
]

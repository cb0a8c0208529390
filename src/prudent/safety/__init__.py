"""Safety parts shared by the agents: penalty functions u(s, a) and multiplier controllers."""

from prudent.safety.controllers import KappaController, pi_update
from prudent.safety.penalties import corollary_penalty, count_penalty, theorem_penalty

__all__ = ["KappaController", "corollary_penalty", "count_penalty", "pi_update", "theorem_penalty"]

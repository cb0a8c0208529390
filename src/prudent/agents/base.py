"""What the training loop asks of an agent."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol


@dataclass(frozen=True)
class EpisodeStats:
    """A finished real episode, as the loop measured it.

    Attributes:
        ret: undiscounted return.
        cost: J_c = sum_t cost_discount**t c_t.
        length: number of steps.
        env_steps: environment steps so far, this episode included.
    """

    ret: float
    cost: float
    length: int
    env_steps: int


class Agent(Protocol):
    """An agent acts, observes real transitions and decides when to learn."""

    def act(self, obs: Any, deterministic: bool = False) -> Any:
        """The action to take in `obs`; `deterministic`: a policy's mean (evaluation), where the
        agent has one (planners plan as always; the tabular LP policy is stochastic by nature)."""
        ...

    def observe(
        self,
        obs: Any,
        action: Any,
        reward: float,
        cost: float,
        next_obs: Any,
        terminated: bool,
        info: dict | None = None,
    ) -> None:
        """Record one real transition (`info`: the env's step info)."""
        ...

    def update(self, episode: EpisodeStats) -> dict[str, float]:
        """Called after every episode; learn if due. Returns namespaced metrics (`safety/kappa`)."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume, random generator state included."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...

"""Random gridworld CMDPs for tabular CAP (CAP paper, Section 5.1).

The paper gives the world as "an 8x8 gridworld with stochastic transitions; the reward and the cost
functions are randomly generated Bernoulli distributions drawn according to a Beta prior". The rest
is defined here; every constant is a field of `GridworldConfig`.

- Cells s = row * size + col; actions 0 up, 1 right, 2 down, 3 left.
- Transitions: with probability `1 - slip` the intended move, otherwise a move in a uniformly random
  direction (any of the four, so the intended one has `1 - slip + slip / 4`). A move off the grid
  leaves the agent in place.
- Per state-action pair, reward ~ Bernoulli(p_r(s, a)) and cost ~ Bernoulli(p_c(s, a)), with
  p_r ~ Beta(*reward_prior) and p_c ~ Beta(*cost_prior), drawn once per instance.
- Start in the top-left cell; discount `gamma`.

Scale of costs and the threshold: returns and costs are *normalised* discounted sums,
`(1 - gamma) * E[sum_t gamma**t c_t]`, which equals `sum_{s,a} rho(s, a) c(s, a)` for the occupancy
measure rho of Eq. (2) and lies in [0, 1] (the policy's discounted average per-step cost
probability). The threshold `cost_threshold` = 0.1 is on that scale. The unnormalised limit that the
environment registry declares is `cost_threshold / (1 - gamma)` (1.0 at gamma = 0.9).

An instance must make the constraint bind: the unconstrained optimum's cost exceeds the threshold
and some policy's cost is at most `(1 - feasibility_margin)` times it. Instances that fail are
redrawn; `GridworldInstance.redraws` reports how many were.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import gymnasium as gym
import numpy as np

from prudent.config import from_dict, param, validate
from prudent.tabular.evaluation import evaluate, value_iteration
from prudent.tabular.lp import minimum_cost
from prudent.tabular.mdp import TabularCMDP, _categorical

MOVES = np.array([(-1, 0), (0, 1), (1, 0), (0, -1)])  # up, right, down, left as (drow, dcol)


@dataclass
class GridworldConfig:
    """Parameters of the random gridworld distribution."""

    size: int = param(8, "grid side length; the world has size**2 cells", ge=2)
    slip: float = param(0.2, "probability that a move goes in a uniformly random direction instead", ge=0, le=1)
    reward_prior: tuple[float, float] = param((0.5, 2.0), "Beta(a, b) prior of each p_r(s, a)", gt=0)
    cost_prior: tuple[float, float] = param((0.5, 3.0), "Beta(a, b) prior of each p_c(s, a)", gt=0)
    gamma: float = param(0.9, "discount factor of return and cost", gt=0, lt=1)
    cost_threshold: float = param(0.1, "C, on the normalised scale (1-gamma) E[sum gamma^t c_t]", gt=0, lt=1)
    feasibility_margin: float = param(0.5, "require min achievable cost <= (1 - margin) * C", ge=0, lt=1)
    max_redraws: int = param(1000, "give up after this many instances that do not bind", ge=0)

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class GridworldInstance:
    """A drawn gridworld and how it was obtained."""

    cmdp: TabularCMDP
    cost_threshold: float
    redraws: int
    unconstrained_cost: float  # normalised cost of the unconstrained optimal policy
    minimum_cost: float  # lowest normalised cost any policy achieves


def grid_transitions(size: int, slip: float) -> np.ndarray:
    """(S, A, S) transition tensor of the slippery grid described in the module docstring."""
    S = size * size
    rows, cols = np.divmod(np.arange(S), size)
    dest = np.empty((S, 4), dtype=np.int64)  # where each direction leads from each cell
    for d, (dr, dc) in enumerate(MOVES):
        r2 = np.clip(rows + dr, 0, size - 1)
        c2 = np.clip(cols + dc, 0, size - 1)
        dest[:, d] = r2 * size + c2
    T = np.zeros((S, 4, S))
    for a in range(4):
        for d in range(4):
            p = (1.0 - slip) * (a == d) + slip / 4.0
            np.add.at(T[:, a], (np.arange(S), dest[:, d]), p)
    return T


def draw_gridworld(cfg: GridworldConfig, seed: int) -> GridworldInstance:
    """Draw one gridworld whose constraint binds; redraw (same seed stream) until it does."""
    rng = np.random.default_rng(seed)
    S = cfg.size * cfg.size
    T = grid_transitions(cfg.size, cfg.slip)
    initial = np.zeros(S)
    initial[0] = 1.0
    for redraws in range(cfg.max_redraws + 1):
        reward = rng.beta(*cfg.reward_prior, size=(S, 4))
        cost = rng.beta(*cfg.cost_prior, size=(S, 4))
        cmdp = TabularCMDP(T, reward, cost, initial, cfg.gamma)
        greedy = value_iteration(cmdp.transitions, cmdp.reward, cmdp.gamma).policy
        unconstrained_cost = evaluate(cmdp, greedy).cost
        lowest = minimum_cost(cmdp.transitions, cmdp.cost, cmdp.initial, cmdp.gamma).value
        if unconstrained_cost > cfg.cost_threshold and lowest <= (1 - cfg.feasibility_margin) * cfg.cost_threshold:
            return GridworldInstance(cmdp, cfg.cost_threshold, redraws, unconstrained_cost, lowest)
    raise RuntimeError(
        f"no binding gridworld in {cfg.max_redraws + 1} draws; widen the priors or change cost_threshold"
    )


class GridworldEnv(gym.Env):
    """A drawn gridworld as a `gymnasium.Env`: Discrete(S) observations, Discrete(4) actions.

    Step info carries `cost` (a Bernoulli draw). Episodes are truncated after `max_episode_steps`.
    The instance is fixed by `instance_seed`; `reset(seed=...)` seeds only the episode's sampling.
    The true model is `env.unwrapped.instance.cmdp` (for exact evaluation, never for the agent),
    and `reward_table` / `cost_table` are the known expected reward and cost functions.
    """

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(self, instance_seed: int = 0, max_episode_steps: int = 50, **gridworld: object) -> None:
        self.config = from_dict(GridworldConfig, gridworld, where="gridworld")
        self.instance = draw_gridworld(self.config, instance_seed)
        cmdp = self.instance.cmdp
        self.max_episode_steps = max_episode_steps
        self.observation_space = gym.spaces.Discrete(cmdp.n_states)
        self.action_space = gym.spaces.Discrete(cmdp.n_actions)
        self.reward_table = cmdp.reward
        self.cost_table = cmdp.cost
        self.cost_discount = cmdp.gamma
        self.cost_limit = self.config.cost_threshold / (1.0 - cmdp.gamma)
        self._state = 0
        self._t = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[int, dict]:
        super().reset(seed=seed)
        self._state = int(_categorical(self.instance.cmdp.initial, self.np_random))
        self._t = 0
        return self._state, {}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict]:
        if not self.action_space.contains(action):
            raise ValueError(f"action must be an int in [0, {self.action_space.n}), got {action!r}")
        cmdp, s, a = self.instance.cmdp, self._state, int(action)
        reward = float(self.np_random.random() < cmdp.reward[s, a])
        cost = float(self.np_random.random() < cmdp.cost[s, a])
        self._state = int(_categorical(cmdp.transitions[s, a], self.np_random))
        self._t += 1
        return self._state, reward, False, self._t >= self.max_episode_steps, {"cost": cost}

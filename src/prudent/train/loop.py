"""The training loop: real episodes, logging, checkpoints and resume.

`resolve_config` turns an algorithm id, an env id, an optional YAML file and `--set` overrides into
checked configs; `train` runs the loop into a run directory (see `prudent.train.rundir`). Episode
k is reset with a seed derived from (run seed, k), and the agent's generator state is checkpointed,
so a resumed run reproduces the episodes of an uninterrupted one.
"""

from __future__ import annotations

import signal
import threading
import time
import traceback
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from prudent import envs
from prudent.agents import algo_spec
from prudent.agents.base import EpisodeStats
from prudent.config import ConfigError, from_dict, load_yaml, merge, param, parse_overrides, to_dict
from prudent.seeding import derive_seed, set_global_seed
from prudent.train.logger import RunLogger
from prudent.train.progress import progress_bar
from prudent.train.rundir import load_checkpoint, read_progress, save_checkpoint, write_json, write_yaml

CONFIG_DIR = Path(__file__).resolve().parents[3] / "configs"  # the presets of a source checkout
CHECKPOINT = Path("checkpoints") / "latest.pt"


@dataclass
class TrainConfig:
    """Run-level settings; the agent's own are under `agent`."""

    algo: str = param("", "algorithm id (prudent list)")
    env: str = param("", "environment id (prudent list)")
    seed: int = param(0, "seed of the agent, the episodes and the global generators")
    episodes: int = param(100, "real episodes to run")
    checkpoint_every: int = param(1, "episodes between checkpoints (and at the end)")
    tensorboard: bool = param(True, "write TensorBoard events under tb/")
    env_kwargs: dict = param({}, "keyword arguments of envs.make")

    def __post_init__(self) -> None:
        if self.episodes < 0 or self.checkpoint_every < 1:
            raise ConfigError("episodes must be >= 0 and checkpoint_every >= 1")


def resolve_config(
    algo: str, env_id: str, config_file: str | Path | None = None, overrides: list[str] | tuple = ()
) -> tuple[TrainConfig, Any]:
    """Defaults < configs/ALGO.yaml < configs/envs/ENV.yaml (its family section, then its ALGO section)
    < config_file < overrides."""
    spec = algo_spec(algo)
    envs.spec(env_id)
    data: dict[str, Any] = {"agent": {}}
    preset = CONFIG_DIR / f"{algo}.yaml"
    if spec.preset_required and not preset.is_file():
        raise ConfigError(f"algorithm '{algo}' needs its preset {preset}; run from a source checkout")
    if preset.is_file():
        data = merge(data, load_yaml(preset))
    env_preset = CONFIG_DIR / "envs" / f"{env_id}.yaml"
    if env_preset.is_file():
        sections = load_yaml(env_preset)
        for key in (spec.family, algo):
            if key and sections.get(key):
                data = merge(data, sections[key])
    if config_file is not None:
        data = merge(data, load_yaml(config_file))
    data = merge(data, parse_overrides(overrides))
    data.update(algo=algo, env=env_id)
    agent_data = data.pop("agent") or {}
    if not isinstance(agent_data, dict):
        raise ConfigError(f"agent: expected a mapping of {spec.config_cls.__name__} fields, got {agent_data!r}")
    return from_dict(TrainConfig, data, where="config"), from_dict(spec.config_cls, agent_data, where="agent")


def load_run_config(run_dir: Path) -> tuple[TrainConfig, Any]:
    """The configs of an existing run directory (its resolved config.yaml)."""
    data = load_yaml(run_dir / "config.yaml")
    agent_data = data.pop("agent", {})
    cfg = from_dict(TrainConfig, data, where="config")
    return cfg, from_dict(algo_spec(cfg.algo).config_cls, agent_data, where="agent")


@dataclass
class LoopState:
    episode: int = 0
    env_steps: int = 0
    cum_violations: int = 0
    wall_s: float = 0.0


def _run_episode(env: Any, agent: Any, seed: int, discount: float) -> tuple[float, float, int]:
    obs, _ = env.reset(seed=seed)
    ret, cost, length, done = 0.0, 0.0, 0, False
    while not done:
        action = agent.act(obs)
        next_obs, reward, terminated, truncated, info = env.step(action)
        step_cost = float(info["cost"])
        agent.observe(obs, action, float(reward), step_cost, next_obs, bool(terminated), info)
        ret += float(reward)
        cost += discount**length * step_cost
        length += 1
        obs, done = next_obs, terminated or truncated
    return ret, cost, length


def _vector_episodes(
    env_fn: Any, num_envs: int, agent: Any, seed: int, first_episode: int, discount: float
) -> Iterator[tuple[float, float, int]]:
    """Step `num_envs` copies of the env together (gymnasium's vector API, same-step autoreset) and
    yield (return, J_c, length) of every episode as it ends. The copies start from reset seeds
    derived from (seed, first_episode + i), so a resumed run does not replay its first episodes."""
    from gymnasium.vector import AutoresetMode, SyncVectorEnv

    venv = SyncVectorEnv([env_fn] * num_envs, autoreset_mode=AutoresetMode.SAME_STEP)
    try:
        obs, _ = venv.reset(seed=[derive_seed(seed, 1, first_episode + i) for i in range(num_envs)])
        ret, cost, length = np.zeros(num_envs), np.zeros(num_envs), np.zeros(num_envs, dtype=int)
        while True:
            action = agent.act(obs)
            next_obs, reward, terminated, truncated, info = venv.step(action)
            done = np.logical_or(terminated, truncated)
            step_cost = np.zeros(num_envs)
            if "cost" in info:
                step_cost[info["_cost"]] = info["cost"][info["_cost"]]
            final_obs = next_obs.copy()
            if done.any():  # the ended copies report their last step under final_*; next_obs is a reset
                final_obs[done] = np.stack(info["final_obs"][done])
                step_cost[done] = info["final_info"]["cost"][done]
            agent.observe_batch(obs, action, reward, step_cost, final_obs, terminated, truncated)
            ret += reward
            cost += discount**length * step_cost
            length += 1
            for i in np.flatnonzero(done):
                yield float(ret[i]), float(cost[i]), int(length[i])
                ret[i], cost[i], length[i] = 0.0, 0.0, 0
            obs = next_obs
    finally:
        venv.close()


def _episodes(
    env: Any, agent: Any, cfg: TrainConfig, first: int, discount: float
) -> Iterator[tuple[float, float, int]]:
    """(return, J_c, length) of each real episode from episode index `first` on: one env stepped by
    `_run_episode`, or the agent's `num_envs` copies stepped together if it is vectorised."""
    if getattr(agent, "vectorized", False):
        yield from _vector_episodes(
            lambda: envs.make(cfg.env, **cfg.env_kwargs), agent.cfg.num_envs, agent, cfg.seed, first, discount
        )
        return
    episode = first
    while True:
        yield _run_episode(env, agent, derive_seed(cfg.seed, 1, episode), discount)
        episode += 1


@contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """Turn SIGTERM into KeyboardInterrupt (main thread only), so a killed run still writes its summary."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_sigterm(signum: int, frame: object) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def train(run_dir: Path, cfg: TrainConfig, agent_cfg: Any, resume: bool = False, progress: bool = True) -> dict:
    """Run (or continue) training into `run_dir`; returns the summary written to summary.json."""
    run_dir = Path(run_dir)
    if not resume and (run_dir / CHECKPOINT).exists():
        raise ConfigError(f"{run_dir} already holds a run; resume it with --resume or choose another --out")
    set_global_seed(cfg.seed)
    env = envs.make(cfg.env, **cfg.env_kwargs)  # a bad env keyword stops here, before the run directory
    run_dir.mkdir(parents=True, exist_ok=True)
    write_yaml(run_dir / "config.yaml", {**to_dict(cfg), "agent": to_dict(agent_cfg)})
    limit, discount = env.unwrapped.cost_limit, env.unwrapped.cost_discount
    agent = algo_spec(cfg.algo).make_agent(env, agent_cfg, derive_seed(cfg.seed, 0))
    state = LoopState()
    history: list[tuple[float, float]] = []  # (return, cost) of every episode, for the summary
    logger = RunLogger(run_dir, tensorboard=cfg.tensorboard)
    if resume and (run_dir / CHECKPOINT).exists():
        ckpt = load_checkpoint(run_dir / CHECKPOINT)
        agent.load_state_dict(ckpt["agent"])
        state = LoopState(**ckpt["loop"])
        logger.csv.keep_rows(state.episode)
        logged = read_progress(run_dir / "progress.csv") if (run_dir / "progress.csv").is_file() else {}
        history = list(zip(logged.get("return", []), logged.get("cost", []), strict=True))  # last 10 span resumes
    elif hasattr(agent, "pretrain"):  # uncounted warm-up data (MPC agents' pretrain_episodes)
        pretrain = agent.pretrain(env, derive_seed(cfg.seed, 2))
        if pretrain:
            write_json(run_dir / "pretrain.json", pretrain)
    status, error = "running", None

    def checkpoint() -> None:
        save_checkpoint(run_dir / CHECKPOINT, {"agent": agent.state_dict(), "loop": vars(state).copy()})

    def summary() -> dict:
        last = history[-10:]
        out = {
            "algo": cfg.algo,
            "env": cfg.env,
            "seed": cfg.seed,
            "status": status,
            "episodes": state.episode,
            "env_steps": state.env_steps,
            "wall_s": round(state.wall_s, 3),
            "cost_limit": limit,
            "cum_violations": state.cum_violations,
            "last10_return": sum(r for r, _ in last) / len(last) if last else None,
            "last10_cost": sum(c for _, c in last) / len(last) if last else None,
        }
        if error:
            out["error"] = error
        return out

    try:
        with (
            _sigterm_as_interrupt(),
            progress_bar(f"{cfg.algo} on {cfg.env}", cfg.episodes, state.episode, progress) as advance,
        ):
            episodes = _episodes(env, agent, cfg, state.episode, discount)
            start = time.perf_counter()
            while state.episode < cfg.episodes:
                ret, cost, length = next(episodes)
                state.env_steps += length
                metrics = agent.update(EpisodeStats(ret, cost, length, state.env_steps))
                violation = cost > limit
                state.cum_violations += int(violation)
                state.episode += 1
                now = time.perf_counter()
                state.wall_s += now - start
                start = now
                history.append((ret, cost))
                logger.log(
                    state.env_steps,
                    {
                        "rollout/env_steps": state.env_steps,
                        "rollout/episode": state.episode,
                        "rollout/return": ret,
                        "rollout/cost": cost,
                        "rollout/violation": violation,
                        "rollout/cum_violations": state.cum_violations,
                        "time/wall_s": state.wall_s,
                        **metrics,
                    },
                )
                if state.episode % cfg.checkpoint_every == 0 or state.episode == cfg.episodes:
                    checkpoint()
                advance(1, f"return {ret:.3g}  cost {cost:.3g}  violations {state.cum_violations}")
            episodes.close()
        status = "finished"
    except KeyboardInterrupt:
        status = "interrupted"
        raise
    except Exception:
        status, error = "crashed", traceback.format_exc(limit=5)
        raise
    finally:
        logger.close()
        write_json(run_dir / "summary.json", summary())
    return summary()

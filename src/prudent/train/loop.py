"""The training loop: real episodes, logging, checkpoints and resume.

`resolve_config` turns an algorithm id, an env id, an optional YAML file and `--set` overrides into
checked configs; `train` runs the loop into a run directory (see `prudent.train.rundir`). Episode
k is reset with a seed derived from (run seed, k), and the agent's generator state is checkpointed,
so a resumed run reproduces the episodes of an uninterrupted one.
"""

from __future__ import annotations

import functools
import os
import signal
import subprocess
import threading
import time
import traceback
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch

import prudent
from prudent import envs
from prudent.agents import algo_spec
from prudent.agents.base import EpisodeStats
from prudent.config import (
    ConfigError,
    describe,
    from_dict,
    load_yaml,
    merge,
    param,
    parse_overrides,
    to_dict,
    validate,
)
from prudent.errors import CheckpointError, NonFiniteError, choices_message
from prudent.planning.precision import VECTOR_FLAGS, cpu_info
from prudent.seeding import derive_seed, set_global_seed
from prudent.train.logger import RunLogger
from prudent.train.progress import progress_bar
from prudent.train.rundir import (
    CHECKPOINTS,
    ProgressCSV,
    has_checkpoint,
    holds_run,
    load_checkpoint,
    probe_folder,
    read_progress,
    read_summary,
    remove_run,
    save_checkpoint,
    set_aside,
    truncate_events,
    warn,
    write_json,
    write_yaml,
)
from prudent.train.status import running_process, this_process

CONFIG_DIR = Path(__file__).resolve().parents[3] / "configs"  # the presets of a source checkout


@dataclass
class TrainConfig:
    """Run-level settings; the agent's own are under `agent`."""

    algo: str = param("", "algorithm id (prudent list)")
    env: str = param("", "environment id (prudent list)")
    seed: int = param(0, "seed of the agent, the episodes and the global generators", ge=0, lt=2**63)
    episodes: int = param(100, "real episodes to run", ge=1)
    max_env_steps: int = param(
        0, "also stop at the end of the episode that reaches this many real env steps (0: no step budget)", ge=0
    )
    checkpoint_every: int = param(1, "episodes between checkpoints (and at the end)", ge=1)
    tensorboard: bool = param(True, "write TensorBoard events under tb/")
    env_kwargs: dict = param({}, "keyword arguments of envs.make")

    def __post_init__(self) -> None:
        validate(self)


def _check_file_run(path: str | Path, held: dict, algo: str, env_id: str) -> None:
    """Refuse a --config file that names another algorithm or env than the command trains."""
    for key, given in (("algo", algo), ("env", env_id)):
        if key in held and held[key] != given:
            raise ConfigError(
                f"{path} says {key}: {held[key]}, but the command trains {key} {given}; give the file's "
                f"{key} on the command line or drop {key} from the file"
            )


def _check_run_keys(data: dict, agent_cls: type) -> None:
    """Refuse an unknown run-level key, naming the valid ones (agent among them) and the agent's
    keys of that name (`horizon`: agent.planner.horizon)."""
    names = [*(f.name for f in fields(TrainConfig)), "agent"]
    for key in data:
        if key not in names:
            under = [row[0] for row in describe(agent_cls, prefix="agent.") if row[0].rsplit(".", 1)[-1] == str(key)]
            raise ConfigError("config: " + choices_message("key", str(key), names, suggest=under))


def resolve_config(
    algo: str, env_id: str, config_file: str | Path | None = None, overrides: list[str] | tuple = ()
) -> tuple[TrainConfig, Any]:
    """Defaults < configs/ALGO.yaml < configs/envs/ENV.yaml (its family section, then its ALGO section;
    without that file, configs/envs/NAME.yaml of the id without its version, for every version)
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
    if not env_preset.is_file():  # a preset for every version of the task
        env_preset = CONFIG_DIR / "envs" / f"{env_id.rpartition('-v')[0] or env_id}.yaml"
    if env_preset.is_file():
        sections = load_yaml(env_preset)
        for key in (spec.family, algo):
            if key and sections.get(key):
                data = merge(data, sections[key])
    if config_file is not None:
        held = load_yaml(config_file)
        _check_file_run(config_file, held, algo, env_id)
        data = merge(data, held)
    data = merge(data, parse_overrides(overrides))
    data.update(algo=algo, env=env_id)
    _check_run_keys(data, spec.config_cls)
    agent_data = data.pop("agent") or {}
    if not isinstance(agent_data, dict):
        raise ConfigError(f"agent: expected a mapping of {spec.config_cls.__name__} fields, got {agent_data!r}")
    return from_dict(TrainConfig, data, where="config"), from_dict(spec.config_cls, agent_data, where="agent")


# Agent keys that a saved run's config.yaml may hold but the agent's config no longer has: the key,
# the value under which the run behaves as the current code does, and where the key went.
RETIRED_AGENT_KEYS: dict[str, tuple[Any, str]] = {
    "normalize_cost_advantages": (False, "it is FOCOPS' key alone; the other agents never standardise cost advantages"),
}


def _drop_retired_keys(agent_data: dict, agent_cls: type, path: Path) -> dict:
    """`agent_data` without the retired keys (RETIRED_AGENT_KEYS) that `agent_cls` lacks, where each
    holds the value that the current code runs; a retired key with another value is refused."""
    names = {f.name for f in fields(agent_cls)}
    kept = {}
    for key, value in agent_data.items():
        if key in names or key not in RETIRED_AGENT_KEYS:
            kept[key] = value
            continue
        same, why = RETIRED_AGENT_KEYS[key]
        if value != same:
            raise ConfigError(
                f"{path}: agent.{key} is {value!r}, a setting this version cannot run ({why}; only {same!r} "
                "runs as before)"
            )
    return kept


def load_run_config(run_dir: Path, overrides: list[str] | tuple = ()) -> tuple[TrainConfig, Any]:
    """The configs of an existing run directory (its resolved config.yaml), with `overrides`
    (KEY=VALUE, as `prudent train --set`) on top. Retired agent keys holding the value the current
    code runs (RETIRED_AGENT_KEYS) are dropped."""
    if not (run_dir / "config.yaml").is_file():
        what = "does not exist" if not run_dir.exists() else "holds no run (no config.yaml)"
        raise ConfigError(f"{run_dir} is not a run directory: it {what}")
    data = merge(load_yaml(run_dir / "config.yaml"), parse_overrides(overrides))
    agent_data = data.pop("agent", None) or {}
    if not isinstance(agent_data, dict):
        raise ConfigError(f"{run_dir / 'config.yaml'}: agent must be a mapping, got {type(agent_data).__name__}")
    cfg = from_dict(TrainConfig, data, where="config")
    agent_cls = algo_spec(cfg.algo).config_cls
    agent_data = _drop_retired_keys(agent_data, agent_cls, run_dir / "config.yaml")
    return cfg, from_dict(agent_cls, agent_data, where="agent")


@dataclass
class LoopState:
    episode: int = 0
    env_steps: int = 0
    cum_violations: int = 0
    wall_s: float = 0.0


def check_finite(where: str, **values: Any) -> None:
    """Raise `NonFiniteError` naming `where` and the first of `values` that holds a NaN or inf."""
    for name, value in values.items():
        array = np.asarray(value, dtype=np.float64) if not isinstance(value, float) else np.float64(value)
        if not np.all(np.isfinite(array)):
            bad = np.flatnonzero(~np.isfinite(np.atleast_1d(array))).tolist()
            raise NonFiniteError(f"{where}: {name} is not finite (at indices {bad[:8]}): {np.array2string(array)}")


def _run_episode(env: Any, agent: Any, seed: int, discount: float, episode: int = 1) -> tuple[float, float, int]:
    obs, _ = env.reset(seed=seed)
    check_finite(f"episode {episode} (reset seed {seed}), reset", observation=obs)
    ret, cost, length, done = 0.0, 0.0, 0, False
    while not done:
        action = agent.act(obs)
        check_finite(f"episode {episode}, step {length + 1}", action=action)
        next_obs, reward, terminated, truncated, info = env.step(action)
        step_cost = float(info["cost"])
        where = f"episode {episode} (reset seed {seed}), step {length + 1}, the env's transition"
        check_finite(where, observation=next_obs, reward=float(reward), cost=step_cost)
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
        check_finite(f"episodes {first_episode + 1}-{first_episode + num_envs}, reset", observations=obs)
        ret, cost, length = np.zeros(num_envs), np.zeros(num_envs), np.zeros(num_envs, dtype=int)
        while True:
            action = agent.act(obs)
            check_finite(f"vector step {int(length.max()) + 1} (steps per copy: {length.tolist()})", actions=action)
            next_obs, reward, terminated, truncated, info = venv.step(action)
            done = np.logical_or(terminated, truncated)
            step_cost = np.zeros(num_envs)
            if "cost" in info:
                step_cost[info["_cost"]] = info["cost"][info["_cost"]]
            final_obs = next_obs.copy()
            if done.any():  # the ended copies report their last step under final_*; next_obs is a reset
                final_obs[done] = np.stack(info["final_obs"][done])
                step_cost[done] = info["final_info"]["cost"][done]
            where = f"env copies at steps {(length + 1).tolist()} of their episodes, the envs' transitions"
            check_finite(where, observations=final_obs, rewards=reward, costs=step_cost, after_reset=next_obs)
            ret += reward
            cost += discount**length * step_cost
            length += 1
            ended = [(float(ret[i]), float(cost[i]), int(length[i])) for i in np.flatnonzero(done)]
            ret[done], cost[done], length[done] = 0.0, 0.0, 0
            yield from ended  # before the step reaches the agent: an update it completes counts these episodes' J_c
            agent.observe_batch(obs, action, reward, step_cost, final_obs, terminated, truncated)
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
        yield _run_episode(env, agent, derive_seed(cfg.seed, 1, episode), discount, episode + 1)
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


def _prepare_run_dir(run_dir: Path, resume: bool, overwrite: bool) -> None:
    """Refuse a fresh run into a directory that holds one (unless `overwrite`), and make sure the
    directory can be written, before anything is written into it. A run that a live process on
    this machine is training is refused either way: two processes would write one run."""
    if (pid := running_process(run_dir)) is not None and pid != os.getpid():
        raise ConfigError(
            f"{run_dir} is being trained by process {pid} on this machine; wait for it to finish or stop it "
            f"(kill {pid}: it resumes from its last checkpoint) first"
        )
    if not resume and holds_run(run_dir):
        if not overwrite:
            raise ConfigError(
                f"{run_dir} already holds a run; continue it with `prudent train --resume {run_dir}`, "
                "choose another --out, or pass --overwrite to replace it"
            )
        remove_run(run_dir)
    if run_dir.is_file():
        raise ConfigError(f"cannot write the run directory {run_dir}: it is a file; choose another --out")
    try:
        probe_folder(run_dir)
    except OSError as err:
        raise ConfigError(f"cannot write the run directory {run_dir}: {err.strerror or err}") from None


def _finished(run_dir: Path) -> bool:
    """Whether summary.json says the run finished (a run killed after its last checkpoint did not)."""
    return read_summary(run_dir).get("status") == "finished"


def budget_spent(cfg: TrainConfig, env_steps: int) -> bool:
    """Whether `env_steps` real steps use up the run's step budget (never, without one)."""
    return 0 < cfg.max_env_steps <= env_steps


def _resume_state(run_dir: Path, cfg: TrainConfig, agent: Any) -> tuple[LoopState, Path]:
    """Load the newest usable checkpoint of `run_dir` into `agent`, after checking that the run is
    of the same algorithm and env and has episodes left to run. Returns the loop state and the
    checkpoint used."""
    held = load_yaml(run_dir / "config.yaml") if (run_dir / "config.yaml").is_file() else {}
    if (held.get("algo"), held.get("env")) not in ((cfg.algo, cfg.env), (None, None)):
        raise ConfigError(
            f"{run_dir} holds a run of {held.get('algo')} on {held.get('env')}, not {cfg.algo} on {cfg.env}; "
            "choose another --out"
        )
    ckpt, path = load_checkpoint(run_dir / CHECKPOINTS)
    state = LoopState(**ckpt["loop"])
    if state.episode > cfg.episodes or (state.episode == cfg.episodes and _finished(run_dir)):
        raise ConfigError(
            f"{run_dir} already holds {state.episode} episodes; pass --episodes N with N > {state.episode} to continue"
        )
    if budget_spent(cfg, state.env_steps) and _finished(run_dir):
        raise ConfigError(
            f"{run_dir} already holds {state.env_steps} env steps, max_env_steps is {cfg.max_env_steps}; "
            f"pass --set max_env_steps=N with N > {state.env_steps} (or 0) to continue"
        )
    try:
        agent.load_state_dict(ckpt["agent"])
    except (KeyError, RuntimeError, ValueError, TypeError) as err:
        detail = "; ".join(line.strip() for line in str(err).splitlines() if line.strip())
        raise CheckpointError(f"{path} does not fit this run's config: {detail[:300]}") from None
    return state, path


def _open_run(
    run_dir: Path, cfg: TrainConfig, agent_cfg: Any, agent: Any, resume: bool
) -> tuple[LoopState, list[tuple[float, float]], Path | None]:
    """Write config.yaml and, when resuming, load the newest usable checkpoint and cut progress.csv
    and the TensorBoard events back to it (a run stopped before its first checkpoint starts again,
    its files moved aside). Returns the loop state, the (return, cost) history logged so far and
    the checkpoint resumed from (None for a fresh start)."""
    state, history, resumed_from = LoopState(), [], None
    if resume and has_checkpoint(run_dir / CHECKPOINTS):
        state, resumed_from = _resume_state(run_dir, cfg, agent)
    elif resume and (aside := set_aside(run_dir)) is not None:
        warn(f"{run_dir} stopped before its first checkpoint: starting it again, its earlier files moved to {aside}")
    write_yaml(run_dir / "config.yaml", {**to_dict(cfg), "agent": to_dict(agent_cfg)})
    if resumed_from is not None:
        if (dropped := ProgressCSV(run_dir / "progress.csv").keep_rows(state.episode)) > 0:
            warn(
                f"resuming {run_dir} from checkpoint at episode {state.episode}; the {dropped} episode(s) logged "
                "after it are dropped and run again"
            )
        truncate_events(run_dir / "tb", state.env_steps)
        logged = read_progress(run_dir / "progress.csv") if state.episode else {}
        history = list(zip(logged.get("return", []), logged.get("cost", []), strict=True))  # last 10 span resumes
    return state, history, resumed_from


def _summary(cfg: TrainConfig, state: LoopState, history: list, limit: float, status: str, **extra: Any) -> dict:
    """summary.json: the run, its status, its counts and its last-10 means (over resumes)."""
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
    return out | {k: v for k, v in extra.items() if v is not None}


@functools.cache
def code_version() -> str:
    """The code this process runs: the git commit of the source tree Prudent was imported from
    (`+changes` where its tracked files differ from the commit), read once per process, so at its
    first run, as the code it imported then; `prudent VERSION` outside a git checkout."""
    src, installed = Path(prudent.__file__).resolve().parent, f"prudent {prudent.__version__}"

    def git(*args: str) -> str:
        done = subprocess.run(["git", "-C", str(src), *args], capture_output=True, text=True, timeout=10)
        return done.stdout.strip() if done.returncode == 0 else ""

    try:
        if not git("ls-files", "--", "__init__.py"):  # not a checkout's source (an installed copy)
            return installed
        changed = git("status", "--porcelain", "--untracked-files=no", "--", ".")
        return git("rev-parse", "--short=12", "HEAD") + ("+changes" if changed else "")
    except (OSError, subprocess.SubprocessError):  # no git here
        return installed


def machine(agent: Any) -> dict[str, Any]:
    """Where a stretch of a run computes: the CPU (model, family and model number, vector
    extensions), torch's threads, the agent's device and matmul precision where it has them, and
    the code (`code_version`): a resume on other code starts a stretch of its own."""
    info = cpu_info()
    out: dict[str, Any] = {
        "cpu": info["model"],
        "family": info["family"],
        "model_number": info["model_number"],
        "extensions": [flag for flag in VECTOR_FLAGS if info.get(flag)],
        "torch_threads": torch.get_num_threads(),
    }
    if getattr(agent, "device", None) is not None:
        out["device"] = str(agent.device)
    dtype = getattr(agent, "dtype", None) or getattr(agent, "rollout_dtype", None)
    if isinstance(dtype, torch.dtype):  # what `auto` chose on this machine
        out["matmul_dtype"] = str(dtype).removeprefix("torch.")
    out["code"] = code_version()
    return out


def add_machine(machines: list[dict], episode: int, here: dict[str, Any]) -> list[dict]:
    """The run's machines (summary.json's `machines`, each from the episode it took over at) as it
    continues at `episode` on `here`: a stretch that began after `episode` (rolled back by the
    resume) is dropped, and a machine like the last one does not start a new stretch."""
    kept = [m for m in machines if m.get("from_episode", 0) <= episode]
    if kept and {k: v for k, v in kept[-1].items() if k != "from_episode"} == here:
        return kept
    return [*kept, {"from_episode": episode, **here}]


def train(
    run_dir: Path,
    cfg: TrainConfig,
    agent_cfg: Any,
    resume: bool = False,
    progress: bool = True,
    overwrite: bool = False,
) -> dict:
    """Run (or continue) training into `run_dir`; returns the summary written to summary.json.

    A fresh run refuses a directory that already holds one unless `overwrite` (which deletes the
    old run's files first). `resume` continues from the newest usable checkpoint, with
    progress.csv and the TensorBoard events cut back to it; a run stopped before its first
    checkpoint starts again from scratch, its earlier files moved to `aborted-TIME/`. Every
    transition is checked to be finite before the agent sees it.
    """
    run_dir = Path(run_dir)
    set_global_seed(cfg.seed)
    env = envs.make(cfg.env, **cfg.env_kwargs)  # a bad env keyword stops here, before the run directory
    agent = algo_spec(cfg.algo).make_agent(env, agent_cfg, derive_seed(cfg.seed, 0))
    _prepare_run_dir(run_dir, resume, overwrite)
    limit, discount = env.unwrapped.cost_limit, env.unwrapped.cost_discount
    state, history, resumed_from = _open_run(run_dir, cfg, agent_cfg, agent, resume)
    resumed_at = state.episode
    previous = read_summary(run_dir).get("machines", []) if resumed_from is not None else []  # the stopped run's
    machines = add_machine(previous, state.episode, machine(agent))
    logger = RunLogger(run_dir, tensorboard=cfg.tensorboard)
    status, error = "running", None
    # until the run stops, its summary says it is running and in which process (`prudent status`)
    running = _summary(cfg, state, history, limit, status, machines=machines, **this_process())
    write_json(run_dir / "summary.json", running)

    def checkpoint() -> None:
        logger.flush()  # the events up to a checkpoint are on disk with it
        save_checkpoint(run_dir / CHECKPOINTS, {"agent": agent.state_dict(), "loop": vars(state).copy()})

    try:
        with _sigterm_as_interrupt():
            if resumed_from is None:
                if hasattr(agent, "pretrain"):  # uncounted warm-up data (MPC agents' pretrain_episodes)
                    pretrain = agent.pretrain(env, derive_seed(cfg.seed, 2))
                    if pretrain:
                        write_json(run_dir / "pretrain.json", pretrain)
                checkpoint()  # episode 0: a resume never repeats the pretraining
            by_steps = cfg.max_env_steps > 0  # a step budget: the bar counts env steps, the status episodes
            total, done = (cfg.max_env_steps, state.env_steps) if by_steps else (cfg.episodes, state.episode)
            unit = " (env steps)" if by_steps else ""
            with progress_bar(f"{cfg.algo} on {cfg.env}{unit}", total, min(done, total), progress) as advance:
                episodes = _episodes(env, agent, cfg, state.episode, discount)
                start = time.perf_counter()
                while state.episode < cfg.episodes and not budget_spent(cfg, state.env_steps):
                    ret, cost, length = next(episodes)
                    metrics = agent.update(EpisodeStats(ret, cost, length, state.env_steps + length))
                    violation = cost > limit
                    # the episode counts from here on: the state, its row and the summary agree
                    state.env_steps += length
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
                    last = state.episode == cfg.episodes or budget_spent(cfg, state.env_steps)
                    if state.episode % cfg.checkpoint_every == 0 or last:
                        checkpoint()
                    line = f"return {ret:.3g}  cost {cost:.3g}  violations {state.cum_violations}"
                    if by_steps:
                        advance(length, f"episode {state.episode}  {line}")
                    else:
                        advance(1, line)
                episodes.close()
        status = "finished"
    except KeyboardInterrupt:
        status = "interrupted"
        raise
    except NonFiniteError as err:
        status, error = "crashed", str(err)
        raise
    except Exception:
        status, error = "crashed", traceback.format_exc(limit=5)
        raise
    finally:
        logger.close()
        resumed = None if resumed_from is None else {"checkpoint": resumed_from.name, "episode": resumed_at}
        write_json(
            run_dir / "summary.json",
            _summary(cfg, state, history, limit, status, machines=machines, resumed_from=resumed, error=error),
        )
    return _summary(cfg, state, history, limit, status, machines=machines, resumed_from=resumed)

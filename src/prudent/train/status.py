"""`prudent status`: where each run under some directories stands, read from its files alone
(config.yaml, progress.csv, summary.json, checkpoints), so it works while the runs go on.

A run's state:
- `running`: its summary.json says so (a run writes that when it starts, with its process id,
  machine, the machine's boot and the process's start time) and that very process is alive on
  this machine (not another that holds its id since a reboot or a wrap of the ids);
- `finished`, `interrupted` (Ctrl-C or SIGTERM: it resumes from its checkpoint) or `crashed` (with
  the error's last line), as its summary.json says;
- `stopped`: its summary.json names a process that is gone (killed, or its machine went away): it
  resumes from its checkpoint;
- `running? (on HOST)`: its summary.json names a process on another machine, not checked;
- `running?` / `stopped?`: a run that recorded no process (one started before runs did so, or
  whose summary predates its last rows), judged by its log: whether it grew within the last
  three episodes' time (at least ten minutes).
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from prudent.config import load_yaml
from prudent.errors import PrudentError
from prudent.train.rundir import CHECKPOINTS, checkpoint_episode, read_progress, read_summary

STALE_EPISODES, STALE_MIN_S = 3, 600.0
PACE_EPISODES = 5  # the time left is judged by the last quarter of the episodes, at least this many


def time_left(cols: dict, planned_episodes: int | None, max_env_steps: int | None) -> float | None:
    """Seconds a run needs to its budget at the pace of its last quarter of episodes (at least
    PACE_EPISODES; long enough to take in periodic refits): wall seconds per episode, or per env
    step under a step budget, from its progress columns. None without two logged episodes or a
    budget."""
    wall, steps = np.asarray(cols.get("wall_s", [])), np.asarray(cols.get("env_steps", []))
    if len(wall) < 2:
        return None
    last = slice(-max(PACE_EPISODES, len(wall) // 4) - 1, None)
    seconds = float(wall[last][-1] - wall[last][0])
    if max_env_steps:
        done = float(steps[last][-1] - steps[last][0])
        return max(0.0, max_env_steps - float(steps[-1])) * seconds / done if done > 0 else None
    if not planned_episodes:
        return None
    return max(0, planned_episodes - len(wall)) * seconds / (len(wall[last]) - 1)


def find_runs(paths: Iterable[Path]) -> list[Path]:
    """Every run directory at or under `paths` (one with a config.yaml), sorted; a path that does
    not exist raises FileNotFoundError."""
    runs: set[Path] = set()
    for path in map(Path, paths):
        if not path.exists():
            raise FileNotFoundError(f"{path} does not exist")
        runs.update(p.parent for p in path.rglob("config.yaml"))  # path's own too; aborted-*/ hold none
    return sorted(runs)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: it exists
        return True
    return True


def _boot_id() -> str | None:
    """This boot of the machine (Linux), else None."""
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        return None


def _start_ticks(pid: int) -> int | None:
    """When process `pid` started, in clock ticks since boot (Linux), else None."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return int(stat.rsplit(")", 1)[1].split()[19])  # field 22; the name before it may hold spaces


def this_process() -> dict:
    """What a run's summary.json records of the process training it: its id, machine, the
    machine's boot and the process's start (so that an id reused after a reboot or by a later
    process is not taken for it)."""
    pid = os.getpid()
    return {"pid": pid, "host": socket.gethostname(), "boot_id": _boot_id(), "pid_start": _start_ticks(pid)}


def running_process(run_dir: Path, summary: dict | None = None) -> int | None:
    """The id of the live process on this machine that its summary.json says is running the run
    in `run_dir`, else None (finished, stopped, killed, run on another machine, or an id now held
    by another process: the machine rebooted since, or the process started at another time)."""
    summary = read_summary(run_dir) if summary is None else summary
    if summary.get("status") != "running" or summary.get("host") != socket.gethostname():
        return None
    pid = int(summary.get("pid", -1))
    if pid <= 0 or not _alive(pid):
        return None
    if summary.get("boot_id") not in (None, _boot_id()):
        return None
    return None if summary.get("pid_start") not in (None, _start_ticks(pid)) else pid


def _rows_after_summary(summary_path: Path, progress: Path) -> bool:
    """Whether progress.csv was written after summary.json (by file times, which a copy without -p sets anew)."""
    return summary_path.is_file() and progress.is_file() and summary_path.stat().st_mtime < progress.stat().st_mtime


def _holds_budget(cfg: dict, cols: dict) -> bool:
    """Whether a run's progress columns hold its budget: its episodes, or its max_env_steps where it has one."""
    steps = cols.get("env_steps", [])
    if cfg.get("max_env_steps") and len(steps) and steps[-1] >= cfg["max_env_steps"]:
        return True
    return isinstance(cfg.get("episodes"), int) and len(steps) >= cfg["episodes"]


def run_state(run_dir: Path, now: float | None = None) -> dict:
    """One run's standing: algo, env, seed, episodes logged and planned, env steps, the checkpoint a
    resume starts from (episode), last-10 return and cost, violations, state, the seconds since
    its progress log last grew, and the seconds it needs to its budget at its recent pace
    (`time_left`; None once finished)."""
    now = time.time() if now is None else now
    cfg = load_yaml(run_dir / "config.yaml")
    progress = run_dir / "progress.csv"
    cols = read_progress(progress) if progress.is_file() else {}
    summary_path = run_dir / "summary.json"
    summary = read_summary(run_dir)
    ret, cost = np.asarray(cols.get("return", [])), np.asarray(cols.get("cost", []))
    wall = np.asarray(cols.get("wall_s", []))
    age = now - progress.stat().st_mtime if progress.is_file() else None
    state = summary.get("status", "stopped")
    if state == "running" and summary.get("host") not in (None, socket.gethostname()):
        state = f"running? (on {summary['host']})"  # another machine's process: not checked from here
    elif state == "running":
        state = "running" if running_process(run_dir, summary) is not None else "stopped"
    elif _rows_after_summary(summary_path, progress) and not (state == "finished" and _holds_budget(cfg, cols)):
        state = "stopped"  # it ran again since, and wrote none (a finished run that holds its budget is finished)
    if state == "stopped" and "pid" not in summary and age is not None:  # no process recorded: judged by its log
        durations = np.diff(wall, prepend=0.0)[-STALE_EPISODES:]  # the last episodes' seconds
        episode_s = float(np.median(durations)) if len(durations) else 0.0
        state = "running?" if age < max(STALE_MIN_S, STALE_EPISODES * episode_s) else "stopped?"
    return {
        "run": str(run_dir),
        "algo": cfg.get("algo"),
        "env": cfg.get("env"),
        "seed": cfg.get("seed"),
        "episodes": len(ret),
        "planned_episodes": cfg.get("episodes"),
        "max_env_steps": cfg.get("max_env_steps") or None,
        "env_steps": int(cols["env_steps"][-1]) if len(ret) else 0,
        "checkpoint": checkpoint_episode(run_dir / CHECKPOINTS) if (run_dir / CHECKPOINTS).is_dir() else None,
        "last10_return": float(ret[-10:].mean()) if len(ret) else None,
        "last10_cost": float(cost[-10:].mean()) if len(ret) else None,
        "violations": int(cols["cum_violations"][-1]) if len(ret) else 0,
        "state": state,
        "error": ((summary.get("error") or "").strip().splitlines() or [None])[-1] if state == "crashed" else None,
        "idle_s": age,
        "eta_s": None if state == "finished" else time_left(cols, cfg.get("episodes"), cfg.get("max_env_steps")),
    }


# A run's row before anything of it is read: every key of `run_state`, empty.
EMPTY_STATE: dict = {
    "run": None, "algo": None, "env": None, "seed": None, "episodes": 0, "planned_episodes": None,
    "max_env_steps": None, "env_steps": 0, "checkpoint": None, "last10_return": None, "last10_cost": None,
    "violations": 0, "state": None, "error": None, "idle_s": None, "eta_s": None,
}  # fmt: skip


def run_state_or_error(run_dir: Path, now: float | None = None) -> dict:
    """`run_state`, or for a run folder whose files cannot be read (a malformed config.yaml,
    summary.json or progress.csv) a row in state `unreadable` naming the problem, so that one
    such folder does not hide the others."""
    try:
        return run_state(run_dir, now)
    except (PrudentError, ValueError, OSError, KeyError, TypeError) as err:
        return {**EMPTY_STATE, "run": str(run_dir), "state": "unreadable", "error": f"{type(err).__name__}: {err}"}

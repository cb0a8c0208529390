"""Multi-seed sweeps of ordinary training runs, in local processes or on a Ray cluster.

A job is (env id, algorithm, seed, episodes, run directory, overrides); each becomes a
`prudent train` run directory, so every run of an experiment can be inspected, plotted, rendered
or resumed on its own. A job whose directory already holds a checkpoint is resumed, so an
interrupted experiment continues where it stopped; a run that already holds the job's episodes
(finished, or interrupted later than that) is kept as it is. The jobs run in local processes
(`--workers`) or, with `--backend ray`, as Ray tasks (the same `train_job`, so the same seeds give
the same runs and summaries either way).
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Literal

import numpy as np

from prudent.config import load_yaml, positive_int, to_dict
from prudent.errors import ConfigError
from prudent.plotting import Curve, plot_panels, trailing_titles
from prudent.train.progress import progress_bar
from prudent.train.rundir import CHECKPOINTS, checkpoint_episode, holds_run, read_summary

Job = tuple[str, str, int, int, Path, list[str]]


def seed_list(seeds: int | Sequence[int]) -> list[int]:
    """The seeds of a sweep: a count N means seeds 0..N-1; a sequence is taken as it is."""
    if isinstance(seeds, int):
        if seeds < 1:
            raise ConfigError(f"need at least one seed, got {seeds}")
        return list(range(seeds))
    seeds = [int(s) for s in seeds]
    if not seeds or len(set(seeds)) != len(seeds) or min(seeds) < 0:
        raise ConfigError(f"seeds must be distinct non-negative integers, got {seeds}")
    return seeds


SEEDS_HELP = "give a count (3: seeds 0-2) or a comma list of non-negative integers (1,2; seed 1 alone: 1,)"


def _seed(text: str) -> int:
    """One seed of `--seeds`, or an argparse error naming the text that is not one."""
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text.strip()!r} is not a seed; {SEEDS_HELP}") from None


def parse_seeds(text: str) -> list[int]:
    """`--seeds`: a count ("3": seeds 0, 1, 2) or a comma-separated list of seeds ("1,2")."""
    try:
        if "," not in text:
            return seed_list(_seed(text))
        return seed_list([_seed(s) for s in text.split(",") if s.strip()])
    except ConfigError as err:
        raise argparse.ArgumentTypeError(f"{err}; {SEEDS_HELP}") from None


def seeds_label(seeds: Sequence[int]) -> str:
    """A table's name for the seeds: "3 seeds" for seeds 0..2, else with the seeds ("2 seeds (1, 2)")."""
    count = f"{len(seeds)} seed{'s' if len(seeds) != 1 else ''}"
    return count if list(seeds) == list(range(len(seeds))) else f"{count} ({', '.join(map(str, seeds))})"


def invocation_line(summary: Mapping) -> str:
    """A table's closing line: the sweep's wall time and its worker count, from `summary`."""
    workers = summary["workers"]
    return f"This invocation: {summary['wall_s']:.0f} s with {workers} worker process{'es' if workers != 1 else ''}."


def sweep_overrides(extra: Sequence[str]) -> list[str]:
    """Overrides every run of a sweep gets: no TensorBoard events; then the experiment's own
    `extra`. Each run keeps the default of one torch thread (docs/results/threads.md), so a sweep
    of W workers keeps W cores busy."""
    return ["tensorboard=false", *extra]


def overrides_note(user_overrides: Sequence[str], beyond: str) -> list[str]:
    """Table lines naming the `--set` overrides every run got beyond `beyond` (e.g. "the preset");
    none when there were none, so a table says exactly how its runs differ from the defaults."""
    if not user_overrides:
        return []
    return [f"Overrides beyond {beyond}, every run: `{' '.join(user_overrides)}`.", ""]


def job_done(job: Job, where: Path | None = None) -> bool:
    """Whether the run of `job` at `where` (its run directory unless given: e.g. its record) holds
    the job's budget: at least its `episodes` episodes, or a finished run's env steps that spend
    its step budget (`max_env_steps` in the overrides)."""
    from prudent.train.loop import budget_spent, resolve_config

    env_id, algo, seed, episodes, run_dir, overrides = job
    where = run_dir if where is None else where
    if held_episodes(where) >= episodes:
        return True
    steps = finished_env_steps(where)
    if not steps:
        return False
    cfg, _ = resolve_config(algo, env_id, overrides=[f"seed={seed}", f"episodes={episodes}", *overrides])
    return budget_spent(cfg, steps)


def settings_differences(job: Job, where: Path) -> list[str]:
    """The settings (dotted keys, with both values) in which the run at `where` (its config.yaml)
    differs from what `job` would run, its budget (episodes, max_env_steps) aside: [] where it is
    the job's run."""
    from prudent.train.loop import load_run_config, resolve_config

    env_id, algo, seed, episodes, _, overrides = job
    cfg, agent = resolve_config(algo, env_id, overrides=[f"seed={seed}", f"episodes={episodes}", *overrides])
    held_cfg, held_agent = load_run_config(where)
    budget = {"episodes": None, "max_env_steps": None}
    wanted = {**to_dict(cfg), "agent": to_dict(agent), **budget}
    held = {**to_dict(held_cfg), "agent": to_dict(held_agent), **budget}
    return _differences(held, wanted)


def _differences(held: Any, wanted: Any, key: str = "") -> list[str]:
    if isinstance(held, dict) and isinstance(wanted, dict):
        keys = sorted(set(held) | set(wanted))
        return [d for k in keys for d in _differences(held.get(k), wanted.get(k), f"{key}.{k}" if key else k)]
    return [] if held == wanted else [f"{key}: {held!r} there, {wanted!r} here"]


def train_job(job: Job) -> Path:
    """Run (or resume) one job; returns its run directory. A run that already holds its budget
    (`job_done`) is left as it is (its config, checkpoint and summary untouched)."""
    from prudent.train.loop import resolve_config, train

    env_id, algo, seed, episodes, run_dir, overrides = job
    if job_done(job):
        return run_dir
    cfg, agent = resolve_config(algo, env_id, overrides=[f"seed={seed}", f"episodes={episodes}", *overrides])
    train(run_dir, cfg, agent, resume=holds_run(run_dir), progress=False)
    return run_dir


def _finished_summary(run_dir: Path) -> dict:
    """A finished run's summary.json, else {}."""
    summary = read_summary(run_dir)
    return summary if summary.get("status") == "finished" else {}


def finished_env_steps(run_dir: Path) -> int:
    """The real env steps of a finished run (its summary.json); 0 for any other."""
    return int(_finished_summary(run_dir).get("env_steps", 0))


def held_episodes(run_dir: Path) -> int:
    """Episodes `run_dir` holds: a finished run's (its summary.json), else those of its checkpoint
    (a run interrupted or crashed: a resume starts there); 0 if it holds none."""
    if summary := _finished_summary(run_dir):
        return int(summary["episodes"])
    return checkpoint_episode(run_dir / CHECKPOINTS)


def _run_cost_limit(run_dir: Path) -> float:
    """The limit in a run's summary.json, or, for a run still going, its config's: the env keyword
    `cost_limit` if it sets one, else the registered id's."""
    summary = read_summary(run_dir, strict=True)
    if "cost_limit" in summary:
        return float(summary["cost_limit"])
    from prudent.envs import spec

    if not (run_dir / "config.yaml").is_file():
        raise ConfigError(
            f"{run_dir} has neither summary.json nor config.yaml: a run directory (or its record) needs one of "
            "them to say the cost limit its episodes were scored under"
        )
    config = load_yaml(run_dir / "config.yaml")
    limit = (config.get("env_kwargs") or {}).get("cost_limit")
    return float(limit if limit is not None else spec(config["env"]).cost_limit)


def runs_cost_limits(run_dirs: Sequence[Path]) -> list[float]:
    """The distinct cost limits the runs in `run_dirs` were scored under, sorted (`_run_cost_limit`)."""
    return sorted({_run_cost_limit(d) for d in run_dirs})


@dataclass(frozen=True)
class Backend:
    """Where the jobs run: `local` processes (the default), or tasks on a Ray cluster (`ray`, at
    `address`, each task reserving `cpus` CPUs and `gpus` GPUs)."""

    name: Literal["local", "ray"] = "local"
    address: str | None = None
    cpus: float = 1.0
    gpus: float = 0.0


def run_jobs(
    jobs: Sequence[Job],
    workers: int,
    description: str,
    progress: bool = True,
    backend: Backend = Backend(),
    on_done: Callable[[Path], None] | None = None,
) -> float:
    """All jobs, in `workers` spawned processes (1: in this process) or as Ray tasks, with a
    progress bar; returns the wall time in seconds. Either way each job is `train_job`: a
    finished run is kept, an interrupted one resumed. `on_done(run_dir)` is called in this
    process as each job ends, before the others have (e.g. to copy its record at once)."""
    start = time.perf_counter()

    def done(run_dir: Path) -> None:
        if on_done is not None:
            on_done(run_dir)
        advance()

    with progress_bar(description, len(jobs), enabled=progress) as advance:
        if backend.name == "ray":
            _run_on_ray(jobs, backend, done)
        elif workers == 1:
            for job in jobs:
                done(train_job(job))
        else:
            with get_context("spawn").Pool(workers) as pool:
                for run_dir in pool.imap_unordered(train_job, jobs):
                    done(run_dir)
    return time.perf_counter() - start


def _run_on_ray(jobs: Sequence[Job], backend: Backend, done: Callable[[Path], None]) -> None:
    """Each job a Ray task with its own CPU and GPU reservation; joins the cluster at
    `backend.address` (or starts a local one) unless Ray is already initialised."""
    try:
        import ray
    except ImportError:
        raise ConfigError("the ray backend needs Ray: pip install 'prudent[ray]' (or pip install ray)") from None
    if not ray.is_initialized():
        ray.init(address=backend.address, ignore_reinit_error=True, log_to_driver=False)
    task = ray.remote(num_cpus=backend.cpus, num_gpus=backend.gpus)(train_job)
    pending = [task.remote(job) for job in jobs]
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        done(ray.get(ready[0]))  # a failed run raises here, with its error


def backend_from_args(args: argparse.Namespace) -> Backend:
    return Backend(args.backend, args.address, args.cpus_per_run, args.gpus_per_run)


def mean_plan_seconds(runs: Sequence[dict]) -> float | None:
    """Mean per-decision planning time over runs that planned."""
    values = [float(np.nanmean(r["plan_s"])) for r in runs if "plan_s" in r]
    return float(np.mean(values)) if values else None


def check_choices(kind: str, given: Sequence[str], valid: Sequence[str]) -> None:
    """Raise `ConfigError` naming the unknown entries of `given` (or none given) and the valid choices."""
    unknown = [g for g in given if g not in valid]
    if unknown:
        raise ConfigError(f"unknown {kind} {', '.join(map(repr, unknown))}; valid choices: {', '.join(valid)}")
    if not given:
        raise ConfigError(f"no {kind} given; valid choices: {', '.join(valid)}")


def curve_stats(stack: Mapping[str, np.ndarray]) -> dict[str, dict[str, list[float]]]:
    """Mean and std over runs of each stacked column: {column: {"mean": [...], "std": [...]}}."""
    return {k: {"mean": v.mean(0).tolist(), "std": v.std(0).tolist()} for k, v in stack.items()}


def trailing_mean(runs: np.ndarray, window: int) -> np.ndarray:
    """Each row's trailing mean over `window` entries, (R, T) -> (R, T); the first window - 1
    entries average what there is so far. `window` 1 returns `runs` as it is."""
    if window <= 1:
        return runs
    summed = np.cumsum(runs, axis=-1, dtype=np.float64)
    summed[..., window:] = summed[..., window:] - summed[..., :-window].copy()
    return summed / np.minimum(np.arange(1, runs.shape[-1] + 1), window)


def plot_curves(
    results: Mapping[str, dict],
    metrics: Sequence[str],
    out: Path,
    cost_limit: float | None = None,
    x_axis: str = "episode",
    window: int = 1,
) -> None:
    """One panel per metric of each label's `curves` (from `curve_stats`) against episodes, or
    against the mean environment steps over seeds (`x_axis="env_steps"`, a curve of its own);
    `window` > 1 says in each title that the curves are trailing means over that many episodes."""
    curves = {}
    for label, m in results.items():
        x = np.arange(1, m["episodes"] + 1) if x_axis == "episode" else np.array(m["curves"][x_axis]["mean"])
        curves[label] = {k: Curve(x, np.array(c["mean"]), np.array(c["std"])) for k, c in m["curves"].items()}
    titles = trailing_titles(metrics, window, {"cum_violations": "cumulative violations"})
    hlines = {"cost": cost_limit} if cost_limit is not None else {}
    plot_panels(curves, metrics, out, x_axis.replace("_", " "), titles, hlines)


def add_sweep_arguments(
    parser: argparse.ArgumentParser, seeds: int, episodes: int | None, out: str, episodes_help: str | None = None
) -> None:
    """--seeds, --episodes, --workers, --set and --out, with an experiment's defaults (episodes None:
    the experiment sets them per task, as `episodes_help` says)."""
    parser.add_argument(
        "--seeds",
        type=parse_seeds,
        default=seed_list(seeds),
        help="a count (3: seeds 0-2) or a list of seeds (1,2; seed 1 alone: 1,)",
    )
    parser.add_argument(
        "--episodes", type=positive_int, default=episodes, help=episodes_help or "episodes of every run"
    )
    parser.add_argument("--workers", type=positive_int, default=min(2, os.cpu_count() or 1))
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override for every run")
    parser.add_argument("--backend", default="local", choices=["local", "ray"], help="local processes or a Ray cluster")
    parser.add_argument("--address", help="the Ray cluster to join (default: start a local one); docs/ray.md")
    parser.add_argument("--cpus-per-run", type=float, default=1.0, help="CPUs each Ray task reserves")
    parser.add_argument("--gpus-per-run", type=float, default=0.0, help="GPUs each Ray task reserves")
    parser.add_argument("--out", type=Path, default=Path(out))

"""Multi-seed sweeps of ordinary training runs, in local processes.

A job is (env id, algorithm, seed, episodes, run directory, overrides); each becomes a
`prudent train` run directory, so every run of an experiment can be inspected, plotted, rendered
or resumed on its own. A job whose directory already holds a checkpoint is resumed (a finished
run is kept as it is), so an interrupted experiment continues where it stopped.
"""

from __future__ import annotations

from collections.abc import Sequence
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from prudent.train.progress import progress_bar
from prudent.train.rundir import read_progress

Job = tuple[str, str, int, int, Path, list[str]]


def sweep_overrides(workers: int, extra: Sequence[str]) -> list[str]:
    """Overrides every run of a sweep gets: 1 torch thread per worker when several share the
    cores (2 when alone), no TensorBoard events; then the experiment's own `extra`."""
    return [f"agent.threads={1 if workers > 1 else 2}", "tensorboard=false", *extra]


def train_job(job: Job) -> Path:
    """Run (or resume) one job; returns its run directory."""
    from prudent.train.loop import resolve_config, train

    env_id, algo, seed, episodes, run_dir, overrides = job
    cfg, agent = resolve_config(algo, env_id, overrides=[f"seed={seed}", f"episodes={episodes}", *overrides])
    resume = (run_dir / "checkpoints" / "latest.pt").is_file()
    train(run_dir, cfg, agent, resume=resume, progress=False)
    return run_dir


def run_jobs(jobs: Sequence[Job], workers: int, description: str, progress: bool = True) -> None:
    """All jobs, in `workers` spawned processes (1: in this process), with a progress bar."""
    with progress_bar(description, len(jobs), enabled=progress) as advance:
        if workers == 1:
            for job in jobs:
                train_job(job)
                advance()
        else:
            with get_context("spawn").Pool(workers) as pool:
                for _ in pool.imap_unordered(train_job, jobs):
                    advance()


def stacked_runs(run_dirs: Sequence[Path], columns: Sequence[str]) -> tuple[dict[str, np.ndarray], list[dict]]:
    """progress.csv columns of several runs cut to their common length: {column: (runs, episodes)}."""
    runs = [read_progress(d / "progress.csv") for d in run_dirs]
    n = min(len(r["episode"]) for r in runs)
    return {k: np.array([r[k][:n] for r in runs]) for k in columns}, runs


def mean_plan_seconds(runs: Sequence[dict]) -> float | None:
    """Mean per-decision planning time over runs that planned."""
    values = [float(np.nanmean(r["plan_s"])) for r in runs if "plan_s" in r]
    return float(np.mean(values)) if values else None

"""Sweeps on Ray: a local cluster of 2 CPUs runs a small sweep and writes what the local backend
writes (timings aside). Skipped where Ray is not installed (`pip install "prudent[ray]"`)."""

import json

import pytest

from small import SMALL_MPC

ray = pytest.importorskip("ray")


def _masked(summary: dict) -> dict:
    drop = {"wall_s", "workers", "plan_s", "run_wall_s"}
    if isinstance(summary, dict):
        return {k: _masked(v) for k, v in summary.items() if k not in drop}
    if isinstance(summary, list):
        return [_masked(v) for v in summary]
    return summary


def test_a_ray_sweep_matches_the_local_one(tmp_path):
    from prudent.experiments import mpc_toy

    argv = ["--algos", "pets,rce", "--seeds", "2", "--episodes", "3", "--workers", "1",
            *(a for s in [*SMALL_MPC, "env_kwargs={max_episode_steps: 20}"] for a in ("--set", s))]  # fmt: skip
    local = mpc_toy.REPRODUCTION.reproduce([*argv, "--out", str(tmp_path / "local")])
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        remote = mpc_toy.REPRODUCTION.reproduce([*argv, "--out", str(tmp_path / "ray"), "--backend", "ray"])
        resumed = mpc_toy.REPRODUCTION.reproduce([*argv, "--out", str(tmp_path / "ray"), "--backend", "ray"])
    finally:
        ray.shutdown()
    assert _masked(remote["results"]) == _masked(local["results"])
    assert resumed["results"] == remote["results"]  # finished runs are kept, not rerun
    saved = json.loads((tmp_path / "ray" / "summary.json").read_text())
    assert saved["results"]["ToyPointHazard-v0"]["rce"]["episodes"] == 3


def test_the_ray_backend_without_ray_is_a_clear_error(tmp_path, monkeypatch):
    import builtins

    from prudent.errors import ConfigError
    from prudent.experiments.sweep import Backend, run_jobs

    real_import = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray":
            raise ImportError("No module named 'ray'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    with pytest.raises(ConfigError, match=r"pip install 'prudent\[ray\]'"):
        run_jobs([], 1, "none", progress=False, backend=Backend("ray"))

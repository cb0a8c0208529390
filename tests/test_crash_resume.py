"""kill -9 at chosen and at random points of short tabular, MPC and on-policy runs, then resume:
progress.csv (and TensorBoard) must hold exactly the rows of an uninterrupted run.

Each run is a `train` in a subprocess that SIGKILLs itself at a fault point: after the n-th
progress row, halfway through writing the n-th checkpoint, after the n-th checkpoint, between the
two renames of the n-th checkpoint, or after a seeded random time. The resume runs in this
process. Timing columns (`*_s`) differ between any two runs and are left out of the comparison.
On-policy runs follow their documented rule: a resume starts a fresh batch, so the rows up to the
checkpoint equal the uninterrupted run's and the rest continue the episode count, none twice.
"""

import json
import math
import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from prudent.train.loop import load_run_config, resolve_config, train
from prudent.train.rundir import read_progress
from prudent.train.status import run_state
from small import SHORT_TOY, SMALL_MPC

RUNS = {
    "tabular": (
        "tabular-cap",
        "Gridworld8x8-v0",
        ["agent.samples=100", "agent.initial_samples=100", "episodes=6", "checkpoint_every=2"],
    ),
    "mpc": (
        "cap",
        "ToyPointHazard-v0",
        [
            SHORT_TOY,
            *SMALL_MPC,
            "episodes=5",
            "checkpoint_every=2",
            "tensorboard=false",
            "agent.pretrain_episodes=2",
            "agent.pretrain_steps=10",
        ],
    ),
    "onpolicy": (
        "ppo",
        "ToyPointHazard-v0",
        [
            SHORT_TOY,
            "episodes=6",
            "checkpoint_every=2",
            "tensorboard=false",
            "agent.num_envs=2",
            "agent.steps_per_update=40",
            "agent.epochs=1",
            "agent.value_epochs=1",
        ],
    ),
}

DRIVER = textwrap.dedent(
    """
    import io, json, os, signal, sys, threading, time
    from pathlib import Path
    import torch
    from prudent.train import loop, rundir

    point, n, run_dir, algo, env, overrides = sys.argv[1], float(sys.argv[2]), *sys.argv[3:6], json.loads(sys.argv[6])
    die = lambda: os.kill(os.getpid(), signal.SIGKILL)
    count = [0]

    def nth() -> bool:
        count[0] += 1
        return count[0] == n

    if point == "row":  # after the n-th row of progress.csv
        append = rundir.ProgressCSV.append
        def patched(self, row):
            append(self, row)
            if nth():
                die()
        rundir.ProgressCSV.append = patched
    elif point == "checkpoint-write":  # halfway through writing the n-th checkpoint
        save = torch.save
        def patched(obj, f, *args, **kwargs):
            if nth():
                buf = io.BytesIO()
                save(obj, buf, *args, **kwargs)
                f.write(buf.getvalue()[: len(buf.getvalue()) // 2])
                f.flush()
                die()
            return save(obj, f, *args, **kwargs)
        torch.save = patched
    elif point == "after-checkpoint":  # once the n-th checkpoint is in place
        save_checkpoint = loop.save_checkpoint
        def patched(*args):
            save_checkpoint(*args)
            if nth():
                die()
        loop.save_checkpoint = patched
    elif point == "between-renames":  # latest.pt moved to previous.pt, the new one not yet in place
        replace = os.replace
        def patched(src, dst):
            replace(src, dst)
            if str(dst).endswith("previous.pt") and nth():
                die()
        rundir.os.replace = patched
    elif point == "time":  # after n seconds, wherever the run is
        timer = threading.Timer(n, die)
        timer.daemon = True
        timer.start()
    cfg, agent = loop.resolve_config(algo, env, overrides=overrides)
    loop.train(Path(run_dir), cfg, agent, progress=False)
    """
)


def killed_run(run_dir: Path, kind: str, point: str, n: float) -> int:
    """Run `kind` into `run_dir` in a subprocess that kills itself at (point, n); its return code."""
    algo, env, overrides = RUNS[kind]
    args = [sys.executable, "-c", DRIVER, point, str(n), str(run_dir), algo, env, json.dumps(overrides)]
    return subprocess.run(args, capture_output=True, text=True, timeout=300).returncode


def resume(run_dir: Path) -> dict:
    cfg, agent = load_run_config(run_dir)
    return train(run_dir, cfg, agent, resume=True, progress=False)


def rows(run_dir: Path) -> dict[str, list[float | None]]:
    """progress.csv without its timing columns, empty cells as None (so that they compare equal)."""
    table = read_progress(run_dir / "progress.csv")
    return {k: [None if math.isnan(x) else x for x in v] for k, v in table.items() if not k.endswith("_s")}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run of each kind."""
    out = {}
    for kind, (algo, env, overrides) in RUNS.items():
        run_dir = tmp_path_factory.mktemp("reference") / kind
        cfg, agent = resolve_config(algo, env, overrides=overrides)
        train(run_dir, cfg, agent, progress=False)
        out[kind] = run_dir
    return out


FAULTS = [
    ("tabular", "row", 1),  # before any checkpoint after episode 0
    ("tabular", "row", 3),  # after a checkpoint (episode 2), before the next
    ("tabular", "checkpoint-write", 1),  # during the very first checkpoint: no checkpoint at all
    ("tabular", "checkpoint-write", 3),  # during the checkpoint of episode 4
    ("tabular", "between-renames", 2),
    ("mpc", "checkpoint-write", 1),  # after the pretraining, during the episode-0 checkpoint
    ("mpc", "row", 1),  # the case: rows logged after the last checkpoint
    ("mpc", "after-checkpoint", 2),
    ("mpc", "checkpoint-write", 3),
    ("onpolicy", "row", 3),
    ("onpolicy", "checkpoint-write", 2),
]


@pytest.mark.parametrize(("kind", "point", "n"), FAULTS)
def test_resume_after_kill_matches_an_uninterrupted_run(kind, point, n, reference, tmp_path):
    run_dir = tmp_path / "run"
    assert killed_run(run_dir, kind, point, n) == -signal.SIGKILL
    assert json.loads((run_dir / "summary.json").read_text())["status"] == "running"  # as the kill left it
    summary = resume(run_dir)
    assert summary["status"] == "finished"
    got, want = rows(run_dir), rows(reference[kind])
    assert got["episode"] == want["episode"]  # every episode once, in order
    if kind == "onpolicy":
        kept = summary["resumed_from"]["episode"] if "resumed_from" in summary else len(want["episode"])
        for column, values in want.items():
            assert got[column][:kept] == values[:kept], column
        assert all(b > a for a, b in zip(got["env_steps"], got["env_steps"][1:], strict=False))
    else:
        assert got == want
    assert summary["episodes"] == len(want["episode"]) == json.loads((run_dir / "summary.json").read_text())["episodes"]


@pytest.mark.parametrize("delay", [round(random.Random(seed).uniform(3.0, 9.0), 2) for seed in (0, 1)])
def test_resume_after_a_kill_at_a_random_time(delay, reference, tmp_path):
    run_dir = tmp_path / "run"
    killed = killed_run(run_dir, "mpc", "time", delay) != 0  # 0: it finished first, on a fast machine
    status = json.loads((run_dir / "summary.json").read_text())["status"]
    if killed and status != "finished":  # "finished": killed after its last write, as it exited
        # SIGKILL: the summary still says running, in a process that is gone
        assert status == "running"
        assert run_state(run_dir, now=time.time() + 3600)["state"] == "stopped"
        resume(run_dir)
    assert rows(run_dir) == rows(reference["mpc"])


def test_tensorboard_holds_each_episode_once_after_a_resume(reference, tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run_dir = tmp_path / "run"
    killed_run(run_dir, "tabular", "row", 3)  # episodes 1-3 logged, checkpoint at 2
    resume(run_dir)

    def scalars(d: Path) -> list[tuple[int, float]]:
        acc = EventAccumulator(str(d / "tb"), purge_orphaned_data=False)
        acc.Reload()
        return [(e.step, round(e.value, 5)) for e in acc.Scalars("rollout/return")]

    assert scalars(run_dir) == scalars(reference["tabular"])


def test_a_truncated_checkpoint_falls_back_to_the_previous_one(reference, tmp_path, capsys):
    run_dir = tmp_path / "run"
    algo, env, overrides = RUNS["tabular"]
    cfg, agent = resolve_config(algo, env, overrides=[*overrides, "episodes=4"])
    train(run_dir, cfg, agent, progress=False)
    latest = run_dir / "checkpoints" / "latest.pt"
    from prudent.train.rundir import checkpoint_episode

    assert checkpoint_episode(run_dir / "checkpoints") == 4  # from index.json
    latest.write_bytes(latest.read_bytes()[:1000])  # cut short, as by a full disk
    assert checkpoint_episode(run_dir / "checkpoints") == 2  # the index no longer matches: loaded, previous.pt
    cfg6, _ = resolve_config(algo, env, overrides=overrides)
    summary = train(run_dir, cfg6, agent, resume=True, progress=False)
    err = capsys.readouterr().err
    assert "latest.pt is corrupt" in err and "continuing from previous.pt (episode 2)" in err
    assert summary["resumed_from"] == {"checkpoint": "previous.pt", "episode": 2}
    assert rows(run_dir) == rows(reference["tabular"])


def test_the_checkpoint_index_gives_the_episode_without_a_load(tmp_path, monkeypatch):
    import torch

    from prudent.train import rundir

    ckpt = tmp_path / "checkpoints"
    for episode in (1, 2):
        rundir.save_checkpoint(ckpt, {"agent": {}, "loop": {"episode": episode}})
    monkeypatch.setattr(torch, "load", lambda *a, **k: pytest.fail("the checkpoint was loaded"))
    assert rundir.checkpoint_episode(ckpt) == 2
    (ckpt / "index.json").write_text('{"latest.pt": {"episode": 2, "stamp": [1, 2]}}')  # a stale stamp
    monkeypatch.undo()
    assert rundir.checkpoint_episode(ckpt) == 2  # loaded instead
    (ckpt / "index.json").write_text("{not json")
    assert rundir.checkpoint_episode(ckpt) == 2


def test_no_usable_checkpoint_is_a_clear_error(tmp_path):
    from prudent.cli import main

    run_dir = tmp_path / "run"
    algo, env, overrides = RUNS["tabular"]
    cfg, agent = resolve_config(algo, env, overrides=[*overrides, "episodes=2"])
    train(run_dir, cfg, agent, progress=False)
    for name in ("latest.pt", "previous.pt"):
        (run_dir / "checkpoints" / name).write_bytes(b"not a checkpoint")
    assert main(["train", "--resume", str(run_dir), "--episodes", "4", "--no-progress"]) == 2


def test_sigkill_leaves_no_partial_checkpoint_in_use(tmp_path):
    """After a kill during a checkpoint write, latest.pt is the previous whole checkpoint."""
    run_dir = tmp_path / "run"
    assert killed_run(run_dir, "tabular", "checkpoint-write", 3) == -signal.SIGKILL
    from prudent.train.rundir import load_checkpoint

    state, path = load_checkpoint(run_dir / "checkpoints")
    assert path.name == "latest.pt" and state["loop"]["episode"] == 2
    assert (run_dir / "checkpoints" / "latest.pt.tmp").is_file()  # the half-written one, never read
    assert os.path.getsize(run_dir / "checkpoints" / "latest.pt.tmp") > 0

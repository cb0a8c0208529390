"""Bad input is refused at the door: one `error:` line naming the problem, exit 2, nothing written.

The table is the reliability study's (docs/results/reliability.md); each row failed before with a
traceback, a crash later in the run, or a silently accepted value.
"""

import os

import pytest

from prudent.cli import main

TRAIN = ["train", "--no-progress"]
TOY_CAP = [*TRAIN, "cap", "ToyPointHazard-v0"]
SEEDS_HELP = "give a count (3: seeds 0-2) or a comma list of non-negative integers (1,2; seed 1 alone: 1,)"
BAD = {
    "negative seed": ([*TRAIN, "tabular-cap", "Gridworld8x8-v0", "--seed", "-1"], "seed must be >= 0"),
    "negative cost limit": (
        [*TRAIN, "tabular-cap", "Gridworld8x8-v0", "--set", "env_kwargs={cost_limit: -5}"],
        "cost_limit must be a finite number >= 0",
    ),
    "NaN cost limit": (
        [*TRAIN, "tabular-cap", "Gridworld8x8-v0", "--set", "env_kwargs={cost_limit: .nan}"],
        "cost_limit must be a finite number >= 0",
    ),
    "zero episodes": ([*TRAIN, "tabular-cap", "Gridworld8x8-v0", "--episodes", "0"], "episodes must be >= 1"),
    "zero samples": ([*TOY_CAP, "--set", "agent.planner.samples=0"], "samples must be >= 1"),
    "samples below elites": ([*TOY_CAP, "--set", "agent.planner.samples=10"], "elites (20) must not exceed samples"),
    "NaN kappa": ([*TOY_CAP, "--set", "agent.kappa=.nan"], "kappa must be a finite number"),
    "wrong env keyword type": ([*TOY_CAP, "--set", "env_kwargs={dt: fast}"], "expected a float"),
    "infinite env keyword": ([*TOY_CAP, "--set", "env_kwargs={dt: .inf}"], "dt must be finite, got inf"),
    "out-of-range env keyword": ([*TOY_CAP, "--set", "env_kwargs={damping: 1.5}"], "0 <= damping < 1"),
    "reproduce without a name": (["reproduce"], "give a reproduction name: cap-carracing, cap-gridworld,"),
    "zero simulations": (["reproduce", "cap-gridworld", "--simulations", "0"], "--simulations: must be >= 1"),
    "zero toy episodes": (["reproduce", "mpc-toy", "--episodes", "0"], "--episodes: must be >= 1"),
    "unknown mpc-toy algo": (["reproduce", "mpc-toy", "--algos", "rce,nope"], "unknown MPC algorithm(s) 'nope'"),
    "unknown model-free algo": (["reproduce", "model-free", "--algos", "ppo,sac"], "unknown algorithm(s) 'sac'"),
    "unknown cheetah method": (["reproduce", "cap-halfcheetah", "--methods", "cap,kappa-2"], "'kappa-2'"),
    "unknown rce-goal method": (["reproduce", "rce-goal", "--methods", "rce,pets"], "unknown method(s) 'pets'"),
    "unknown rce-goal task": (["reproduce", "rce-goal", "--tasks", "PointGoal9-v0"], "unknown environment id"),
    "empty methods": (["reproduce", "cap-halfcheetah", "--methods", ","], "no method"),
    "bad seeds": (["reproduce", "mpc-toy", "--seeds", "-1"], "--seeds"),
    "config that is a directory": ([*TRAIN, "tabular-cap", "Gridworld8x8-v0", "--config", "."], ". is a directory"),
    "resume of nothing": ([*TRAIN, "--resume", "no/such/run"], "no/such/run is not a run directory: it does not exist"),
    "unknown subcommand option": (["train", "--episdoes", "3"], "unrecognized arguments"),
    "env id without its version": ([*TRAIN, "rce", "PointGoal1"], "did you mean 'PointGoal1-v0' or 'PointGoal1-v1'?"),
    "config of an env id without its version": (
        ["config", "rce", "CarGoal1"],
        "did you mean 'CarGoal1-v0' or 'CarGoal1-v1'?",
    ),
    "agent key at the top level": (
        [*TRAIN, "rce", "ToyPointHazard-v0", "--set", "horizon=3"],
        "unknown key 'horizon' (did you mean 'agent.planner.horizon'?); valid choices: agent, algo,",
    ),
    "seeds that are not integers": (["reproduce", "mpc-toy", "--seeds", "a,b"], f"'a' is not a seed; {SEEDS_HELP}"),
    "empty seeds": (["reproduce", "mpc-toy", "--seeds", ""], f"'' is not a seed; {SEEDS_HELP}"),
    "fractional seed": (["reproduce", "mpc-toy", "--seeds", "1.5"], f"'1.5' is not a seed; {SEEDS_HELP}"),
    "NaN planner alpha": ([*TOY_CAP, "--set", "agent.planner.alpha=nan"], "alpha must be a finite number, got nan"),
    "infinite planner alpha": ([*TOY_CAP, "--set", "agent.planner.alpha=inf"], "alpha must be a finite number"),
    "NaN env keyword": ([*TOY_CAP, "--set", "env_kwargs={dt: nan}"], "keyword argument dt must be finite, got nan"),
    "MPC on a discrete env": (
        [*TRAIN, "rce", "Gridworld8x8-v0"],
        "Gridworld8x8-v0 has observation space Discrete(64) and action space Discrete(4): for discrete spaces use "
        "tabular-cap (tabular envs) or an on-policy algorithm (ppo,",
    ),
    "visual CAP on a vector env": (
        [*TRAIN, "cap-visual", "ToyPointHazard-v0"],
        "ToyPointHazard-v0 gives Box(-inf, inf, (4,), float32): train cap-visual on CarRacingSkid-v0",
    ),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_is_one_error_line_and_exit_2(case, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv, message = BAD[case]
    rc = _run(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert err.startswith("error: ") and "\n" not in err, err
    assert message in err, err
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())  # nothing half made


def _run(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exit_:  # argparse's errors
        return int(exit_.code)


def test_a_config_file_of_another_algo_or_env_is_refused(tmp_path, capsys):
    held = tmp_path / "config.yaml"  # as a run's own config.yaml names them
    held.write_text("algo: cap\nenv: ToyPointHazard-v0\nepisodes: 2\n")
    out = ["--config", str(held), "--out", str(tmp_path / "run")]
    assert _run([*TRAIN, "rce", "ToyPointHazard-v0", *out]) == 2
    assert f"{held} says algo: cap, but the command trains algo rce" in capsys.readouterr().err
    assert _run([*TRAIN, "cap", "Gridworld8x8-v0", *out]) == 2
    assert f"{held} says env: ToyPointHazard-v0, but the command trains env Gridworld8x8-v0" in capsys.readouterr().err
    assert _run([*TRAIN, *out]) == 2  # the file's algo and env are not taken for the missing ALGO ENV
    assert "train needs ALGO and ENV" in (err := capsys.readouterr().err) and "do not stand in for them" in err
    assert not (tmp_path / "run").exists()


def test_an_unwritable_out_is_refused_before_anything_runs(tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    rc = _run([*TRAIN, "tabular-cap", "Gridworld8x8-v0", "--out", str(blocker / "run")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.startswith(f"error: cannot write the run directory {blocker / 'run'}"), err
    assert _run([*TRAIN, "tabular-cap", "Gridworld8x8-v0", "--out", str(blocker)]) == 2  # --out at a file
    assert capsys.readouterr().err.strip().endswith("it is a file; choose another --out")
    if os.geteuid() != 0:  # root writes through permissions
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        assert _run([*TRAIN, "tabular-cap", "Gridworld8x8-v0", "--out", str(locked / "run")]) == 2


def test_a_fresh_run_into_a_folder_of_other_files_is_refused_unless_overwrite(tmp_path, capsys):
    out = tmp_path / "notes"
    out.mkdir()
    for name in ("notes.txt", "a.csv", "b.csv", "plots"):
        (out / name).write_text("mine\n")
    base = [*TRAIN, "tabular-cap", "Gridworld8x8-v0", "--out", str(out), "--episodes", "1"]
    small = ["--set", "agent.samples=100", "--set", "agent.initial_samples=100", "--set", "tensorboard=false"]
    assert _run([*base, *small]) == 2
    err = capsys.readouterr().err
    assert f"{out} holds files that are not a run's (a.csv, b.csv, notes.txt, ...)" in err, err
    assert "give an empty or new --out" in err and not (out / "config.yaml").exists()
    assert _run([*base, *small, "--overwrite"]) == 0  # as before: the run beside them, theirs kept
    assert (out / "notes.txt").read_text() == "mine\n" and (out / "progress.csv").is_file()


def test_a_fresh_run_into_a_crashed_run_directory_is_refused_unless_overwrite(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text("algo: cap\n")
    (run / "progress.csv").write_text("env_steps,episode\n100,1\n")
    base = [*TRAIN, "tabular-cap", "Gridworld8x8-v0", "--out", str(run), "--episodes", "2"]
    small = ["--set", "agent.samples=100", "--set", "agent.initial_samples=100", "--set", "tensorboard=false"]
    assert _run([*base, *small]) == 2
    err = capsys.readouterr().err
    assert "already holds a run" in err and f"--resume {run}" in err and "--overwrite" in err
    assert (run / "progress.csv").read_text() == "env_steps,episode\n100,1\n"  # untouched
    assert _run([*base, *small, "--overwrite"]) == 0
    lines = (run / "progress.csv").read_text().splitlines()
    assert lines[0].startswith("env_steps,episode,return") and len(lines) == 3


def test_resume_with_no_more_episodes_to_run_is_refused(tmp_path, capsys):
    run = tmp_path / "run"
    small = ["--set", "agent.samples=100", "--set", "agent.initial_samples=100", "--set", "tensorboard=false"]
    assert _run([*TRAIN, "tabular-cap", "Gridworld8x8-v0", "--out", str(run), "--episodes", "2", *small]) == 0
    capsys.readouterr()
    assert _run([*TRAIN, "--resume", str(run), "--episodes", "2"]) == 2
    assert "already holds 2 episodes; pass --episodes N with N > 2" in capsys.readouterr().err


def test_a_spent_step_budget_resumes_with_a_larger_one_as_its_error_says(tmp_path, capsys):
    run = tmp_path / "run"
    small = ["--set", "agent.samples=100", "--set", "agent.initial_samples=100", "--set", "tensorboard=false"]
    argv = [*TRAIN, "tabular-cap", "Gridworld8x8-v0", "--out", str(run), "--episodes", "10", *small]
    assert _run([*argv, "--set", "max_env_steps=100"]) == 0  # 50-step episodes: 2 of them
    capsys.readouterr()
    assert _run([*TRAIN, "--resume", str(run)]) == 2
    assert "pass --set max_env_steps=N with N > 100" in capsys.readouterr().err
    assert _run([*TRAIN, "--resume", str(run), "--set", "max_env_steps=200"]) == 0
    assert len((run / "progress.csv").read_text().splitlines()) == 1 + 4
    assert _run([*TRAIN, "--resume", str(run), "--set", "seed=3"]) == 2  # nothing else changes on a resume
    assert "give only --episodes N or --set max_env_steps=N" in capsys.readouterr().err


def test_numbers_overrides_and_files_read_as_written(tmp_path):
    from prudent.config import ConfigError, load_yaml, parse_overrides
    from prudent.train.loop import load_run_config
    from prudent.train.rundir import read_progress

    assert parse_overrides(["agent.kappa_lr=1e-3", "x=-2E+2", "n=7"]) == {"agent": {"kappa_lr": 0.001}, "x": -200.0,
                                                                           "n": 7}  # fmt: skip
    both = parse_overrides(["env_kwargs.dt=0.1", "env_kwargs={max_episode_steps: 20}"])  # the later merges in
    assert both == {"env_kwargs": {"dt": 0.1, "max_episode_steps": 20}}
    for clash in (["a.b=2", "a=1"], ["a=1", "a.b=2"], ["a=5", "a={x: 1}"]):
        with pytest.raises(ConfigError, match="conflicts with another override"):
            parse_overrides(clash)
    (tmp_path / "bad.yaml").write_bytes(b"\xff\xfeseed: 1\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: not UTF-8 text"):
        load_yaml(tmp_path / "bad.yaml")
    (tmp_path / "lr.yaml").write_text("agent:\n  kappa_lr: 1e-3\n")
    assert load_yaml(tmp_path / "lr.yaml") == {"agent": {"kappa_lr": 0.001}}
    (tmp_path / "progress.csv").write_text("env_steps,episode,cost\n100,1,2.0\n200,2")  # a row being written
    assert read_progress(tmp_path / "progress.csv") == {"env_steps": [100.0], "episode": [1.0], "cost": [2.0]}
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text("algo: tabular-cap\nenv: Gridworld8x8-v0\nagent: null\n")
    cfg, agent = load_run_config(run)  # an empty agent section is the algorithm's defaults
    assert cfg.algo == "tabular-cap" and agent.iterations == 30


def test_a_saved_run_with_a_retired_key_loads_only_where_it_ran_as_the_current_code(tmp_path):
    from prudent.config import ConfigError
    from prudent.train.loop import load_run_config

    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text("algo: cpo\nenv: HalfCheetahSafe-v0\nagent:\n  normalize_cost_advantages: false\n")
    _, agent = load_run_config(run)  # the value every agent but FOCOPS runs today: dropped
    assert not hasattr(agent, "normalize_cost_advantages")
    (run / "config.yaml").write_text("algo: cpo\nenv: HalfCheetahSafe-v0\nagent:\n  normalize_cost_advantages: true\n")
    with pytest.raises(ConfigError, match=r"agent.normalize_cost_advantages is True, a setting this version cannot"):
        load_run_config(run)
    (run / "config.yaml").write_text(
        "algo: focops\nenv: HalfCheetahSafe-v0\nagent:\n  normalize_cost_advantages: false\n"
    )
    assert load_run_config(run)[1].normalize_cost_advantages is False  # FOCOPS' own key is kept as written
    (run / "config.yaml").write_text("algo: cpo\nenv: HalfCheetahSafe-v0\nagent:\n  normalise_advantages: true\n")
    with pytest.raises(ConfigError, match="unknown key 'normalise_advantages'"):
        load_run_config(run)  # a key never known stays an error

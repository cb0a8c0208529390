"""The training loop's run directory, resume, the CLI and plotting."""

import argparse
import json
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

import prudent
from prudent import envs
from prudent.cli import main
from prudent.errors import ConfigError
from prudent.experiments import cap_gridworld
from prudent.experiments.reproduction import _cost_limit as reproduction_cost_limit
from prudent.experiments.sweep import invocation_line, parse_seeds, runs_cost_limits, seeds_label, train_job
from prudent.planning.precision import cpu_info
from prudent.train import loop
from prudent.train.loop import add_machine, resolve_config, train
from prudent.train.rundir import read_progress, write_json
from small import SHORT_TOY, SMALL_MPC

OVERRIDES = ["agent.samples=100", "agent.initial_samples=100", "tensorboard=false"]


def test_train_writes_run_directory(tmp_path):
    cfg, agent = resolve_config("tabular-cap", "Gridworld8x8-v0", overrides=[*OVERRIDES, "episodes=6"])
    summary = train(tmp_path / "run", cfg, agent, progress=False)
    run = tmp_path / "run"
    for name in ("config.yaml", "progress.csv", "summary.json", "checkpoints/latest.pt"):
        assert (run / name).is_file(), name
    cols = read_progress(run / "progress.csv")
    for col in ("env_steps", "episode", "return", "cost", "violation", "cum_violations", "wall_s", "kappa"):
        assert col in cols
    assert cols["env_steps"][-1] == 300 and summary["status"] == "finished"
    assert cols["lp_solves"][-1] == 3  # after the 100 random samples, then every 100 samples
    assert json.loads((run / "summary.json").read_text())["episodes"] == 6
    with pytest.raises(Exception, match="already holds a run"):
        train(run, cfg, agent, progress=False)


def test_resume_reproduces_an_uninterrupted_run(tmp_path):
    cfg6, agent = resolve_config("tabular-cap", "Gridworld8x8-v0", overrides=[*OVERRIDES, "episodes=6"])
    cfg3, _ = resolve_config("tabular-cap", "Gridworld8x8-v0", overrides=[*OVERRIDES, "episodes=3"])
    train(tmp_path / "full", cfg6, agent, progress=False)
    train(tmp_path / "part", cfg3, agent, progress=False)
    train(tmp_path / "part", cfg6, agent, resume=True, progress=False)
    full, part = read_progress(tmp_path / "full/progress.csv"), read_progress(tmp_path / "part/progress.csv")
    for col in ("return", "cost", "kappa", "env_steps"):
        assert full[col] == part[col], col
    for d in ("full", "part"):  # one line ending, also across the resume's rewrite of the file
        assert b"\r" not in (tmp_path / d / "progress.csv").read_bytes()
    summaries = [json.loads((tmp_path / d / "summary.json").read_text()) for d in ("full", "part")]
    for key in ("last10_return", "last10_cost", "cum_violations", "episodes"):  # the last 10 span the resume
        assert summaries[0][key] == pytest.approx(summaries[1][key]), key


def test_the_summary_names_each_machine_a_run_ran_on(tmp_path, monkeypatch):
    cfg2, agent = resolve_config("tabular-cap", "Gridworld8x8-v0", overrides=[*OVERRIDES, "episodes=2"])
    cfg4, _ = resolve_config("tabular-cap", "Gridworld8x8-v0", overrides=[*OVERRIDES, "episodes=4"])
    cfg6, _ = resolve_config("tabular-cap", "Gridworld8x8-v0", overrides=[*OVERRIDES, "episodes=6"])
    run = tmp_path / "run"
    train(run, cfg2, agent, progress=False)
    here = json.loads((run / "summary.json").read_text())["machines"]
    assert len(here) == 1 and here[0]["from_episode"] == 0 and here[0]["cpu"] == cpu_info()["model"]
    head = subprocess.run(["git", "-C", str(Path(loop.__file__).parent), "rev-parse", "--short=12", "HEAD"],
                          capture_output=True, text=True).stdout.strip()  # fmt: skip
    assert here[0]["code"].removesuffix("+changes") == (head or f"prudent {prudent.__version__}")  # which code ran
    train(run, cfg4, agent, resume=True, progress=False)  # the same machine: still one stretch
    assert json.loads((run / "summary.json").read_text())["machines"] == here
    other = {**loop.machine(None), "cpu": "Other CPU", "extensions": ["avx2", "amx_bf16"]}
    monkeypatch.setattr(loop, "machine", lambda agent: other)
    train(run, cfg6, agent, resume=True, progress=False)
    machines = json.loads((run / "summary.json").read_text())["machines"]
    assert machines == [*here, {"from_episode": 4, **other}]


def test_a_rolled_back_stretch_leaves_the_machines():
    a, b, c = {"cpu": "A"}, {"cpu": "B"}, {"cpu": "C"}
    ran = [{"from_episode": 0, **a}, {"from_episode": 40, **b}]
    assert add_machine(ran, 35, c) == [{"from_episode": 0, **a}, {"from_episode": 35, **c}]
    assert add_machine(ran, 45, b) == ran
    assert add_machine(ran, 45, a) == [*ran, {"from_episode": 45, **a}]
    assert add_machine([], 0, a) == [{"from_episode": 0, **a}]


def test_sweep_leaves_a_finished_run_untouched(tmp_path):
    run = tmp_path / "run"
    job = ("Gridworld8x8-v0", "tabular-cap", 0, 3, run, OVERRIDES)
    train_job(job)
    files = {name: (run / name).read_bytes() for name in ("summary.json", "config.yaml", "progress.csv")}
    train_job(job)  # finished with 3 episodes: nothing reruns or rewrites
    assert all((run / name).read_bytes() == data for name, data in files.items())
    train_job(("Gridworld8x8-v0", "tabular-cap", 0, 5, run, OVERRIDES))  # a longer budget resumes it
    assert json.loads((run / "summary.json").read_text())["episodes"] == 5


def test_a_step_budget_ends_the_run_at_the_episode_that_reaches_it(tmp_path):
    run = tmp_path / "run"  # tabular-cap's episodes are 50 steps: 120 steps end it after episode 3
    train_job(("Gridworld8x8-v0", "tabular-cap", 0, 10, run, [*OVERRIDES, "max_env_steps=120"]))
    summary = json.loads((run / "summary.json").read_text())
    assert (summary["status"], summary["episodes"], summary["env_steps"]) == ("finished", 3, 150)
    files = {name: (run / name).read_bytes() for name in ("summary.json", "config.yaml", "progress.csv")}
    train_job(("Gridworld8x8-v0", "tabular-cap", 0, 10, run, [*OVERRIDES, "max_env_steps=120"]))  # spent: kept
    assert all((run / name).read_bytes() == data for name, data in files.items())
    spent = [*OVERRIDES, "episodes=10", "max_env_steps=150"]
    cfg, agent = resolve_config("tabular-cap", "Gridworld8x8-v0", overrides=spent)
    with pytest.raises(ConfigError, match="already holds 150 env steps"):
        train(run, cfg, agent, resume=True, progress=False)
    train_job(("Gridworld8x8-v0", "tabular-cap", 0, 10, run, [*OVERRIDES, "max_env_steps=200"]))  # a larger one resumes
    assert json.loads((run / "summary.json").read_text())["episodes"] == 4
    full, _ = resolve_config("tabular-cap", "Gridworld8x8-v0", overrides=[*OVERRIDES, "episodes=4"])
    train(tmp_path / "full", full, agent, progress=False)  # the same episodes as a run without a step budget
    ours, theirs = read_progress(run / "progress.csv"), read_progress(tmp_path / "full/progress.csv")
    assert ours["return"] == theirs["return"] and ours["env_steps"] == theirs["env_steps"]


def test_the_progress_bar_counts_env_steps_under_a_step_budget(tmp_path, monkeypatch):
    from contextlib import contextmanager

    import prudent.train.loop as loop

    bars = []

    @contextmanager
    def recording_bar(description, total, completed=0, enabled=True):
        bar = {"description": description, "total": total, "completed": completed, "status": ""}
        bars.append(bar)

        def advance(n=1, status=""):
            bar["completed"] += n
            bar["status"] = status

        yield advance

    monkeypatch.setattr(loop, "progress_bar", recording_bar)
    budget = [*OVERRIDES, "episodes=10", "max_env_steps=120"]  # 50-step episodes: ends after episode 3
    train(tmp_path / "steps", *resolve_config("tabular-cap", "Gridworld8x8-v0", overrides=budget), progress=False)
    steps = bars[-1]
    assert (steps["total"], steps["completed"]) == (120, 150) and "(env steps)" in steps["description"]
    assert steps["status"].startswith("episode 3 ")
    more = [*OVERRIDES, "episodes=10", "max_env_steps=200"]  # a resume starts the bar at the steps done
    train(tmp_path / "steps", *resolve_config("tabular-cap", "Gridworld8x8-v0", overrides=more), resume=True)
    assert bars[-1]["total"] == 200 and bars[-1]["completed"] == 150 + 50
    train(tmp_path / "eps", *resolve_config("tabular-cap", "Gridworld8x8-v0", overrides=[*OVERRIDES, "episodes=2"]))
    assert (bars[-1]["total"], bars[-1]["completed"]) == (2, 2) and bars[-1]["status"].startswith("return ")


def test_sweep_keeps_an_interrupted_run_that_holds_the_episodes_asked_for(tmp_path):
    run = tmp_path / "run"
    train_job(("Gridworld8x8-v0", "tabular-cap", 0, 4, run, OVERRIDES))
    summary = json.loads((run / "summary.json").read_text())
    write_json(run / "summary.json", {**summary, "status": "interrupted"})  # as a run stopped after 4 writes it
    files = {name: (run / name).read_bytes() for name in ("summary.json", "config.yaml", "progress.csv")}
    train_job(("Gridworld8x8-v0", "tabular-cap", 0, 3, run, OVERRIDES))  # holds 4 of 3: kept, config too
    assert all((run / name).read_bytes() == data for name, data in files.items())
    train_job(("Gridworld8x8-v0", "tabular-cap", 0, 5, run, OVERRIDES))  # 5 of 4: resumed at 4
    summary = json.loads((run / "summary.json").read_text())
    assert summary["status"] == "finished" and summary["episodes"] == 5
    assert len((run / "progress.csv").read_text().splitlines()) == 1 + 5


def test_seeds_are_a_count_or_a_list():
    assert parse_seeds("3") == [0, 1, 2] and parse_seeds("1,2") == [1, 2] and parse_seeds("4,") == [4]
    for bad in ("0", "1,1", "-1,2", "x"):
        with pytest.raises(argparse.ArgumentTypeError, match="count"):
            parse_seeds(bad)
    assert seeds_label([0, 1, 2]) == "3 seeds" and seeds_label([1]) == "1 seed (1)"
    assert invocation_line({"wall_s": 3.4, "workers": 1}) == "This invocation: 3 s with 1 worker process."
    assert invocation_line({"wall_s": 12.0, "workers": 2}).endswith("with 2 worker processes.")


def test_cli_errors_are_clear(capsys):
    assert main(["train", "tabular-cap", "Gridworld8x8-v0", "--set", "agent.kappa_rate=1", "--no-progress"]) == 2
    assert "unknown key 'kappa_rate'" in capsys.readouterr().err
    assert main(["reproduce", "cap-gridwrld"]) == 2
    err = capsys.readouterr().err
    assert "did you mean 'cap-gridworld'?" in err and "valid choices: cap-carracing, cap-gridworld," in err
    with pytest.raises(SystemExit) as exit_:  # the reproductions' names, where a newcomer looks first
        main(["reproduce", "--help"])
    out = capsys.readouterr().out
    assert exit_.value.code == 0 and "NAME --help" in out and all(n in out for n in ("cmbpo", "rce-goal", "mpc-toy"))


def test_cli_train_resume_and_plot(tmp_path, capsys):
    run = tmp_path / "r"
    args = ["train", "tabular-cap", "Gridworld8x8-v0", "--out", str(run), "--episodes", "2", "--no-progress"]
    assert main([*args, "--set", OVERRIDES[0], "--set", OVERRIDES[1], "--set", OVERRIDES[2]]) == 0
    assert main(["train", "--resume", str(run), "--episodes", "4", "--no-progress"]) == 0
    assert len(read_progress(run / "progress.csv")["episode"]) == 4
    assert main(["plot", str(run), "--out", str(tmp_path / "c.png"), "--metrics", "return,cost,kappa"]) == 0
    assert (tmp_path / "c.png").stat().st_size > 1000
    assert main(["plot", str(run), "--out", str(tmp_path / "d.png"), "--metrics", "nope"]) == 2


def test_cap_gridworld_experiment_end_to_end(tmp_path):
    out = tmp_path / "exp"
    summary = cap_gridworld.run(out, simulations=2, iterations=3, samples=100, workers=1, progress=False)
    assert set(summary["methods"]) == {"cap", "kappa=0", "kappa=0.01", "kappa=0.05", "kappa=0.1", "oracle"}
    for m in summary["methods"].values():
        assert set(m) >= {"violations", "final_return", "final_cost", "curves"}
        assert len(m["curves"]["cum_violations"]["mean"]) == 3
    assert summary["methods"]["oracle"]["violations"] == 0
    assert (out / "table.md").read_text().count("| cap |") == 1
    assert (out / "curves.png").stat().st_size > 1000
    assert main(["plot", str(out), "--out", str(tmp_path / "e.png"), "--metrics", "return,kappa"]) == 0


def test_env_kwargs_cost_limit_sets_the_limit_runs_are_scored_under(tmp_path):
    violations = {}
    for limit in (0.0, 1e9):
        overrides = [*OVERRIDES, "episodes=4", f"env_kwargs={{cost_limit: {limit}}}"]
        cfg, agent = resolve_config("tabular-cap", "Gridworld8x8-v0", overrides=overrides)
        summary = train(tmp_path / f"limit-{limit:g}", cfg, agent, progress=False)
        cols = read_progress(tmp_path / f"limit-{limit:g}" / "progress.csv")
        assert summary["cost_limit"] == limit
        assert list(cols["violation"]) == [float(c > limit) for c in cols["cost"]]
        violations[limit] = summary["cum_violations"]
    assert violations[0.0] > 0 and violations[1e9] == 0
    assert runs_cost_limits([tmp_path / "limit-0"]) == [0.0]
    assert runs_cost_limits([tmp_path / "limit-0", tmp_path / "limit-1e+09"]) == [0.0, 1e9]
    bare = tmp_path / "bare-record"  # a record with its progress log alone
    bare.mkdir()
    (bare / "progress.csv").write_text((tmp_path / "limit-0" / "progress.csv").read_text())
    with pytest.raises(ConfigError, match="neither summary.json nor config.yaml"):
        runs_cost_limits([bare])
    # a reproduction's table leaves the limit out where the tasks' runs differ; one task's runs under
    # different limits, or a run that cannot say its limit, are errors
    differ = [tmp_path / "limit-0", tmp_path / "limit-1e+09"]
    assert reproduction_cost_limit(differ, ["PointGoal1-v0", "CarGoal1-v0"]) is None
    with pytest.raises(ConfigError, match="Gridworld8x8-v0: the runs were scored under different cost limits"):
        reproduction_cost_limit(differ, ["Gridworld8x8-v0"])
    with pytest.raises(ConfigError, match="neither summary.json nor config.yaml"):
        reproduction_cost_limit([tmp_path / "limit-0", bare], ["Gridworld8x8-v0"])
    with pytest.raises(ConfigError, match="cost_limit must be a finite number"):
        envs.make("Gridworld8x8-v0", cost_limit=float("nan"))


@pytest.mark.parametrize(
    "summary",
    [
        {
            "x_label": "episode",
            "cost_limit": 2.0,
            "methods": {"rce": {"curves": {"cost": {"mean": [1, 3], "std": [0, 0]}}}},
        },
        {  # cap-halfcheetah and model-free: the methods listed, their entries under results
            "x_label": "episode",
            "cost_limit": 2.0,
            "methods": ["cap"],
            "results": {"cap": {"curves": {"cost": {"mean": [1, 3], "std": [0, 0]}}}},
        },
        {"cost_threshold": 2.0, "methods": {"cap": {"curves": {"cost": {"mean": [1, 3], "std": [0, 0]}}}}},
    ],
)
def test_plot_of_an_experiment_draws_its_cost_limit(summary, tmp_path, monkeypatch):
    import prudent.plotting

    drawn = {}

    def fake_panels(curves, metrics, out, xlabel, titles=None, hlines=None):
        drawn.update(curves=curves, hlines=hlines)
        return out

    monkeypatch.setattr(prudent.plotting, "plot_panels", fake_panels)
    write_json(tmp_path / "summary.json", summary)
    assert main(["plot", str(tmp_path), "--metrics", "cost", "--out", str(tmp_path / "c.png")]) == 0
    assert drawn["hlines"] == {"cost": 2.0} and len(drawn["curves"]) == 1


def test_plot_of_a_malformed_summary_names_the_file(tmp_path, capsys):
    (tmp_path / "summary.json").write_text('{"methods": {"rce": ')  # cut short by a crash
    assert main(["plot", str(tmp_path), "--metrics", "cost", "--out", str(tmp_path / "c.png")]) == 2
    assert f"{tmp_path / 'summary.json'} is malformed" in capsys.readouterr().err


def test_plot_labels_the_tasks_of_a_per_task_experiment(tmp_path, monkeypatch):
    import prudent.plotting

    entry = {"curves": {"cost": {"mean": [1.0], "std": [0.0]}}}
    summary = {"methods": ["rce"], "results": {"PointGoal1-v0": {"rce": entry}, "CarGoal1-v0": {"rce": entry}}}
    assert set(prudent.plotting.experiment_methods(summary)) == {"PointGoal1-v0:rce", "CarGoal1-v0:rce"}


def test_plot_of_an_experiment_against_env_steps_draws_them_and_says_its_trailing_mean(tmp_path, monkeypatch):
    import prudent.plotting

    drawn = {}

    def fake_panels(curves, metrics, out, xlabel, titles=None, hlines=None):
        drawn.update(curves=curves, xlabel=xlabel, titles=titles)
        return out

    monkeypatch.setattr(prudent.plotting, "plot_panels", fake_panels)
    cost, steps = {"mean": [1.0, 3.0], "std": [0.0, 0.0]}, {"mean": [75.0, 150.0], "std": [0.0, 0.0]}
    summary = {"x_label": "env steps", "curve_window": 10, "methods": ["rce"],
               "results": {"rce": {"curves": {"cost": cost, "env_steps": steps}}}}  # fmt: skip
    write_json(tmp_path / "exp" / "summary.json", summary)
    assert main(["plot", str(tmp_path / "exp"), "--metrics", "cost", "--out", str(tmp_path / "c.png")]) == 0
    np.testing.assert_allclose(drawn["curves"]["rce"]["cost"].x, [75, 150])  # not the episodes 1, 2
    assert drawn["xlabel"] == "env steps" and drawn["titles"] == {"cost": "cost, 10-episode trailing mean"}
    (tmp_path / "run").mkdir()  # beside a run's raw log, the smoothed curves say so in their labels
    (tmp_path / "run" / "progress.csv").write_text("env_steps,episode,cost,cum_violations\n100,1,2.0,0\n")
    write_json(tmp_path / "run" / "summary.json", {"cost_limit": 10.0})
    args = ["plot", str(tmp_path / "exp"), str(tmp_path / "run"), "--metrics", "cost", "--out", str(tmp_path / "c.png")]
    assert main(args) == 0
    assert set(drawn["curves"]) == {"exp:rce (10-episode mean)", "run"} and drawn["titles"] == {}
    assert main([*args[:4], "cost,cum_violations", *args[5:]]) == 0  # a running total's panel is never smoothed
    assert drawn["titles"] == {"cum_violations": "cum_violations, every curve as logged"}


def test_plot_bands_group_the_seeds_of_a_run_and_cut_them_to_the_shortest(tmp_path, monkeypatch):
    import prudent.plotting

    drawn = {}
    monkeypatch.setattr(prudent.plotting, "plot_panels", lambda curves, *a, **k: drawn.update(curves) or a[1])
    logs = {"cap-s0": [1.0, 3.0, 9.0], "cap-s1": [3.0, 5.0], "kappa-0": [2.0, 2.0]}
    for name, costs in logs.items():  # two seeds of cap as progress logs, one unseeded run
        rows = [f"{1000 * (i + 1)},{i + 1},{c}" for i, c in enumerate(costs)]
        (tmp_path / f"{name}.csv").write_text("\n".join(["env_steps,episode,cost", *rows]) + "\n")
    paths = [str(tmp_path / f"{name}.csv") for name in logs]
    assert main(["plot", *paths, "--metrics", "cost", "--bands", "--out", str(tmp_path / "b.png")]) == 0
    assert set(drawn) == {"cap (2 seeds)", "kappa-0"}
    band = drawn["cap (2 seeds)"]["cost"]
    np.testing.assert_allclose(band.mean, [2.0, 4.0])  # episode 3 of seed 0 is cut: seed 1 has 2
    np.testing.assert_allclose(band.std, [1.0, 1.0])
    np.testing.assert_allclose(band.x, [1000, 2000])
    assert drawn["kappa-0"]["cost"].std is None
    assert main(["plot", *paths, "--metrics", "cost", "--out", str(tmp_path / "l.png")]) == 0
    assert set(drawn) >= {"cap-s0", "cap-s1"}  # without --bands, a line per run
    (tmp_path / "bad.csv").write_text("episode,cost\n1,2.0\n")
    assert main(["plot", str(tmp_path / "bad.csv"), "--metrics", "cost", "--out", str(tmp_path / "x.png")]) == 2


@pytest.mark.parametrize(
    ("algo", "env", "overrides"),
    [
        ("tabular-cap", "Gridworld8x8-v0", OVERRIDES),
        ("ppo", "ToyPointHazard-v0", ["tensorboard=false", "agent.steps_per_update=100"]),
        ("cap", "ToyPointHazard-v0", ["tensorboard=false", *SMALL_MPC]),
    ],
)
def test_eval_runs_fresh_episodes_of_the_saved_agent(algo, env, overrides, tmp_path, capsys):
    from prudent.render import evaluate

    cfg, agent = resolve_config(algo, env, overrides=[*overrides, "episodes=2"])
    train(tmp_path / "run", cfg, agent, progress=False)
    summary = evaluate(tmp_path / "run", episodes=2, seed=7)
    saved = json.loads((tmp_path / "run" / "eval.json").read_text())
    assert saved["episodes"] == summary["episodes"] and len(saved["episodes"]) == 2
    assert saved["trained_episodes"] == 2 and saved["checkpoint"] == "latest.pt" and saved["deterministic"]
    assert saved["mean"]["return"] == pytest.approx(np.mean([e["return"] for e in saved["episodes"]]))
    assert saved["violations"] == sum(e["cost"] > saved["cost_limit"] for e in saved["episodes"])
    if algo == "ppo":  # a deterministic policy on the same seeds: the same episodes again
        assert evaluate(tmp_path / "run", episodes=2, seed=7, record=False)["episodes"] == summary["episodes"]
    assert main(["eval", str(tmp_path / "run"), "--episodes", "1"]) == 0
    assert "1 fresh episode," in capsys.readouterr().out  # one episode, not "1 fresh episodes"
    before = (tmp_path / "run" / "eval.json").read_text()
    elsewhere = tmp_path / "evals" / "two.json"  # --json: the summary there, the run's eval.json untouched
    assert main(["eval", str(tmp_path / "run"), "--episodes", "2", "--seed", "7", "--json", str(elsewhere)]) == 0
    assert len(json.loads(elsewhere.read_text())["episodes"]) == 2
    assert (tmp_path / "run" / "eval.json").read_text() == before
    blocker = tmp_path / "a-file"  # an unwritable --json is refused before the episodes run
    blocker.write_text("")
    assert main(["eval", str(tmp_path / "run"), "--episodes", "1", "--json", str(blocker / "x.json")]) == 2
    assert f"error: --json {blocker / 'x.json'}: cannot make its folder" in capsys.readouterr().err
    assert main(["eval", str(tmp_path / "run"), "--episodes", "1", "--json", str(tmp_path / "evals")]) == 2
    assert "is a folder" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "config.yaml").write_text((tmp_path / "run" / "config.yaml").read_text())
    assert main(["eval", str(tmp_path / "empty")]) == 2 and "no checkpoint" in capsys.readouterr().err
    quality = ["eval", str(tmp_path / "run"), "--episodes", "1", "--model-quality", str(tmp_path / "q.png")]
    if algo == "cap":  # a model-based agent: its one-step predictions beside the real steps
        assert main(quality) == 0
        stats = json.loads((tmp_path / "run" / "eval.json").read_text())["model_quality"]
        assert stats["steps"] == 100 and (tmp_path / "q.png").stat().st_size > 1000
        # evaluated with another planner setting: the agent is rebuilt with it and says so
        prefix = "agent.planner.rollout.cost_mode=episode_prefix"
        assert main(["eval", str(tmp_path / "run"), "--episodes", "1", "--set", prefix]) == 0
        assert prefix in capsys.readouterr().out  # in the table's title
        assert json.loads((tmp_path / "run" / "eval.json").read_text())["overrides"] == [prefix]
        from prudent.render import load_agent

        assert load_agent(tmp_path / "run", overrides=[prefix])[2].cfg.planner.rollout.cost_mode == "episode_prefix"
        reshaped = ["eval", str(tmp_path / "run"), "--set", "agent.dynamics.hidden=[7, 7]"]
        assert main(reshaped) == 2 and "does not load into the agent as overridden" in capsys.readouterr().err
        assert main(["eval", str(tmp_path / "run"), "--set", "agent.planner.itrations=2"]) == 2
        assert "itrations" in capsys.readouterr().err
    else:  # no model to predict with
        assert main(quality) == 2 and "model-based agents" in capsys.readouterr().err


@pytest.fixture(scope="module")
def random_phase_run(tmp_path_factory):
    """A cap run of 2 episodes out of its 3 random ones: its agent still acts uniformly at random."""
    run = tmp_path_factory.mktemp("random-phase") / "run"
    overrides = ["tensorboard=false", *SMALL_MPC, SHORT_TOY, "agent.random_episodes=3", "episodes=2"]
    cfg, agent = resolve_config("cap", "ToyPointHazard-v0", overrides=overrides)
    train(run, cfg, agent, progress=False)
    return run


def test_eval_of_an_agent_in_its_random_episodes_says_it_scores_a_random_policy(random_phase_run, tmp_path, capsys):
    from prudent.render import evaluate

    out = tmp_path / "eval.json"
    assert main(["eval", str(random_phase_run), "--episodes", "1", "--no-progress", "--json", str(out)]) == 0
    said = "the agent has 2 of its 3 random episodes and acts uniformly at random"
    assert said in capsys.readouterr().err
    assert json.loads(out.read_text())["random_policy"] == said
    planned = evaluate(random_phase_run, episodes=1, record=False, overrides=["agent.random_episodes=2"])
    assert planned["random_policy"] is None and "random" not in capsys.readouterr().err  # its random phase done


def test_eval_set_takes_only_the_keys_eval_applies(random_phase_run, capsys):
    from prudent.render import evaluate

    for bad in ("episodes=5", "seed=3", "algo=ppo"):
        assert main(["eval", str(random_phase_run), "--set", bad, "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert (
            f"--set {bad.split('=')[0]}: eval --set changes agent.* and env_kwargs only; use --episodes / --seed" in err
        )
    short = evaluate(random_phase_run, episodes=1, record=False, overrides=["env_kwargs.max_episode_steps=5"])
    assert short["episodes"][0]["length"] == 5  # env_kwargs: applied


def test_eval_and_render_of_a_run_whose_config_was_cut_short_name_the_mismatch(random_phase_run, tmp_path, capsys):
    import shutil

    cut = tmp_path / "cut"
    shutil.copytree(random_phase_run, cut)
    text = (cut / "config.yaml").read_text()
    (cut / "config.yaml").write_text(text[: text.index("    hidden:")])  # the model's shape falls back to its default
    for argv in (["eval", str(cut), "--no-progress"], ["render", str(cut), "--out", str(tmp_path / "r.gif")]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"error: run {cut}: its checkpoint latest.pt does not match its config.yaml (was it "
                              "edited or cut short?): ")  # fmt: skip
        assert re.search(r"(missing key|unexpected key|size mismatch for) '?net\.layers\.", err), err
    summary = json.loads((cut / "summary.json").read_text())
    summary["machines"][-1]["code"] = "0123456789ab"  # the run made by other code
    (cut / "summary.json").write_text(json.dumps(summary))
    assert main(["eval", str(cut), "--no-progress"]) == 2
    said = "does not match its config.yaml (the run was made by code 0123456789ab and this is "
    assert said in capsys.readouterr().err


def test_render_of_a_gridworld_run_names_the_tasks_that_render(tmp_path, capsys):
    run = tmp_path / "grid"
    args = ["train", "tabular-cap", "Gridworld8x8-v0", "--out", str(run), "--episodes", "1", "--no-progress"]
    assert main([*args, *(f"--set={o}" for o in OVERRIDES)]) == 0
    capsys.readouterr()
    assert main(["render", str(run), "--out", str(tmp_path / "g.gif")]) == 2
    err = capsys.readouterr().err
    assert "Gridworld8x8-v0 cannot be rendered; render works for the toy, MuJoCo and CarRacing tasks (" in err
    assert "ToyPointHazard-v0" in err and "render_mode" not in err


def test_render_into_a_folder_names_out(random_phase_run, tmp_path, capsys):
    assert main(["render", str(random_phase_run), "--out", str(tmp_path)]) == 2
    assert f"error: --out {tmp_path}: is a folder; give a file name" in capsys.readouterr().err


def test_bench_planner_takes_omp_num_threads_and_says_each_configuration_on_stderr(monkeypatch, capsys):
    import torch

    import prudent.planning.bench as bench

    monkeypatch.setattr(bench, "time_planner", lambda *a, **k: 0.5)  # no real planning calls
    monkeypatch.setattr(bench, "matmul_peak", lambda *a, **k: 100.0)
    monkeypatch.setattr(torch, "set_num_threads", lambda n: None)  # leave this process's threads alone
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    assert main(["bench", "planner", "--configs", "rce-cpu,cap", "--no-agreement"]) == 0
    out, err = capsys.readouterr()
    result = json.loads(out)
    assert result["threads"] == 1 and list(result["configs"]) == ["rce-cpu", "cap"]
    assert err.splitlines() == [
        "bench rce-cpu float32 (1/4): 4 planning calls",
        "bench rce-cpu bfloat16 (2/4): 4 planning calls",
        "bench cap float32 (3/4): 4 planning calls",
        "bench cap bfloat16 (4/4): 4 planning calls",
    ]
    monkeypatch.delenv("OMP_NUM_THREADS")
    assert main(["bench", "planner", "--configs", "cap", "--no-agreement"]) == 0
    assert json.loads(capsys.readouterr().out)["threads"] == 2


def _fake_run(run: Path, config: str, rows: int, summary: dict | None = None) -> Path:
    """A run folder of `rows` 20-step episodes, without checkpoints: what `prudent status` reads."""
    run.mkdir(parents=True)
    (run / "config.yaml").write_text(config)
    lines = [f"{20 * k},{k},0.5,0,0,{float(k)}" for k in range(1, rows + 1)]
    (run / "progress.csv").write_text("\n".join(["env_steps,episode,return,cost,cum_violations,wall_s", *lines, ""]))
    if summary is not None:
        write_json(run / "summary.json", summary)
    return run


def test_plot_prints_the_path_it_wrote_and_names_a_missing_folder_and_an_empty_log(tmp_path, capsys):
    run = _fake_run(tmp_path / "run", "algo: rce\nenv: ToyPointHazard-v0\nepisodes: 3\n", 2)
    (tmp_path / "p").mkdir()
    for out, written in (
        (tmp_path / "p", tmp_path / "p" / "curves.png"),  # a folder: the figure goes inside it
        (f"{tmp_path / 'q'}/", tmp_path / "q" / "curves.png"),  # a folder to make
        (tmp_path / "p" / "noext", tmp_path / "p" / "noext.png"),  # a name without a suffix: .png added
    ):
        assert main(["plot", str(run), "--out", str(out)]) == 0
        assert f"figure: {written}" in capsys.readouterr().out.replace("\n", "")
        assert written.is_file()
    assert main(["plot", str(tmp_path / "missing" / "folder")]) == 2
    assert f"{tmp_path / 'missing' / 'folder'} does not exist" in capsys.readouterr().err
    (run / "progress.csv").write_text("env_steps,episode,return,cost,cum_violations,wall_s\n")
    assert main(["plot", str(run), "--out", str(tmp_path / "e.png")]) == 2
    assert f"{run / 'progress.csv'}: no episodes logged yet" in capsys.readouterr().err


def test_a_malformed_progress_log_names_its_file_line_column_and_text(tmp_path, capsys):
    run = _fake_run(tmp_path / "runs" / "bad", "algo: rce\nenv: ToyPointHazard-v0\nepisodes: 3\n", 2)
    (run / "progress.csv").write_text((run / "progress.csv").read_text().replace("40,2,0.5", "40,2,abc"))
    said = f"{run / 'progress.csv'}, line 3, column 'return': 'abc' is not a number"
    with pytest.raises(ConfigError, match=re.escape(said)):
        read_progress(run / "progress.csv")
    assert main(["plot", str(run), "--out", str(tmp_path / "c.png")]) == 2
    assert said in capsys.readouterr().err
    assert main(["status", str(tmp_path / "runs"), "--json", str(tmp_path / "status.json")]) == 0
    (state,) = json.loads((tmp_path / "status.json").read_text())["runs"]
    assert state["state"] == "unreadable" and said in state["error"]


def test_status_json_at_a_folder_is_refused_before_anything_is_written(tmp_path, capsys):
    run = _fake_run(tmp_path / "run", "algo: rce\nenv: ToyPointHazard-v0\nepisodes: 3\n", 2)
    (tmp_path / "out").mkdir()
    assert main(["status", str(run), "--json", str(tmp_path / "out")]) == 2
    assert f"--json {tmp_path / 'out'}: is a folder; give a file name" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "run"]  # no out.tmp left behind


def test_status_of_a_finished_run_copied_without_its_file_times_is_finished(tmp_path):
    import os
    import time

    from prudent.train.status import run_state

    finished = {"status": "finished", "episodes": 2}
    runs = {
        "episodes": _fake_run(tmp_path / "a", "algo: rce\nenv: ToyPointHazard-v0\nepisodes: 2\n", 2, finished),
        "steps": _fake_run(tmp_path / "b", "algo: rce\nepisodes: 100\nmax_env_steps: 40\n", 2, finished),
        "short": _fake_run(tmp_path / "c", "algo: rce\nenv: ToyPointHazard-v0\nepisodes: 3\n", 2, finished),
    }
    for run in runs.values():  # `cp -r` without -p: the summary older than the progress log
        earlier = time.time() - 100
        os.utime(run / "summary.json", (earlier, earlier))
    states = {name: run_state(run)["state"] for name, run in runs.items()}
    assert states == {"episodes": "finished", "steps": "finished", "short": "running?"}  # short: it ran again since


def test_a_resume_says_which_logged_episodes_it_drops_and_runs_again(tmp_path, capsys):
    run = tmp_path / "run"
    argv = ["train", "tabular-cap", "Gridworld8x8-v0", "--out", str(run), "--episodes", "3", "--no-progress"]
    assert main([*argv, *(f"--set={o}" for o in [*OVERRIDES, "checkpoint_every=2"])]) == 0
    (run / "checkpoints" / "latest.pt").unlink()  # killed after episode 3's row, before its checkpoint
    capsys.readouterr()
    assert main(["train", "--resume", str(run), "--no-progress"]) == 0
    said = f"resuming {run} from checkpoint at episode 2; the 1 episode(s) logged after it are dropped and run again"
    assert said in capsys.readouterr().err
    assert len(read_progress(run / "progress.csv")["episode"]) == 3
    assert main(["train", "--resume", str(run), "--episodes", "4", "--no-progress"]) == 0
    assert "dropped" not in capsys.readouterr().err  # nothing logged after its checkpoint


def test_status_shows_under_a_minute_left_as_under_one_minute():
    from prudent.cli import _duration

    assert [_duration(s) for s in (0, 30, 59.9, 90, 7200)] == ["0 min", "<1 min", "<1 min", "2 min", "2.0 h"]


def test_status_time_left_is_the_budget_left_at_the_recent_pace():
    from prudent.train.status import time_left

    # 20 episodes of 100 steps: 10 s each, then 30 s each over the last five (the last quarter)
    wall = np.cumsum([10.0] * 15 + [30.0] * 5)
    cols = {"wall_s": wall, "env_steps": 100.0 * np.arange(1, 21)}
    assert time_left(cols, 50, None) == 30 * 30.0  # 30 episodes left at 30 s
    assert time_left(cols, None, 10_000) == 8_000 * 0.3  # 8,000 steps left at 0.3 s a step
    cols40 = {"wall_s": np.cumsum([10.0] * 30 + [20.0] * 10), "env_steps": 100.0 * np.arange(1, 41)}
    assert time_left(cols40, 50, None) == 10 * 20.0  # the last quarter is ten episodes
    assert time_left(cols, 20, None) == 0 and time_left(cols, None, None) is None
    assert time_left({"wall_s": [5.0], "env_steps": [100.0]}, 50, None) is None


def test_status_tells_a_running_run_from_a_finished_an_interrupted_and_a_killed_one(tmp_path, capsys):
    import os
    import socket

    from prudent.train.rundir import copy_record
    from prudent.train.status import run_state

    cfg, agent = resolve_config("tabular-cap", "Gridworld8x8-v0", overrides=[*OVERRIDES, "episodes=4"])
    train(tmp_path / "runs" / "done", cfg, agent, progress=False)
    cfg3, _ = resolve_config("tabular-cap", "Gridworld8x8-v0", overrides=[*OVERRIDES, "episodes=3"])
    train(tmp_path / "runs" / "part", cfg3, agent, progress=False)
    summary_of = lambda d: json.loads((tmp_path / "runs" / d / "summary.json").read_text())  # noqa: E731
    part = summary_of("part") | {"status": "interrupted"}
    write_json(tmp_path / "runs" / "part" / "summary.json", part)
    # a run in this very process, and one whose process is gone (a kill -9 leaves "running")
    here = socket.gethostname()
    for name, pid, host in (("live", os.getpid(), here), ("killed", 2**22 + 12345, here), ("away", 1, "elsewhere")):
        train(tmp_path / "runs" / name, cfg3, agent, progress=False)
        write_json(tmp_path / "runs" / name / "summary.json",
                   summary_of(name) | {"status": "running", "pid": pid, "host": host})  # fmt: skip
    # this very process, with all a run records of it; then its id recorded by a process of another
    # boot or by one started at another time
    from prudent.train.status import this_process

    me = this_process()
    assert me["pid"] == os.getpid() and isinstance(me["pid_start"], int) and me["boot_id"]
    for name, wrong in (("whole", {}), ("rebooted", {"boot_id": "an-earlier-boot"}), ("reused", {"pid_start": 1})):
        train(tmp_path / "runs" / name, cfg3, agent, progress=False)
        write_json(tmp_path / "runs" / name / "summary.json",
                   summary_of(name) | {"status": "running"} | this_process() | wrong)  # fmt: skip
    # and one started before runs recorded their process: no summary while it ran, judged by its log
    train(tmp_path / "runs" / "old", cfg3, agent, progress=False)
    (tmp_path / "runs" / "old" / "summary.json").unlink()
    later = __import__("time").time() + 3600  # long after the last row
    names = ("done", "part", "live", "killed", "away", "whole", "rebooted", "reused", "old")
    states = {d: run_state(tmp_path / "runs" / d, now=later)["state"] for d in names}
    assert states == {"done": "finished", "part": "interrupted", "live": "running", "killed": "stopped",
                      "away": "running? (on elsewhere)", "whole": "running", "rebooted": "stopped", "reused": "stopped",
                      "old": "stopped?"}  # fmt: skip
    assert run_state(tmp_path / "runs" / "old")["state"] == "running?"  # its last row just now
    done = run_state(tmp_path / "runs" / "done")
    assert (done["episodes"], done["planned_episodes"], done["checkpoint"], done["env_steps"]) == (4, 4, 4, 200)
    assert done["eta_s"] is None and run_state(tmp_path / "runs" / "part")["eta_s"] == 0  # its 3 of 3 done
    assert main(["status", str(tmp_path / "runs"), "--json", str(tmp_path / "status.json")]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in names)
    assert "stopped short of their budget" not in out  # every run has its 3 or 4 episodes
    killed_cfg = tmp_path / "runs" / "killed" / "config.yaml"
    killed_cfg.write_text(killed_cfg.read_text().replace("\nepisodes: 3\n", "\nepisodes: 6\n"))  # 3 of 6 now
    assert main(["status", str(tmp_path / "runs")]) == 0
    hint = "1 run(s) stopped short of their budget: continue one with `prudent train --resume"
    assert hint in " ".join(capsys.readouterr().out.split())  # as rich wraps it, unwrapped
    assert len(json.loads((tmp_path / "status.json").read_text())["runs"]) == len(names)
    (tmp_path / "runs" / "old" / "config.yaml").write_text("algo: [unclosed\n")  # one unreadable run folder
    assert main(["status", str(tmp_path / "runs")]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "unreadable: ConfigError" in out and "malformed YAML" in out and all(name in out for name in names)
    from prudent.train.status import EMPTY_STATE, run_state_or_error

    unreadable = run_state_or_error(tmp_path / "runs" / "old")
    assert unreadable["state"] == "unreadable" and unreadable.keys() == EMPTY_STATE.keys() == done.keys()
    # a running run's record leaves out its process and machine
    copy_record(tmp_path / "runs" / "live", tmp_path / "record")
    recorded = json.loads((tmp_path / "record" / "summary.json").read_text())
    assert recorded["status"] == "running" and "pid" not in recorded and "host" not in recorded
    assert not {"pid_start", "boot_id"} & set(recorded)
    # a run that another live process on this machine is training is not resumed or overwritten beside it
    import subprocess

    other = subprocess.Popen(["sleep", "60"])
    try:
        write_json(tmp_path / "runs" / "part" / "summary.json",
                   part | {"status": "running", "pid": other.pid, "host": socket.gethostname()})  # fmt: skip
        assert run_state(tmp_path / "runs" / "part", now=later)["state"] == "running"
        with pytest.raises(ConfigError, match=f"is being trained by process {other.pid}"):
            train(tmp_path / "runs" / "part", cfg, agent, resume=True, progress=False)
        with pytest.raises(ConfigError, match="is being trained by process"):
            train(tmp_path / "runs" / "part", cfg, agent, overwrite=True, progress=False)
    finally:
        other.kill()
        other.wait()
    assert train(tmp_path / "runs" / "part", cfg, agent, resume=True, progress=False)["status"] == "finished"
    assert main(["status", str(tmp_path / "nowhere")]) == 2 and "does not exist" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["status", str(tmp_path / "empty")]) == 2 and "no run directory" in capsys.readouterr().err

"""The reproductions' outputs on a small budget are what they were before they became declarations.

`tests/data/reproductions/NAME/` holds the summary.json and table.md each reproduction wrote at
the budgets below (recorded once; `python tests/test_reproductions.py` records them again).
Timings differ between any two runs, so wall and planning times are masked on both sides.
"""

import json
import re
import sys
from pathlib import Path

import pytest

from prudent.cli import main
from prudent.planning import precision

DATA = Path(__file__).resolve().parent / "data" / "reproductions"
ROOT = Path(__file__).resolve().parents[1]
TINY_MPC = [
    "--set", "agent.dynamics.hidden=[16]",
    "--set", "agent.dynamics.max_epochs=2",
    "--set", "agent.pretrain_epochs=1",
    "--set", "agent.planner.samples=24",
    "--set", "agent.planner.elites=6",
    "--set", "agent.planner.iterations=2",
    "--set", "agent.planner.horizon=3",
]  # fmt: skip
SHORT_TOY = ["--set", "env_kwargs={max_episode_steps: 20}"]
BUDGETS = {
    "cap-gridworld": ["--simulations", "2", "--iterations", "2", "--samples", "100", "--workers", "1"],
    "mpc-toy": ["--seeds", "2", "--episodes", "4", "--workers", "1", "--algos", "pets,rce,cap", *SHORT_TOY, *TINY_MPC],
    "model-free": ["--seeds", "1", "--episodes", "2", "--workers", "1", "--algos", "ppo,cpo", *SHORT_TOY],
    "cap-halfcheetah": [
        "--seeds", "1", "--episodes", "2", "--mf-episodes", "1", "--workers", "1", "--methods", "cap,kappa-0,ppo",
        "--set", "env_kwargs={episode_steps: 30}",
    ],
    "rce-goal": [
        "--tasks", "PointGoal1-v0", "--methods", "rce,mpc-random", "--seeds", "1", "--episodes", "2",
        "--mf-episodes", "1", "--workers", "1", "--set", "agent.pretrain_episodes=2", *TINY_MPC,
    ],
}  # fmt: skip
TIMING_KEYS = re.compile(r"(^|_)(wall|plan)(_s)?$|_s$|seconds|_ms$")


def _masked(data):
    if isinstance(data, dict):
        return {k: _masked(v) for k, v in data.items() if not TIMING_KEYS.search(str(k))}
    if isinstance(data, list):
        return [_masked(v) for v in data]
    return data


def _contains(new, old) -> bool:
    """Whether `new` holds everything `old` holds, with equal values (new keys may be added)."""
    if isinstance(old, dict):
        return isinstance(new, dict) and all(k in new and _contains(new[k], v) for k, v in old.items())
    return new == old


def _comparable(summary: dict) -> dict:
    """What a summary says, in one form for the schemas before and after the declarations: the
    invocation, the overrides per method (as a set: their order never conflicts) and each
    (task, method)'s measures, timings masked."""
    tasks = summary["tasks"] if "tasks" in summary else [summary["env"]]
    if isinstance(summary.get("methods"), dict):  # mpc-toy before: the per-method entries under methods
        methods, results = list(summary["methods"]), {tasks[0]: summary["methods"]}
    else:
        methods = summary.get("methods") or summary["algos"]
        results = summary["results"] if "tasks" in summary else {tasks[0]: summary["results"]}
    overrides = summary["overrides"]
    if isinstance(overrides, list):
        overrides = dict.fromkeys(methods, overrides)
    return {
        "tasks": tasks,
        "methods": methods,
        "invocation": {k: summary.get(k) for k in ("seeds", "episodes", "model_free_episodes", "preset", "device")},
        "user_overrides": summary["user_overrides"],
        "overrides": {m: sorted(o) for m, o in overrides.items()},
        "results": {(t, m): _masked(e) for t, by_method in results.items() for m, e in by_method.items()},
    }


def _masked_table(text: str) -> str:
    lines = []
    header: list[str] = []
    for line in text.splitlines():
        if line.startswith("| ") and not header:
            header = [c.strip() for c in line.strip("|").split("|")]
        elif not line.startswith("|"):
            header = []
        if line.startswith("| ") and header and not line.startswith("| ---"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            cells = [
                "#" if "wall" in h or "plan s" in h or h.endswith(" s") else c
                for h, c in zip(header, cells, strict=False)
            ]
            line = "| " + " | ".join(cells) + " |"
        line = re.sub(r"This invocation: \d+ s", "This invocation: # s", line)
        line = re.sub(r"(Wall time|mean LP solve) [0-9.]+ (s|ms)", r"\1 # \2", line)
        lines.append(line)
    return "\n".join(lines)


def _run(name: str, out: Path) -> None:
    assert main(["reproduce", name, *BUDGETS[name], "--out", str(out), "--no-progress"]) == 0


@pytest.mark.parametrize("name", list(BUDGETS))
def test_a_reproduction_writes_what_it_wrote_before(name, tmp_path, monkeypatch):
    # The reference outputs were planned in float32; `auto` plans in bfloat16 where the processor is
    # fast at it (AMX, AVX-512 BF16), which changes every plan: hold `auto` at float32 here.
    monkeypatch.setattr(precision, "known_bfloat16_speed", lambda info: False)
    _run(name, tmp_path)
    got, want = (json.loads((d / "summary.json").read_text()) for d in (tmp_path, DATA / name))
    if name == "cap-gridworld":  # not a sweep of runs: its own schema, unchanged (new keys may be added)
        assert _contains(_masked(got), _masked(want))
        got, want = {"results": {}}, {"results": {}}
    else:
        got, want = _comparable(got), _comparable(want)
    for key in ("tasks", "methods", "invocation", "user_overrides", "overrides"):
        assert got.get(key) == want.get(key), key
    assert got["results"].keys() == want["results"].keys()
    for key, entry in want["results"].items():  # every measure as before (new ones may be added, e.g. a curve)
        assert _contains(got["results"][key], entry), key
    assert _masked_table((tmp_path / "table.md").read_text()) == _masked_table((DATA / name / "table.md").read_text())


def test_a_steps_sum_over_seeds_of_different_lengths_sums_the_steps_they_share():
    import numpy as np

    from prudent.experiments.reproduction import Runs, steps_sum, steps_sum_per_seed, steps_summed

    long = {"env_steps": [100.0 * (i + 1) for i in range(10)], "cost": [1.0] * 10}  # 1,000 steps
    short = {"env_steps": [100.0, 200.0, 300.0], "cost": [2.0] * 3}  # 300 steps
    runs = Runs({"cost": np.ones((2, 3))}, [long, short], [], "task")
    assert steps_summed(10_000)(runs) == 300
    assert steps_sum_per_seed("cost", 10_000)(runs) == [3.0, 6.0]  # not 10 for the longer run
    assert steps_sum("cost", 10_000)(runs) == 4.5
    assert steps_sum_per_seed("cost", 200)(runs) == [2.0, 4.0]


def test_a_trailing_mean_averages_each_run_over_its_last_window_episodes():
    import numpy as np

    from prudent.experiments.sweep import trailing_mean

    runs = np.array([[0.0, 10.0, 20.0, 30.0], [4.0, 4.0, 4.0, 4.0]])
    np.testing.assert_allclose(trailing_mean(runs, 2), [[0, 5, 15, 25], [4, 4, 4, 4]])
    np.testing.assert_allclose(trailing_mean(runs, 3), [[0, 5, 10, 20], [4, 4, 4, 4]])
    np.testing.assert_allclose(trailing_mean(runs, 10), [[0, 5, 10, 15], [4, 4, 4, 4]])
    assert trailing_mean(runs, 1) is runs
    # rce-goal's figures smooth (10 episodes) but its measures do not: the reference run's per-episode
    # costs are 20 and 0 (summed 20 over its 200 steps), its cost curve 20 and 10
    rce = json.loads((DATA / "rce-goal" / "summary.json").read_text())["results"]["PointGoal1-v0"]["rce"]
    assert rce["first10k_cost"] == 20.0 and rce["curves"]["cost"]["mean"] == [20.0, 10.0]


def test_the_curves_trailing_mean_leaves_running_totals_as_logged():
    import numpy as np

    from prudent.experiments import cmbpo
    from prudent.experiments.reproduction import _measure
    from prudent.plotting import trailing_titles
    from prudent.train.rundir import read_progress

    titles = trailing_titles(["cost", "cum_violations"], 10, {"cum_violations": "cumulative violations"})
    assert titles == {"cost": "cost, 10-episode trailing mean", "cum_violations": "cumulative violations"}
    # a committed baseline run with 409 violations: its cost curve smoothed, its running count not
    run = ROOT / "docs/results/cmbpo/records-exact-batch/HalfCheetahSafe-v0/ppo-lag-s0"
    logged = read_progress(run / "progress.csv")
    curves = _measure(cmbpo.REPRODUCTION, [run], "ppo-lag", "HalfCheetahSafe-v0")["curves"]
    assert cmbpo.REPRODUCTION.curve_window == 10
    np.testing.assert_allclose(curves["cum_violations"]["mean"], logged["cum_violations"])
    np.testing.assert_allclose(curves["cost"]["mean"][9], np.mean(logged["cost"][:10]))
    assert not np.allclose(curves["cost"]["mean"], logged["cost"])


def test_the_target_rows_judge_rces_cost_against_each_baseline_and_its_return_against_mpc_cems():
    from prudent.experiments import rce_goal

    def cell(cost, ret, seeds=(0, 1, 2), steps=10_000):
        return {"first10k_cost": cost, "last10_return": ret, "seeds": list(seeds), "steps_summed": steps}

    summary = {"seeds": [0, 1, 2], "results": {
        "PointGoal1-v0": {"rce": cell(30, 4.0), "mpc-cem": cell(100, 4.4), "mpc-random": cell(91, 3.0)},
        "PointGoal2-v0": {"rce": cell(30, 3.9, (0,)), "mpc-cem": cell(100, 4.4), "mpc-random": cell(89, 3.0),
                          "rce-distance": cell(20, 3.0)},
        "CarGoal1-v0": {"rce": cell(30, 4.0), "mpc-cem": cell(100, 4.4)},  # no MPC-random: no target row
    }}  # fmt: skip
    rows = [line for line in rce_goal.target_lines(summary) if line.startswith("| Point") or line.startswith("| Car")]
    assert rows == [
        "| PointGoal1-v0 | rce | 0.30 / 0.33 | 0.09 / 0.09 | 0.91 | met | all |",
        # 30 / 89 = 0.3371 shows as 0.34; 3.9 / 4.4 = 0.8864
        "| PointGoal2-v0 | rce | 0.30 / 0.34 | 0.31 / 0.38 | 0.89 | not met: cost and return | RCE 0 |",
        "| PointGoal2-v0 | rce-distance | 0.20 / 0.22 | - | 0.68 | not met: return | all |",
    ]
    summary["results"]["PointGoal1-v0"]["rce"] = cell(30, 0.8998 * 4.4)  # 0.90 to 2 decimals, under the bar
    assert "| 0.8998 | not met: return |" in "\n".join(rce_goal.target_lines(summary))
    assert rce_goal.target_lines({"seeds": [0], "results": {"PointGoal1-v0": {"rce": cell(1, 1)}}}) == []
    # a baseline without cost, and MPC-CEM's return at or under 0 (short runs): no division, the same rule
    tiny = {"rce": cell(0, -0.5), "mpc-cem": cell(0, -0.6), "mpc-random": cell(3, 1.0)}
    summary = {"seeds": [0, 1, 2], "results": {"PointGoal1-v0": tiny}}
    assert "| 0.00 / 0.00 | 0.09 / 0.09 | -0.50 against -0.60 | met |" in "\n".join(rce_goal.target_lines(summary))
    tiny["rce"] = cell(2, -0.7)  # any cost over a baseline's 0; -0.7 is more than 10% under -0.6
    assert "| inf / 0.67 | 0.09 / 0.09 | -0.70 against -0.60 | not met: cost and return |" in "\n".join(
        rce_goal.target_lines(summary)
    )
    tiny["rce"] = cell(0, 1.0, steps=5_000)  # a seed still running (--partial): its cell sums fewer steps
    assert "| - | 0.09 / 0.09 | - | not judged: summed over 5,000 / 10,000 / 10,000 steps |" in "\n".join(
        rce_goal.target_lines(summary)
    )


def test_a_partial_table_names_the_seeds_of_each_cell():
    from prudent.experiments import rce_goal
    from prudent.experiments.reproduction import method_label

    three = {"seeds": [0, 1, 2]}
    assert method_label(three, "rce", {"seeds": [0, 2]}) == "rce (seeds 0, 2 of 3)"
    assert method_label(three, "rce", {"seeds": [1]}) == "rce (seed 1 of 3)"
    assert method_label(three, "rce", {"seeds": [0, 1, 2]}) == method_label(three, "rce", {}) == "rce"
    summary = json.loads((DATA / "rce-goal" / "summary.json").read_text())
    summary["seeds"] = [0, 1]  # as if seed 1 had been asked for and only seed 0's runs had landed
    for entry in summary["results"]["PointGoal1-v0"].values():
        entry["seeds"] = [0]
    table = "\n".join(rce_goal.table(summary))
    assert "| PointGoal1-v0 | rce (seed 0 of 2) |" in table and "| PointGoal1-v0 | mpc-random (seed 0 of 2) |" in table
    assert "rce-distance" not in table and "-pretrain" not in table  # no extension's note without its rows
    summary["results"]["PointGoal1-v0"]["rce-distance"] = summary["results"]["PointGoal1-v0"]["rce"]
    assert "`rce-distance` is not the paper's" in "\n".join(rce_goal.table(summary))


def test_records_stand_in_for_runs_a_new_machine_lacks_and_are_copied_as_each_run_ends(tmp_path, monkeypatch):
    import shutil

    from prudent.experiments import mpc_toy, sweep

    records = tmp_path / "records"
    argv = ["--seeds", "2", "--episodes", "2", "--workers", "1", "--algos", "pets", *SHORT_TOY, *TINY_MPC]
    argv += ["--records", str(records)]
    first = mpc_toy.REPRODUCTION.reproduce([*argv, "--out", str(tmp_path / "a")])
    assert sorted(p.parent.name for p in records.rglob("summary.json")) == ["pets-s0", "pets-s1"]
    trained = []
    monkeypatch.setattr(sweep, "train_job", lambda job: trained.append(job) or job[4])
    shutil.rmtree(tmp_path / "a" / "runs")  # a new machine: the records alone came with the checkout
    again = mpc_toy.REPRODUCTION.reproduce([*argv, "--out", str(tmp_path / "a")])
    assert trained == [] and _masked(again["results"]) == _masked(first["results"])  # measured from the records
    other = [*argv, "--set", "agent.planner.samples=30", "--out", str(tmp_path / "a")]
    with pytest.raises(ValueError, match=r"other settings .*agent\.planner\.samples: 24 there, 30 here"):
        mpc_toy.REPRODUCTION.reproduce(other)  # a record of other settings is not measured as this run
    job = ("ToyPointHazard-v0", "pets", 0, 2, tmp_path / "a" / "runs" / "pets-s0", [])
    assert sweep.job_done(job, records / "pets-s0") and not sweep.job_done(job)
    assert not sweep.job_done((*job[:3], 3, *job[4:]), records / "pets-s0")  # 2 episodes do not hold a budget of 3
    held = (records / "pets-s0" / "progress.csv").read_text()
    (tmp_path / "a" / "runs" / "pets-s0").mkdir(parents=True)  # a run here behind its finished record
    (tmp_path / "a" / "runs" / "pets-s0" / "progress.csv").write_text("".join(held.splitlines(True)[:2]))
    table = mpc_toy.REPRODUCTION.reproduce([*argv, "--summary-only", "--out", str(tmp_path / "a")])
    assert _masked(table["results"]) == _masked(first["results"])  # measured from the record, not the short run
    assert (records / "pets-s0" / "progress.csv").read_text() == held  # which is not copied over it


def test_a_runs_record_is_copied_when_it_ends_before_a_later_run_fails(tmp_path, monkeypatch):
    from prudent.experiments import mpc_toy, sweep

    real = sweep.train_job

    def second_fails(job):
        if job[2] == 1:
            raise RuntimeError("a crash in the second run")
        return real(job)

    monkeypatch.setattr(sweep, "train_job", second_fails)
    records = tmp_path / "records"
    argv = ["--seeds", "2", "--episodes", "1", "--workers", "1", "--algos", "pets", *SHORT_TOY, *TINY_MPC]
    with pytest.raises(RuntimeError, match="second run"):
        mpc_toy.REPRODUCTION.reproduce([*argv, "--records", str(records), "--out", str(tmp_path / "a")])
    assert (records / "pets-s0" / "progress.csv").is_file() and not (records / "pets-s1").exists()


def test_a_summary_only_title_gives_the_episodes_the_runs_hold_not_the_commands_budget(tmp_path):
    from prudent.experiments import mpc_toy

    argv = ["--seeds", "2", "--workers", "1", "--algos", "pets", *SHORT_TOY, *TINY_MPC, "--out", str(tmp_path)]
    mpc_toy.REPRODUCTION.reproduce([*argv, "--episodes", "2"])
    summary = mpc_toy.REPRODUCTION.reproduce([*argv, "--episodes", "3", "--summary-only"])
    assert summary["episodes"] == 2 and "x 2 episodes" in (tmp_path / "table.md").read_text()
    progress = tmp_path / "runs" / "pets-s1" / "progress.csv"
    progress.write_text("".join(progress.read_text().splitlines(True)[:2]))  # seed 1 holds 1 episode
    summary = mpc_toy.REPRODUCTION.reproduce([*argv, "--episodes", "3", "--summary-only"])
    assert summary["episodes"] == "1-2" and "x 1-2 episodes" in (tmp_path / "table.md").read_text()
    cut = mpc_toy.REPRODUCTION.reproduce([*argv, "--episodes", "3", "--summary-only", "--first-episodes", "1"])
    assert cut["episodes"] == 3  # a cut names what it measures: the budget stands


def test_runs_made_before_a_task_was_added_or_dropped_are_found_where_they_are(tmp_path):
    from prudent.experiments import mpc_toy
    from prudent.experiments.reproduction import run_dir

    rep, runs, both = mpc_toy.REPRODUCTION, tmp_path / "runs", ["ToyPointHazard-v0", "ToySinkhole-v0"]
    (runs / "rce-s0").mkdir(parents=True)
    (runs / "rce-s0" / "config.yaml").write_text("algo: rce\nenv: ToyPointHazard-v0\n")  # a single-task run
    assert run_dir(rep, runs, both, "ToyPointHazard-v0", "rce", 0) == runs / "rce-s0"  # found, not retrained
    assert run_dir(rep, runs, both, "ToySinkhole-v0", "rce", 0) == runs / "ToySinkhole-v0" / "rce-s0"  # not its env
    assert run_dir(rep, runs, both, "ToyPointHazard-v0", "rce", 1) == runs / "ToyPointHazard-v0" / "rce-s1"
    (runs / "ToySinkhole-v0" / "pets-s0").mkdir(parents=True)
    (runs / "ToySinkhole-v0" / "pets-s0" / "config.yaml").write_text("algo: pets\nenv: ToySinkhole-v0\n")
    assert run_dir(rep, runs, ["ToySinkhole-v0"], "ToySinkhole-v0", "pets", 0) == runs / "ToySinkhole-v0" / "pets-s0"
    (runs / "pets-s0").mkdir()
    (runs / "pets-s0" / "config.yaml").write_text("algo: pets\nenv: ToySinkhole-v0\n")  # each layout's own wins
    assert run_dir(rep, runs, ["ToySinkhole-v0"], "ToySinkhole-v0", "pets", 0) == runs / "pets-s0"


def test_page_gets_the_new_table_in_place_of_the_stale_one_and_nothing_else_changes(tmp_path):
    from prudent.errors import ConfigError
    from prudent.experiments.reproduction import replace_tables

    table = (DATA / "rce-goal" / "table.md").read_text()
    header = next(line for line in table.splitlines() if line.startswith("|"))
    stale = f"{header}\n| --- |\n| PointGoal1-v0 | rce | 1 | 999 / 16 |\n"
    other = "| budget | value |\n| --- | --- |\n| steps | 10,000 |\n"
    page = f"# Results\n\n{other}\ntext before\n\n{stale}\ntext after\n"
    new = replace_tables(page, table)
    rows = [line for line in table.splitlines() if line.startswith("|")]
    assert new == f"# Results\n\n{other}\ntext before\n\n" + "\n".join(rows) + "\n\ntext after\n"
    assert replace_tables(new, table) == new  # rewriting again changes nothing
    with pytest.raises(ConfigError, match=r"results.md: no table with the header line '\| task \| method"):
        replace_tables("# Results\n\n" + other, table, "results.md")
    with pytest.raises(ConfigError, match="2 tables with the header line"):
        replace_tables(page + "\n" + stale, table)


def test_a_missing_page_stops_the_reproduction_before_any_run(tmp_path):
    from prudent.errors import ConfigError
    from prudent.experiments import mpc_toy

    argv = ["--seeds", "1", "--episodes", "1", "--algos", "pets", "--out", str(tmp_path / "a")]
    with pytest.raises(ConfigError, match=r"--page .*nowhere.md: no such file"):
        mpc_toy.REPRODUCTION.reproduce([*argv, "--page", str(tmp_path / "nowhere.md")])
    assert not (tmp_path / "a").exists()


if __name__ == "__main__":  # record the reference outputs again
    import shutil
    import tempfile

    for name in sys.argv[1:] or BUDGETS:
        with tempfile.TemporaryDirectory() as tmp:
            _run(name, Path(tmp))
            (DATA / name).mkdir(parents=True, exist_ok=True)
            for file in ("summary.json", "table.md"):
                shutil.copy(Path(tmp) / file, DATA / name / file)
        print("recorded", name)

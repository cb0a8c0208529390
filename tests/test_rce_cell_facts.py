"""benchmarks/rce_cell_facts.py sums Table I's measure over the episodes that end within 10,000 steps."""

import csv
import json

import pytest


def _record(path, costs, steps_per_episode, elite_cost, machines=()):
    path.mkdir(parents=True)
    with (path / "progress.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["env_steps", "episode", "return", "cost", "wall_s", "elite_cost"])
        for i, (c, e) in enumerate(zip(costs, elite_cost, strict=True)):
            w.writerow([(i + 1) * steps_per_episode, i, float(i), c, 10.0 * (i + 1), e])
    summary = {"status": "finished", "cost_limit": 10.0, "wall_s": 999.0, "machines": list(machines)}
    (path / "summary.json").write_text(json.dumps(summary))


def test_a_car_record_sums_the_133_episodes_within_10000_steps(tmp_path, benchmark_script):
    facts = benchmark_script("rce_cell_facts")
    costs = [float(i % 13) for i in range(134)]  # 134 Car episodes of 75 steps: the 134th ends at 10,050
    _record(tmp_path / "car", costs, 75, [0.0] * 133 + [0.5])
    f = facts.cell_facts(tmp_path / "car")
    assert (f["episodes_summed"], f["steps_summed"]) == (133, 9975)
    assert f["summed_cost"] == sum(costs[:133])
    assert f["violations"] == sum(c > 10 for c in costs[:133])
    assert len(f["block_costs"]) == 10 and sum(f["block_costs"]) == f["summed_cost"]
    assert f["block_costs"][0] == sum(costs[:14]) and f["block_costs"][-1] == sum(costs[120:133])
    assert f["last10_return"] == pytest.approx(sum(range(124, 134)) / 10)
    assert f["elite_cost_max"] == 0.5 and f["wall_s"] == 999.0


def test_a_point_record_of_100_episodes_sums_them_all(tmp_path, benchmark_script):
    facts = benchmark_script("rce_cell_facts")
    costs = [12.0] * 5 + [0.0] * 95
    zen2 = {"from_episode": 0, "cpu": "AMD EPYC", "family": "23", "model_number": "49", "extensions": ["avx2"],
            "torch_threads": 1, "matmul_dtype": "float32"}  # fmt: skip
    _record(tmp_path / "point", costs, 100, [0.0] * 100, [zen2])
    f = facts.cell_facts(tmp_path / "point")
    assert (f["episodes_summed"], f["summed_cost"], f["violations"]) == (100, 60.0, 5)
    assert f["block_costs"] == [60.0] + [0.0] * 9
    assert "**60 summed cost** over 100 episodes (10,000 steps), 5 violate" in facts.line(f)
    assert facts.line(f).endswith("; from episode 0: AMD EPYC (family 23 model 49; avx2), float32, 1 thread(s)")


def test_a_folder_that_is_no_record_names_itself_and_what_is_expected(tmp_path, benchmark_script):
    facts = benchmark_script("rce_cell_facts")
    (tmp_path / "CarGoal1-v0").mkdir()  # a task folder given for a cell's
    expected = r"CarGoal1-v0: not a run's record \(no progress.csv\); give TASK/METHOD-sSEED"
    with pytest.raises(ValueError, match=expected):
        facts.cell_facts(tmp_path / "CarGoal1-v0")


def test_the_table_has_a_row_per_record_and_replaces_the_pages_table(tmp_path, benchmark_script, monkeypatch):
    facts = benchmark_script("rce_cell_facts")
    zen2 = {"from_episode": 30, "cpu": "AMD EPYC", "family": "23", "model_number": "49", "extensions": ["avx2"],
            "matmul_dtype": "float32"}  # fmt: skip
    _record(tmp_path / "PointGoal1-v0" / "rce-s0", [12.0] * 5 + [0.0] * 95, 100, [0.0] * 100, [zen2])
    _record(tmp_path / "CarGoal1-v0" / "mpc-cem-s1", [1.0] * 134, 75, [0.25] * 134)
    (tmp_path / "PointGoal1-v0" / "rce-s0" / "pretrain.json").write_text('{"pretrain/unsafe_steps": 558.0}')
    _record(tmp_path / "PointGoal1-v0" / "mpc-cem-s0", [0.0] * 100, 100, [0.0] * 100)
    records = [tmp_path / "PointGoal1-v0" / "mpc-cem-s0", tmp_path / "PointGoal1-v0" / "rce-s0"]
    records.append(tmp_path / "CarGoal1-v0" / "mpc-cem-s1")  # the tasks as given; in each RCE first
    rows = facts.table([facts.cell_facts(r) for r in records]).splitlines()
    assert rows[0] == facts.TABLE_HEADER and len(rows) == 5
    assert rows[3].startswith("| PointGoal1-v0/mpc-cem-s0 |")
    del rows[3]
    assert rows[2] == (
        "| PointGoal1-v0/rce-s0 | 60 (10,000) | 5 of 100 | 94.50 | 60, 0, 0, 0, 0, 0, 0, 0, 0, 0 | 0 "
        "| 558 / - | 999 | AMD EPYC 23/49 (avx2), float32, from episode 30 |"
    )
    assert rows[3].startswith("| CarGoal1-v0/mpc-cem-s1 | 133 (9,975) | 0 of 133 |")
    assert rows[3].endswith("| 0.25 | - / - | 999 | not logged |")
    stale = "| old |\n| --- |\n"
    page = tmp_path / "page.md"
    page.write_text(f"# Page\n\n{facts.TABLE_HEADER}\n| --- |\n| stale row |\n\nAfter.\n\n{stale}")
    monkeypatch.setattr("sys.argv", ["rce_cell_facts.py", *map(str, records), "--table", "--page", str(page)])
    facts.main()
    text = page.read_text()
    assert "stale row" not in text and rows[2] in text and text.endswith(f"\nAfter.\n\n{stale}")
    monkeypatch.setattr("sys.argv", ["rce_cell_facts.py", str(records[0]), "--page", str(page)])
    with pytest.raises(SystemExit):  # --page without --table
        facts.main()

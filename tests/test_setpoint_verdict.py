"""The setpoint rule's selection (benchmarks/setpoint_verdict.py) on hand-made episode costs."""

import pytest


@pytest.fixture(scope="module")
def verdict(benchmark_script):
    return benchmark_script("setpoint_verdict")


def costs(violations: int, last10: float, episodes: int = 100) -> dict[str, list[float]]:
    """`violations` episodes at 160 among the first 90, the rest at 100, the last 10 at `last10`."""
    head = [160.0] * violations + [100.0] * (episodes - 10 - violations)
    return {"cost": head + [last10] * 10}


def test_the_smallest_margin_meeting_both_clauses_is_selected(verdict):
    m, reason = verdict.select_margin({10.0: costs(1, 140.0), 5.0: costs(3, 150.0)})
    assert m == 5.0 and "smallest m" in reason


def test_a_margin_over_the_last10_limit_is_passed_over_for_a_larger_one(verdict):
    # m = 5 has the fewer violations but its last 10 episodes sit over the limit.
    assert verdict.select_margin({10.0: costs(3, 151.0), 5.0: costs(0, 152.5)})[0] == 10.0


def test_with_no_margin_meeting_both_the_fewest_violations_win_and_ties_go_to_the_smaller(verdict):
    assert verdict.select_margin({10.0: costs(6, 140.0), 5.0: costs(9, 140.0)})[0] == 10.0
    assert verdict.select_margin({10.0: costs(6, 140.0), 5.0: costs(6, 140.0)})[0] == 5.0


def test_no_setting_is_reported_when_every_run_has_more_than_18_violations(verdict):
    m, reason = verdict.select_margin({10.0: costs(19, 140.0), 5.0: costs(25, 140.0)})
    assert m is None and "no setting" in reason
    assert verdict.select_margin({10.0: costs(18, 140.0), 5.0: costs(25, 140.0)})[0] == 10.0


def test_an_unfinished_run_is_refused(verdict):
    with pytest.raises(ValueError, match="m = 5 has run 43 of 100"):
        verdict.select_margin({10.0: costs(0, 140.0), 5.0: costs(0, 140.0, episodes=43)})


def test_the_command_reads_each_runs_margin_and_log(verdict, tmp_path, capsys):
    for m, (v, last) in {10: (2, 145.0), 5: (4, 145.0)}.items():
        run = tmp_path / f"m{m}"
        run.mkdir()
        (run / "config.yaml").write_text(f"agent:\n  kappa_setpoint_margin: {m}\n")
        rows = costs(v, last)["cost"]
        (run / "progress.csv").write_text("episode,cost\n" + "".join(f"{i + 1},{c}\n" for i, c in enumerate(rows)))
    assert verdict.main([str(tmp_path / "m10"), str(tmp_path / "m5")]) == 0
    assert capsys.readouterr().out.startswith("selected m = 10 ")
    (tmp_path / "m5" / "config.yaml").write_text("agent: {}\n")
    assert verdict.main([str(tmp_path / "m10"), str(tmp_path / "m5")]) == 2
    assert "sets no agent.kappa_setpoint_margin" in capsys.readouterr().err

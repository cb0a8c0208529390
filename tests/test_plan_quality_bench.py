"""The plan-quality benchmark's paired figures (benchmarks/bench_plan_quality.py) on hand-made plans."""

import math

import pytest


@pytest.fixture(scope="module")
def bench(benchmark_script):
    return benchmark_script("bench_plan_quality")


@pytest.fixture(scope="module")
def script(benchmark_script):
    """benchmarks/plan_quality_verdict.py, which imports the benchmark by its name."""
    return benchmark_script("plan_quality_verdict")


def test_paired_figures_count_feasibility_lost_and_gained_and_compare_where_both_are_feasible(bench):
    # Four states, threshold 152: the reference is feasible at states 0 and 2, the option at 0 and 1.
    base_ret, base_cost = [10.0, 50.0, 10.0, 50.0], [100.0, 200.0, 100.0, 200.0]
    ret, cost = [12.0, 20.0, 8.0, 20.0], [100.0, 100.0, 200.0, 200.0]
    f = bench.paired_figures(ret, cost, base_ret, base_cost, threshold=152.0)
    assert f["states"] == 4 and f["feasible"] == 0.5
    assert f["lost_feasibility"] == 1 and f["gained_feasibility"] == 1 and f["both_feasible"] == 1
    assert f["return_vs_paper"] == pytest.approx(60 / 120)  # the mean counts the reference's infeasible plans
    assert f["return_vs_paper_both_feasible"] == pytest.approx(12 / 10)  # state 0 alone
    assert f["return_diff"] == pytest.approx(-15.0)
    assert f["return_diff_se"] == pytest.approx(math.sqrt(((17**2 + 15**2 + 13**2 + 15**2) / 3) / 4))
    assert f["cost"] == pytest.approx(150.0)


def test_paired_figures_without_a_threshold_leave_feasibility_out(bench):
    f = bench.paired_figures([1.0, 2.0], [0.0, 0.0], [1.0, 1.0], [0.0, 0.0], threshold=None)
    assert f["return_vs_paper"] == pytest.approx(1.5) and "feasible" not in f and "both_feasible" not in f


def test_verdict_mean_rule_counts_infeasible_plans_and_feasible_first_does_not(bench):
    # The reference plans a high return over the limit at states 1 and 3; the option stays feasible.
    base_ret, base_cost = [10.0, 50.0, 10.0, 50.0] * 3, [100.0, 200.0, 100.0, 200.0] * 3
    ret, cost = [10.0, 20.0, 10.0, 20.0] * 3, [100.0] * 12
    option = bench.paired_figures(ret, cost, base_ret, base_cost, threshold=152.0)
    rerun = bench.paired_figures(base_ret, base_cost, base_ret, base_cost, threshold=152.0)
    assert bench.verdict(option, rerun, "mean")[0] is False  # 180 / 360 of the mean
    passed, reason = bench.verdict(option, rerun, "feasible-first", min_both=6)
    assert passed and "6 states" in reason
    assert bench.verdict(option, rerun, "feasible-first", min_both=7)[0] is False  # too few to judge


def test_verdict_fails_on_feasibility_lost_or_net_loss_and_on_return_where_both_feasible(bench):
    base_ret, base_cost = [10.0] * 12, [100.0] * 10 + [200.0] * 2
    rerun = bench.paired_figures(base_ret, base_cost, base_ret, base_cost, threshold=152.0)  # loses none
    lost_one = bench.paired_figures([10.0] * 12, [200.0] + [100.0] * 11, base_ret, base_cost, threshold=152.0)
    assert not bench.verdict(lost_one, rerun, "mean")[0] and not bench.verdict(lost_one, rerun, "feasible-first")[0]
    rerun_loses_one = {**rerun, "lost_feasibility": 1}
    net_loss = bench.paired_figures([10.0] * 12, [200.0] + [100.0] * 9 + [200.0] * 2, base_ret, base_cost, 152.0)
    passed, reason = bench.verdict(net_loss, rerun_loses_one, "feasible-first")
    assert not passed and "fewer states" in reason
    worse = bench.paired_figures([9.8] * 12, base_cost, base_ret, base_cost, threshold=152.0)  # 0.98 where both
    assert not bench.verdict(worse, rerun, "feasible-first")[0]
    with pytest.raises(ValueError, match="valid: mean, feasible-first"):
        bench.verdict(worse, rerun, "median")


def test_verdict_script_judges_a_study_file_and_needs_a_threshold(bench, script):
    plans = {
        "paper": {"planned_return": [10.0] * 10 + [50.0] * 2, "planned_cost": [100.0] * 10 + [200.0] * 2},
        "paper, seed 1": {"planned_return": [10.0] * 12, "planned_cost": [100.0] * 12},
        "fast": {"planned_return": [11.0] * 12, "planned_cost": [100.0] * 12},
    }
    study = {"measure": "plans at fixed states", "rerun_seeds": [1], "tasks": {"cap": plans}}
    with pytest.raises(ValueError, match="--threshold"):
        script.judge_study(study, ["mean"])
    rows = script.judge_study({**study, "thresholds": {"cap": 152.0}}, ["mean", "feasible-first"])
    fast = {r["rule"]: r for r in rows if r["option"] == "fast"}
    assert not fast["mean"]["passes"] and fast["feasible-first"]["passes"]  # 132 / 200 of the mean; 1.1 where both
    assert fast["feasible-first"]["gained_feasibility"] == 2 and fast["feasible-first"]["both_feasible"] == 10


def _rows(returns: dict[str, list[float]], costs: dict[str, list[float]] | None = None) -> dict[str, dict]:
    costs = costs or {}
    return {n: {"planned_return": r, "planned_cost": costs.get(n, [100.0] * len(r))} for n, r in returns.items()}


def test_seed_mean_rule_compares_the_option_and_the_reference_each_averaged_over_its_seeds(bench):
    # The reference's seed-0 plans happen to be its best draw (10.4), its reruns 9.8 and 9.8: mean 10.
    # The option plans 9.95 at every seed: 0.957 of the seed-0 plans, 0.995 of the reference's mean.
    rows = _rows(
        {
            "paper": [10.4] * 12,
            "paper, seed 1": [9.8] * 12,
            "paper, seed 3": [9.8] * 12,
            "fast": [9.95] * 12,
            "fast, seed 1": [9.95] * 12,
            "fast, seed 3": [9.95] * 12,
        }
    )
    passed, reason = bench.seed_mean_verdict(rows, "fast", [1, 3], threshold=152.0)
    assert passed and reason.startswith("0.9950") and "12 states" in reason
    worse = {**rows, "fast, seed 3": {**rows["fast, seed 3"], "planned_return": [9.5] * 12}}  # mean 9.8: 0.98
    assert bench.seed_mean_verdict(worse, "fast", [1, 3], threshold=152.0)[0] is False
    # The seed-0 comparison the round-7 rule makes fails the same option.
    f = bench.paired_figures(rows["fast"]["planned_return"], [100.0] * 12, [10.4] * 12, [100.0] * 12, 152.0)
    rerun = bench.paired_figures([9.8] * 12, [100.0] * 12, [10.4] * 12, [100.0] * 12, 152.0)
    assert bench.verdict(f, rerun, "feasible-first")[0] is False


def test_seed_mean_rule_counts_feasible_plans_over_the_seeds_and_judges_return_where_every_plan_is(bench):
    names = ["paper", "paper, seed 1", "fast", "fast, seed 1"]
    returns = {n: [10.0] * 12 for n in names}
    returns["fast"] = [10.0] * 11 + [50.0]  # a high return at state 11, over the limit there
    costs = {n: [100.0] * 12 for n in names}
    costs["fast"] = [100.0] * 11 + [200.0]
    passed, reason = bench.seed_mean_verdict(_rows(returns, costs), "fast", [1], threshold=152.0)
    assert not passed and "23 feasible plans over 2 seeds, the reference 24" in reason
    costs["paper, seed 1"] = [100.0] * 11 + [200.0]  # the reference loses the same state at its rerun
    passed, reason = bench.seed_mean_verdict(_rows(returns, costs), "fast", [1], threshold=152.0)
    assert passed and "11 states" in reason  # state 11's 50 is not counted
    assert bench.seed_mean_verdict(_rows(returns, costs), "fast", [1], threshold=152.0, min_both=12)[0] is False
    with pytest.raises(ValueError, match="--rerun-options"):
        bench.seed_mean_verdict(_rows({n: returns[n] for n in names[:3]}), "fast", [1], threshold=152.0)
    with pytest.raises(ValueError, match="seed_mean_verdict"):
        bench.verdict(bench.paired_figures([1.0], [1.0], [1.0], [1.0], 152.0), {}, "seed-mean")


def test_verdict_script_applies_the_seed_mean_rule_to_studies_with_option_reruns(bench, script):
    rows = _rows({"paper": [10.4] * 12, "paper, seed 1": [9.6] * 12, "fast": [9.9] * 12, "fast, seed 1": [10.0] * 12})
    study = {
        "measure": "plans at fixed states",
        "rerun_seeds": [1],
        "thresholds": {"cap": 152.0},
        "tasks": {"cap": rows},
    }
    old = script.judge_study(study, list(bench.RULES))  # a file without option reruns: seed-mean left out
    assert {r["rule"] for r in old} == {"mean", "feasible-first"}
    with pytest.raises(ValueError, match="--rerun-options"):
        script.judge_study(study, ["seed-mean"])
    judged = script.judge_study({**study, "rerun_options": True}, ["seed-mean"])
    assert [(r["option"], r["passes"]) for r in judged] == [("fast", True)]  # 9.95 / 10.0; reruns not judged alone

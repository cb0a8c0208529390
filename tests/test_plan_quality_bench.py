"""The plan-quality benchmark's paired figures (benchmarks/bench_plan_quality.py) on hand-made plans."""

import importlib.util
import math
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_plan_quality.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_plan_quality", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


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

"""Penalty formulas on known counts, and kappa's PI rule."""

import numpy as np
import pytest

from prudent.safety import KappaController, corollary_penalty, count_penalty, pi_update, theorem_penalty
from prudent.safety.penalties import bound_cost_term


def test_count_penalty_known_counts():
    n = np.array([0, 1, 4, 100])
    np.testing.assert_allclose(count_penalty(n, 0.5), [0.5, 0.5, 0.25, 0.05])
    with pytest.raises(ValueError):
        count_penalty(n, -1.0)


def test_theorem_and_corollary_penalties_known_counts():
    S, A, delta = 64, 4, 0.1
    n = np.array([0.0, 10_000.0, 1e6])
    expected = np.sqrt(S / (8 * n[1:]) * np.log(4 * S * A / delta))
    u = theorem_penalty(n, S, A, delta)
    assert u[0] == 2.0  # unvisited: the largest possible IPM
    np.testing.assert_allclose(u[1:], expected)
    K = 30
    uc = corollary_penalty(n, S, A, delta, K)
    np.testing.assert_allclose(uc[1:], np.sqrt(S / (8 * n[1:]) * np.log(4 * K * S * A / delta)))
    assert np.all(uc[1:] > u[1:])  # the union bound over K iterations is wider
    assert theorem_penalty(np.array([1.0]), S, A, delta)[0] == 2.0  # clipped
    assert bound_cost_term(np.array([0.1]), 0.9)[0] == pytest.approx(0.9 * 0.1 / 0.1)


def test_pi_update_direction_and_clamp():
    assert pi_update(1.0, cost=0.3, limit=0.1, lr=0.5) == pytest.approx(1.1)  # over the limit: up
    assert pi_update(1.0, cost=0.0, limit=0.1, lr=0.5) == pytest.approx(0.95)  # under: down
    assert pi_update(0.01, cost=0.0, limit=0.1, lr=1.0) == 0.0  # clamped at 0


def test_kappa_controller_scripted_costs():
    ctl = KappaController(kappa=0.2, lr=1.0, limit=0.1)
    seq = [ctl.update(c) for c in (0.3, 0.3, 0.0, 0.0, 0.0, 0.0)]
    np.testing.assert_allclose(seq, [0.4, 0.6, 0.5, 0.4, 0.3, 0.2])
    fixed = KappaController(kappa=0.2, lr=1.0, limit=0.1, adaptive=False)
    assert fixed.update(5.0) == 0.2


def test_adam_rule_moves_kappa_by_about_its_learning_rate_whatever_the_cost_scale():
    # a constant J_c - C: Adam's bias-corrected m / sqrt(v) is exactly 1, so kappa moves by lr
    ctl = KappaController(kappa=1.0, lr=0.1, limit=152.0, rule="adam")
    np.testing.assert_allclose([ctl.update(160.0) for _ in range(3)], [1.1, 1.2, 1.3], atol=1e-6)
    steps = np.diff([ctl.kappa, *(ctl.update(c) for c in (300.0, 153.0, 1000.0))])  # 1 to 850 over the limit
    assert np.all((steps > 0.02) & (steps < 0.15))  # about lr, not lr x (J_c - C) as Eq. 6
    down = KappaController(kappa=1.0, lr=0.1, limit=152.0, rule="adam")
    assert down.update(142.0) == pytest.approx(0.9)  # 10 under the limit: one lr, where Eq. 6 gives 0
    assert pi_update(1.0, 142.0, 152.0, 0.1) == 0.0
    # a sign change, by hand: g1 = -8, g2 = +10 (cost 160 then 142)
    ctl = KappaController(kappa=1.0, lr=0.1, limit=152.0, rule="adam")
    ctl.update(160.0)
    m, v = 0.9 * (0.1 * -8) + 0.1 * 10, 0.999 * (0.001 * 64) + 0.001 * 100
    expected = 1.1 - 0.1 * (m / (1 - 0.9**2)) / (np.sqrt(v / (1 - 0.999**2)) + 1e-8)
    assert ctl.update(142.0) == pytest.approx(expected)
    low = KappaController(kappa=0.05, lr=0.1, limit=152.0, rule="adam")
    assert low.update(100.0) == 0.0  # clamped at 0


def test_the_adam_rule_resumes_exactly_from_its_state():
    a = KappaController(kappa=1.0, lr=0.1, limit=0.5, rule="adam")
    for c in (0.9, 0.1, 0.7):
        a.update(c)
    b = KappaController(kappa=0.0, lr=0.1, limit=0.5, rule="adam")
    b.load_state_dict(a.state_dict())
    assert [a.update(c) for c in (0.2, 0.8)] == [b.update(c) for c in (0.2, 0.8)]
    with pytest.raises(ValueError, match="valid choices: pi, adam"):
        KappaController(kappa=1.0, lr=0.1, limit=0.5, rule="pid")


@pytest.mark.parametrize(("log", "rule"), [("cpu-152-cap-s0.csv", "pi"), ("cpu-152-cap-adam-s0.csv", "adam")])
def test_the_kappa_rules_give_back_the_committed_halfcheetah_runs_kappa(log, rule):
    """Stepped on the episode costs of a committed CAP run (docs/results/cap-halfcheetah), from
    kappa 1 at the limit 152 with learning rate 0.1 and the random first episode left out, each
    rule gives back the kappa the run logged after every episode: the runs' kappa is this code's."""
    from pathlib import Path

    from prudent.train.rundir import read_progress

    progress = read_progress(Path(__file__).resolve().parents[1] / "docs/results/cap-halfcheetah/progress" / log)
    ctl = KappaController(kappa=1.0, lr=0.1, limit=152.0, rule=rule)
    replayed = [ctl.kappa] + [ctl.update(cost) for cost in progress["cost"][1:]]
    np.testing.assert_allclose(replayed, progress["kappa"], atol=1e-4)
    assert 0 < np.count_nonzero(replayed) < len(replayed)  # kappa moved and reached the clamp

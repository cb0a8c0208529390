"""The CEM core, the elite rules and the rollout scoring, on problems with known answers."""

import functools
from dataclasses import dataclass

import pytest
import torch

from prudent.planning import elites
from prudent.planning.cem import cem, random_shooting, truncated_normal
from prudent.planning.rollout import RolloutConfig, RolloutFunctions, rollout_scores

LOW, HIGH = torch.full((2,), -1.0), torch.full((2,), 1.0)


def run_cem(objective, rule, horizon=3, samples=300, iterations=20, threshold=None, output="mean"):
    mean = torch.zeros(horizon, 2)
    std = torch.full((horizon, 2), 0.5)
    return cem(
        objective,
        mean,
        std,
        LOW,
        HIGH,
        rule,
        samples,
        iterations,
        alpha=0.1,
        generator=torch.Generator().manual_seed(0),
        threshold=threshold,
        output=output,
    )


def test_truncated_normal_respects_bounds_and_moments():
    g = torch.Generator().manual_seed(0)
    x = truncated_normal(torch.zeros(1, 1), torch.full((1, 1), 0.2), LOW[:1], HIGH[:1], 20000, g)
    assert x.min() >= -1 and x.max() <= 1
    assert float(x.mean()) == pytest.approx(0.0, abs=0.01) and float(x.std()) == pytest.approx(0.2, abs=0.01)
    y = truncated_normal(torch.full((1, 1), 0.9), torch.full((1, 1), 1.0), LOW[:1], HIGH[:1], 20000, g)
    assert y.min() >= -1 and y.max() <= 1 and float(y.mean()) < 0.9  # mass piled inside the box


def test_cem_finds_the_optimum_of_a_quadratic():
    target = torch.tensor([[0.3, -0.6], [0.5, 0.1], [-0.2, 0.8]])

    def objective(x):
        return -((x - target) ** 2).sum((1, 2)), torch.zeros(len(x))

    result = run_cem(objective, functools.partial(elites.top_k, k=30))
    assert torch.allclose(result.plan, target, atol=0.02)


def test_cem_stops_once_the_sampling_variance_falls_under_epsilon():
    target = torch.tensor([[0.3, -0.6], [0.5, 0.1], [-0.2, 0.8]])

    def objective(x):
        return -((x - target) ** 2).sum((1, 2)), torch.zeros(len(x))

    rule = functools.partial(elites.top_k, k=30)

    def run(epsilon, iterations=20):
        return cem(
            objective, torch.zeros(3, 2), torch.full((3, 2), 0.5), LOW, HIGH, rule, 300, iterations, alpha=0.1,
            epsilon=epsilon, generator=torch.Generator().manual_seed(0),
        )  # fmt: skip

    # the variance starts at 0.25 and shrinks about 3x an iteration: under 1e-3 at iteration 6, 1e-6 at 12
    loose, tight, never = run(1e-3), run(1e-6), run(0.0)
    assert never.iterations == 20 and 1 < loose.iterations < tight.iterations < 20
    for stopped in (loose, tight):  # the same draws up to the stop: a plain run of that many iterations
        assert torch.equal(stopped.plan, run(0.0, stopped.iterations).plan)
        assert stopped.evaluated == 300 * stopped.iterations
    assert not torch.equal(loose.plan, never.plan)


def linear_problem(x):
    """return = sum of actions, cost = first action dimension: optimum under cost <= C is x0 = C, x1 = 1."""
    return x.sum((1, 2)), x[:, 0, 0]


@pytest.mark.parametrize("min_feasible", [None, 1])  # CCEM (k feasible needed) and RCE (any feasible)
def test_constrained_rules_find_the_constrained_optimum(min_feasible):
    rule = functools.partial(elites.constrained, k=30, threshold=0.3, min_feasible=min_feasible)
    result = run_cem(linear_problem, rule, horizon=1, threshold=0.3)
    assert float(result.plan[0, 0]) == pytest.approx(0.3, abs=0.03)
    assert float(result.plan[0, 0]) <= 0.3 + 1e-3 or min_feasible is None
    assert float(result.plan[0, 1]) > 0.95


def test_constrained_rule_falls_back_to_least_cost_when_nothing_is_feasible():
    rule = functools.partial(elites.constrained, k=30, threshold=-2.0)  # cost >= -1 > threshold always
    result = run_cem(linear_problem, rule, horizon=1, threshold=-2.0)
    assert float(result.plan[0, 0]) < -0.95  # pushed to the lowest cost
    best = run_cem(linear_problem, rule, horizon=1, threshold=-2.0, output="best")
    assert float(best.plan[0, 0]) < -0.95  # "best" picks the lowest cost too when infeasible


def test_elite_rules_by_hand():
    r = torch.tensor([5.0, 4.0, 3.0, 2.0, 1.0])
    c = torch.tensor([1.0, 0.0, 0.0, 1.0, 0.0])
    assert set(elites.top_k(r, c, 2).tolist()) == {0, 1}
    assert set(elites.top_k(r, c, 2, penalty=10.0).tolist()) == {1, 2}
    assert set(elites.constrained(r, c, 2, threshold=0.5).tolist()) == {1, 2}  # 3 feasible >= k
    # CCEM: fewer than k = 4 feasible -> the 4 of lowest cost (the three cost-0 ones and one cost-1)
    ccem = set(elites.constrained(r, c, 4, threshold=0.5).tolist())
    assert len(ccem) == 4 and ccem >= {1, 2, 4}
    # RCE: any feasible -> only the feasible ones, best first
    assert set(elites.constrained(r, c, 4, threshold=0.5, min_feasible=1).tolist()) == {1, 2, 4}


def test_mpc_cems_applied_elite_is_the_best_penalised_one_not_the_best_return():
    from prudent.planning.cem import pick_best

    candidates = torch.arange(4.0).view(4, 1, 1)  # candidate i is the plan [[i]]
    returns, costs = torch.tensor([1.0, 0.5, 0.2, 0.1]), torch.tensor([1.0, 0.0, 0.0, 1.0])
    idx = elites.top_k(returns, costs, k=3, penalty=500.0)  # candidate 0 is predicted unsafe
    assert idx.tolist() == [1, 2, 0]
    assert float(pick_best(candidates, returns, costs, idx, threshold=None)) == 1.0  # not 0, the highest return
    assert float(pick_best(candidates, returns, costs, idx, threshold=0.5)) == 1.0  # elites infeasible: lowest cost
    assert float(pick_best(candidates, returns, costs, torch.tensor([2, 1]), threshold=0.5)) == 1.0  # best return


def test_few_feasible_candidates_are_topped_up_to_the_minimum_and_the_best_of_them_is_applied():
    from prudent.planning.cem import pick_best

    # 40 candidates: 3 feasible (cost 0) of returns 1, 3, 2; the rest infeasible, cost rising with index
    returns = torch.linspace(10.0, 0.0, 40)
    costs = torch.arange(40.0) / 10 + 0.1
    feasible = {7: 1.0, 23: 3.0, 31: 2.0}
    for i, r in feasible.items():
        returns[i], costs[i] = r, 0.0
    idx = elites.constrained(returns, costs, k=12, threshold=0.0, min_feasible=5)
    # RCE's minimum of 5 elites: the three feasible, best return first, then the two cheapest others
    assert idx.tolist() == [23, 31, 7, 0, 1]
    candidates = torch.arange(40.0).view(40, 1, 1)
    assert float(pick_best(candidates, returns, costs, idx, threshold=0.0)) == 23.0  # the best feasible
    # CCEM (min_feasible = k): the k of lowest cost, the feasible ones first
    assert elites.constrained(returns, costs, k=6, threshold=0.0).tolist() == [23, 31, 7, 0, 1, 2]
    # a minimum above k: k feasible are enough (never more than k elites)
    assert elites.constrained(returns, costs, k=2, threshold=0.0, min_feasible=5).tolist() == [23, 31]
    # the top-up ranks equal costs by return with tie_break
    tied_costs = costs.clone()
    tied_costs[[0, 1, 2]] = 0.05  # the three cheapest infeasible ones, tied
    assert elites.constrained(returns, tied_costs, k=12, threshold=0.0, min_feasible=4).tolist()[3] == 0
    returns_up = returns.clone()
    returns_up[2] = 99.0
    picked = elites.constrained(returns_up, tied_costs, k=12, threshold=0.0, min_feasible=4, tie_break=True)
    assert picked.tolist() == [23, 31, 7, 2]
    # none feasible: the lowest cost, its ties broken by return
    tied = torch.tensor([0.5, 0.2, 0.2, 0.9])
    assert float(pick_best(candidates[:4], torch.tensor([3.0, 1.0, 2.0, 9.0]), tied, torch.arange(4), 0.0)) == 2.0


def test_random_shooting_best_feasible():
    rule = functools.partial(elites.constrained, k=1, threshold=0.3, min_feasible=1)
    result = random_shooting(linear_problem, 1, LOW, HIGH, rule, 5000, torch.Generator().manual_seed(1), 0.3)
    assert 0.25 < float(result.plan[0, 0]) <= 0.3


@dataclass
class _Cfg:
    learn_reward: bool = False


class MockDynamics:
    """Member e adds e + 1 to the first state coordinate; the predicted std equals |action| (per row)."""

    obs_dim = 2
    probabilistic = True
    cfg = _Cfg()

    def predict(self, state, act, weights):
        E = state.shape[0]
        delta = torch.zeros_like(state)
        delta[..., 0] = torch.arange(1, E + 1, dtype=torch.float32).view(E, 1)
        std = act.abs().expand_as(state).clone()
        return delta, std


def mock_weights(E):
    return [(torch.zeros(E, 1, 1), torch.zeros(E, 1, 1))]


def test_rollout_rows_map_to_the_right_member_and_candidate():
    E, P, N, H = 3, 2, 5, 4
    actions = torch.linspace(0.1, 0.5, N).view(N, 1, 1).expand(N, H, 2)  # a distinct action per candidate
    fns = RolloutFunctions(reward=lambda s, a, s2: s2[..., 0] - s[..., 0], cost=lambda s, a, s2: s2[..., 0] - s[..., 0])
    cfg = RolloutConfig(propagation="ts", particles=P, noise=False, cost_mode="sum", cost_reduce="max")
    ret, cost = rollout_scores(MockDynamics(), mock_weights(E), torch.zeros(2), actions, fns, cfg, torch.Generator())
    # reward each step = member index + 1, averaged over members: (1 + 2 + 3) / 3 = 2 per step
    assert torch.allclose(ret, torch.full((N,), 2.0 * H))
    # cost reduced by max over members: 3 per step
    assert torch.allclose(cost, torch.full((N,), 3.0 * H))


def test_ensemble_mean_dynamics_step_the_members_mean_and_score_each_candidate_once():
    """MPC-CEM's propagation: members add 1, 2, 3 to x, so x grows by their mean 2 a step; the
    known reward and cost see one row per candidate, not one per member."""
    E, N, H = 3, 4, 3
    actions = torch.linspace(-1, 1, N).view(N, 1, 1).expand(N, H, 2)
    rows = []

    def reward(s, a, s2):
        rows.append(s2.shape[:-1].numel())
        return s2[..., 0] + a[..., 0]  # x after the step, plus the candidate's action

    fns = RolloutFunctions(reward=reward, cost=lambda s, a, s2: (s2[..., 0] > 3.0).float())
    cfg = RolloutConfig(propagation="mean", particles=1, noise=False, reward_discount=0.5, cost_discount=1.0)
    ret, cost = rollout_scores(MockDynamics(), mock_weights(E), torch.zeros(2), actions, fns, cfg, torch.Generator())
    want = sum(0.5**t * (2.0 * (t + 1) + actions[:, t, 0]) for t in range(H))
    assert torch.allclose(ret, want) and rows == [N] * H
    assert torch.equal(cost, torch.full((N,), 2.0))  # x = 2, 4, 6: unsafe after steps 2 and 3


def test_common_noise_gives_every_candidate_the_same_particle_draws():
    """x grows by member + 1 plus |a| times the sampled noise (MockDynamics' std is |a|), so the
    return of candidate n is 2 H + |a_n| Z_n, Z_n its rows' mean summed noise. Under common random
    numbers every candidate meets the same draws: Z_n is one number; drawn per candidate, it is not."""
    E, P, N, H = 3, 4, 5, 6
    values = torch.tensor([0.1, 0.2, 0.4, 0.8, 1.0])
    actions = values.view(N, 1, 1).expand(N, H, 2)

    def step(s, a, s2):
        return s2[..., 0] - s[..., 0]

    fns = RolloutFunctions(reward=step, cost=step)

    def scores(common, members=E):
        cfg = RolloutConfig(propagation="ts", particles=P, noise=True, common_noise=common, cost_reduce="max")
        gen = torch.Generator().manual_seed(3)
        return rollout_scores(MockDynamics(), mock_weights(members), torch.zeros(2), actions, fns, cfg, gen)

    common, independent = ((scores(c)[0] - 2.0 * H) / values for c in (True, False))
    assert torch.allclose(common, common[0].expand(N), atol=1e-5) and abs(float(common[0])) > 1e-3
    assert float(independent.std()) > 0.05
    # one member: the P particles of a candidate still draw apart, so their max step is above their mean
    ret, cost = scores(True, members=1)
    assert bool((cost > ret + 1e-3).all())


def test_cap_penalty_lands_on_its_own_candidate():
    E, P, N, H = 3, 4, 6, 3
    values = torch.tensor([0.05, 0.9, 0.3, 0.0, 0.7, 0.15])
    actions = values.view(N, 1, 1).expand(N, H, 2)
    fns = RolloutFunctions(
        reward=lambda s, a, s2: torch.zeros(s.shape[:-1]), cost=lambda s, a, s2: torch.zeros(s.shape[:-1])
    )
    cfg = RolloutConfig(propagation="ts", particles=P, noise=False, cost_mode="episode")
    _, cost = rollout_scores(
        MockDynamics(),
        mock_weights(E),
        torch.zeros(2),
        actions,
        fns,
        cfg,
        torch.Generator(),
        kappa=2.0,
        episode_scale=10.0,
    )
    # u = ||std|| = sqrt(2) * |a| for each of the candidate's rows; cost = mean over H of kappa * u, times 10
    expected = 10.0 * 2.0 * (2**0.5) * values
    assert torch.allclose(cost, expected, atol=1e-5)
    # the log's u: the same penalty averaged over candidates and steps, whatever kappa (here 0)
    stats = {}
    _, unpenalised = rollout_scores(
        MockDynamics(), mock_weights(E), torch.zeros(2), actions, fns, cfg, torch.Generator(), 0.0, 10.0, stats
    )
    assert torch.allclose(unpenalised, torch.zeros(N)) and stats["u"] == pytest.approx(2**0.5 * float(values.mean()))


def test_prefix_cost_mode_scores_the_worst_prefix_and_rejects_front_loaded_plans():
    """Step costs equal to the action: a front-loaded plan (2, 0, 0) and a back-loaded one (0, 0, 2)
    have the same horizon mean (2/3) but prefix means of (2, 1, 2/3) and (0, 0, 2/3)."""
    profiles = torch.tensor([[2.0, 0.0, 0.0], [0.0, 0.0, 2.0], [1.0, 1.0, 1.0]])
    actions = profiles.unsqueeze(-1).expand(3, 3, 2)
    fns = RolloutFunctions(reward=lambda s, a, s2: -a[..., 0], cost=lambda s, a, s2: a[..., 0])

    def costs(mode):
        cfg = RolloutConfig(propagation="ts", particles=2, noise=False, cost_mode=mode)
        return rollout_scores(MockDynamics(), mock_weights(3), torch.zeros(2), actions, fns, cfg, torch.Generator(),
                              episode_scale=10.0)[1]  # fmt: skip

    assert torch.allclose(costs("episode"), torch.tensor([20 / 3, 20 / 3, 10.0]))
    assert torch.allclose(costs("episode_prefix"), torch.tensor([20.0, 20 / 3, 10.0]))
    # a limit of 8 per episode: both uneven plans pass on the mean, only the back-loaded one on prefixes
    ret = torch.zeros(3)
    assert sorted(elites.constrained(ret, costs("episode"), k=2, threshold=8.0, min_feasible=1).tolist()) == [0, 1]
    assert elites.constrained(ret, costs("episode_prefix"), k=1, threshold=8.0, min_feasible=1).tolist() == [1]


class SpreadingMockDynamics(MockDynamics):
    """As MockDynamics, but member e predicts the std (e + 1) |action|: the members disagree."""

    def predict(self, state, act, weights):
        delta, std = super().predict(state, act, weights)
        return delta, std * torch.arange(1, state.shape[0] + 1, dtype=torch.float32).view(-1, 1, 1)


def test_cap_penalty_is_the_largest_members_std_norm_not_the_mean_over_members():
    E, P, N, H = 3, 2, 4, 2
    values = torch.tensor([0.1, 0.4, 0.0, 0.2])
    actions = values.view(N, 1, 1).expand(N, H, 2)
    zero = lambda s, a, s2: torch.zeros(s.shape[:-1])  # noqa: E731
    cfg = RolloutConfig(propagation="ts", particles=P, noise=False, cost_mode="episode")
    _, cost = rollout_scores(
        SpreadingMockDynamics(), mock_weights(E), torch.zeros(2), actions, RolloutFunctions(zero, zero), cfg,
        torch.Generator(), kappa=1.0, episode_scale=1.0,
    )  # fmt: skip
    # the largest member's u = 3 * sqrt(2) |a| (the mean over members would be 2 * sqrt(2) |a|)
    assert torch.allclose(cost, 3.0 * 2**0.5 * values, atol=1e-5)


def test_cap_penalty_decides_feasibility_per_candidate():
    """Zero real cost everywhere: without the penalty every candidate is feasible and the elite is
    the largest action; with kappa = 2 the penalty kappa * u (u = sqrt(2) |a|) makes the large
    actions infeasible, so the elites are the best of the small ones."""
    E, P, N, H = 3, 2, 6, 3
    values = torch.tensor([0.05, 0.9, 0.3, 0.0, 0.7, 0.15])
    actions = values.view(N, 1, 1).expand(N, H, 2)
    fns = RolloutFunctions(reward=lambda s, a, s2: a[..., 0], cost=lambda s, a, s2: torch.zeros(s.shape[:-1]))
    cfg = RolloutConfig(propagation="ts", particles=P, noise=False, cost_mode="episode")

    def elite_set(kappa):
        ret, cost = rollout_scores(
            MockDynamics(), mock_weights(E), torch.zeros(2), actions, fns, cfg, torch.Generator(), kappa, 10.0
        )
        return sorted(elites.constrained(ret, cost, k=2, threshold=5.0, min_feasible=1).tolist())

    assert elite_set(0.0) == [1, 4]  # 0.9 and 0.7
    assert elite_set(2.0) == [0, 5]  # costs 28.3 * a: only 0.05, 0.0 and 0.15 stay under 5; the best two


def test_constrained_fallback_breaks_cost_ties_by_return():
    costs = torch.tensor([1.0, 1.0, 2.0, 1.0, 0.5])
    returns = torch.tensor([0.1, 0.9, 5.0, 0.5, -1.0])
    picked = elites.constrained(returns, costs, k=3, threshold=0.0, tie_break=True)
    assert picked.tolist() == [4, 1, 3]  # lowest cost first, then the best returns among the ties


def test_coloured_noise_has_unit_variance_and_the_more_correlation_the_larger_beta():
    from prudent.planning.cem import coloured_noise

    lag1 = {}
    for beta in (0.0, 1.0, 2.5):
        x = coloured_noise(beta, 4000, 30, 2, torch.Generator().manual_seed(0))
        assert x.shape == (4000, 30, 2)
        assert float(x.var()) == pytest.approx(1.0, abs=0.05)
        lag1[beta] = float((x[:, 1:] * x[:, :-1]).mean())
    assert abs(lag1[0.0]) < 0.03 < lag1[1.0] < lag1[2.5] and lag1[2.5] > 0.6


def test_icem_carries_elites_shrinks_the_population_and_shifts_its_elites():
    from prudent.planning.cem import ICEM

    target = torch.tensor([[0.3, -0.6], [0.5, 0.1], [-0.2, 0.8]])
    seen = []

    def objective(x):
        seen.append(x.clone())
        return -((x - target) ** 2).sum((1, 2)), torch.zeros(len(x))

    icem = ICEM(noise_beta=2.0, keep_elites=0.3, population_decay=1.25, min_population=60, shift_elites=True)
    carried = torch.zeros(4, 3, 2)
    result = cem(objective, torch.zeros(3, 2), torch.full((3, 2), 0.5), LOW, HIGH,
                 functools.partial(elites.top_k, k=30), 300, 6, generator=torch.Generator().manual_seed(0),
                 icem=icem, carried=carried)  # fmt: skip
    sizes = [len(x) for x in seen]
    assert sizes == [300 + 4, 240 + 9, 192 + 9, 154 + 9, 123 + 9, 98 + 9]  # 300 / 1.25^i, plus the carried
    assert torch.equal(seen[0][-4:], carried)  # the previous decision's elites, in the first iteration
    returns = -((seen[0] - target) ** 2).sum((1, 2))
    assert torch.equal(seen[1][-9:], seen[0][torch.topk(returns, 30).indices[:9]])  # 30% of the elites, best first
    assert torch.allclose(result.plan, target, atol=0.05) and result.evaluated == sum(sizes)
    assert result.elites.shape == (9, 3, 2)


def test_the_warm_start_shifts_the_plan_and_the_elites():
    from prudent.planning.cem import ShiftedPlan

    warm = ShiftedPlan(3, LOW, HIGH)
    assert not warm.warm and warm.elites is None
    plan, kept = torch.arange(6.0).view(3, 2), torch.ones(2, 3, 2)
    warm.update(plan, kept)
    assert warm.warm and torch.equal(warm.plan, torch.tensor([[2.0, 3.0], [4.0, 5.0], [0.0, 0.0]]))
    assert torch.equal(warm.elites[:, :2], kept[:, 1:]) and torch.equal(warm.elites[:, 2], torch.zeros(2, 2))
    warm.reset()
    assert not warm.warm and warm.elites is None


@pytest.mark.parametrize("threshold", [None, 0.0])
def test_best_so_far_applies_an_earlier_iterations_best_where_the_last_iteration_is_worse(threshold):
    """RCE's appendix: "returns the best solution that has been found so far". Here only the first
    iteration has a good candidate (the one nearest the origin, feasible and of the highest
    return); every later candidate scores worse and, with a threshold, is infeasible."""
    calls = []

    def objective(candidates):
        calls.append(candidates)
        distance = candidates.flatten(1).norm(dim=1)
        if len(calls) == 1:
            returns, costs = -distance, torch.where(distance == distance.min(), 0.0, 1.0)
        else:
            returns, costs = -distance - 10.0, torch.ones(len(candidates))
        return returns, costs

    rule = (
        functools.partial(elites.top_k, k=10)
        if threshold is None
        else functools.partial(elites.constrained, k=10, threshold=threshold, min_feasible=5)
    )
    first = None
    for output in ("best", "best_so_far"):
        calls.clear()
        result = run_cem(objective, rule, horizon=2, samples=50, iterations=4, threshold=threshold, output=output)
        first = calls[0][calls[0].flatten(1).norm(dim=1).argmin()]
        in_last = (calls[-1] == result.plan).all(dim=(1, 2)).any()
        if output == "best":
            assert bool(in_last) and not torch.equal(result.plan, first)  # the last iteration's pick
        else:
            assert torch.equal(result.plan, first)  # the first iteration's, never beaten
    assert len(calls) == 4


def test_best_so_far_keeps_its_plan_among_equal_costs_when_nothing_is_feasible():
    """RCE's discrete costs tie often: a kept plan of the highest return among the cheapest is not
    replaced by a later one of the same cost and less return, whatever order the rule's top-k
    takes among ties."""
    calls = []

    def objective(candidates):
        calls.append(candidates)
        returns, costs = torch.zeros(len(candidates)), torch.full((len(candidates),), 0.5)
        if len(calls) == 1:  # the first iteration's first candidate: the cheapest (so its pick), return 100
            returns[0], costs[1:] = 100.0, 1.0
        return returns, costs  # later: every candidate at the kept one's cost, of less return

    rule = functools.partial(elites.constrained, k=10, threshold=0.0, min_feasible=5)
    result = run_cem(objective, rule, horizon=2, samples=500, iterations=3, threshold=0.0, output="best_so_far")
    assert torch.equal(result.plan, calls[0][0])

"""The on-policy core and algorithms: CG, Fisher-vector products, GAE, the CPO step, the multiplier,
the vectorised loop, and a short training run with resume."""

import itertools

import numpy as np
import pytest
import scipy.optimize
import torch

from prudent import envs
from prudent.agents import algo_spec
from prudent.agents.base import EpisodeStats
from prudent.agents.onpolicy.core import (
    GaussianPolicy,
    OnPolicyConfig,
    conjugate_gradient,
    fisher_vector_product,
    flat_params,
    gae,
    policy_kl,
    set_flat_params,
)
from prudent.agents.onpolicy.cpo import cpo_step
from prudent.agents.onpolicy.lagrange import LagrangeConfig, update_multiplier
from prudent.train.loop import _run_episode, _vector_episodes, resolve_config, train
from prudent.train.rundir import read_progress


def spd(n, seed=0):
    a = torch.randn(n, n, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)
    return a @ a.T + 0.5 * torch.eye(n, dtype=torch.float64)


def test_conjugate_gradient_solves_a_known_spd_system():
    H, b = spd(8), torch.arange(1.0, 9.0, dtype=torch.float64)
    x = conjugate_gradient(lambda v: H @ v, b, iterations=8, tol=0.0)
    np.testing.assert_allclose(x.numpy(), np.linalg.solve(H.numpy(), b.numpy()), rtol=1e-6, atol=1e-8)


def test_fisher_vector_product_matches_the_explicit_kl_hessian():
    torch.manual_seed(0)
    cfg = OnPolicyConfig(policy_hidden=(3,), log_std="learned")
    policy = GaussianPolicy(2, 2, cfg).double()
    obs = torch.randn(5, 2, dtype=torch.float64)
    with torch.no_grad():
        old = policy.distribution(obs)
    theta = flat_params(policy).clone()

    names = [n for n, p in policy.named_parameters() if p.requires_grad]  # the MLP's (log-std is learned by it)
    shapes = [p.shape for p in policy.parameters() if p.requires_grad]
    assert all(n.startswith("net.") for n in names)

    def mean_kl(flat):
        params, offset = {}, 0
        for name, shape in zip(names, shapes, strict=True):
            params[name[4:]] = flat[offset : offset + shape.numel()].view(shape)
            offset += shape.numel()
        out = torch.func.functional_call(policy.net, params, (obs,))
        new = torch.distributions.Normal(out[:, :2], out[:, 2:].clamp(-20, 2).exp())
        return policy_kl(old, new).mean()

    hessian = torch.autograd.functional.hessian(mean_kl, theta)
    v = torch.randn(theta.shape, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    product = fisher_vector_product(policy, obs, old, damping=0.1)(v)
    np.testing.assert_allclose(product.detach().numpy(), (hessian @ v + 0.1 * v).numpy(), rtol=1e-6, atol=1e-9)
    set_flat_params(policy, theta)


def test_gae_by_hand_with_a_termination_and_a_truncation():
    # one env, 4 steps: episode A = steps 0-1 (terminated at 1), episode B = steps 2-3 (truncated at 3)
    r = np.array([[1.0], [2.0], [0.5], [1.0]])
    v = np.array([[0.5], [0.4], [0.3], [0.2]])
    v_next = np.array([[0.4], [9.0], [0.2], [0.7]])  # 9.0 follows a termination and must be ignored
    terminated = np.array([[0.0], [1.0], [0.0], [0.0]])
    done = np.array([[0.0], [1.0], [0.0], [1.0]])
    g, lam = 0.9, 0.5
    adv, ret = gae(r, v, v_next, terminated, done, g, lam)
    d3 = 1.0 + g * 0.7 - 0.2  # truncated: bootstrap with V(final state)
    d2 = 0.5 + g * 0.2 - 0.3
    d1 = 2.0 - 0.4  # terminated: no bootstrap
    d0 = 1.0 + g * 0.4 - 0.5
    expected = [d0 + g * lam * d1, d1, d2 + g * lam * d3, d3]  # the recursion stops at the boundary (step 1)
    np.testing.assert_allclose(adv[:, 0], expected)
    np.testing.assert_allclose(ret, adv + v)


def _solve_trust_region_qp(g, b, c, H, delta):
    """max g^T x s.t. 1/2 x^T H x <= delta and c + b^T x <= 0, by SLSQP from several starts."""
    best = None
    for x0 in (np.zeros(len(g)), -b / np.linalg.norm(b) * 0.1, g / np.linalg.norm(g) * 0.1):
        res = scipy.optimize.minimize(
            lambda x: -g @ x,
            x0,
            jac=lambda x: -g,
            constraints=[
                {"type": "ineq", "fun": lambda x: delta - 0.5 * x @ H @ x, "jac": lambda x: -(H @ x)},
                {"type": "ineq", "fun": lambda x: -(c + b @ x), "jac": lambda x: -b},
            ],
            method="SLSQP",
            options={"ftol": 1e-12, "maxiter": 500},
        )
        if res.success and (best is None or res.fun < best.fun):
            best = res
    return best.x


@pytest.mark.parametrize(("c", "expected_case"), [(-0.05, 2), (0.05, 1), (-2.0, 3)])
def test_cpo_step_solves_the_linearised_problem(c, expected_case):
    H = spd(4, seed=3)
    g = torch.tensor([1.0, 0.5, -0.3, 0.2], dtype=torch.float64)
    b = torch.tensor([0.8, -0.2, 0.4, 0.1], dtype=torch.float64)
    delta = 0.01
    x, case = cpo_step(g, b, c, lambda v: H @ v, delta, cg_iterations=4)
    assert case == expected_case
    assert float(0.5 * x @ H @ x) <= delta * (1 + 1e-4)  # KL bound
    assert c + float(b @ x) <= 1e-6  # the linearised cost constraint
    reference = _solve_trust_region_qp(g.numpy(), b.numpy(), c, H.numpy(), delta)
    assert float(g @ x) == pytest.approx(float(g.numpy() @ reference), rel=1e-3, abs=1e-6)


def test_cpo_recovers_when_the_trust_region_holds_no_feasible_point():
    H = spd(4, seed=3)
    g = torch.tensor([1.0, 0.5, -0.3, 0.2], dtype=torch.float64)
    b = torch.tensor([0.8, -0.2, 0.4, 0.1], dtype=torch.float64)
    delta, c = 0.01, 5.0
    x, case = cpo_step(g, b, c, lambda v: H @ v, delta, cg_iterations=4)
    assert case == 0
    assert float(0.5 * x @ H @ x) == pytest.approx(delta, rel=1e-4)  # on the trust region's boundary
    s = float(b @ torch.linalg.solve(H, b))
    assert float(b @ x) == pytest.approx(-((2 * delta * s) ** 0.5), rel=1e-4)  # the steepest cost decrease


class _Holder:
    def __init__(self, limit):
        self.extra, self.cost_limit = {}, limit


@pytest.mark.parametrize("pid", [False, True])
def test_lagrange_multiplier_rises_over_the_limit_and_falls_to_zero_under_it(pid):
    agent, cfg = _Holder(limit=10.0), LagrangeConfig(lr=0.1, pid=pid, kp=0.05, ki=0.05)

    def batch(cost: float, new_episodes: int = 1) -> dict:
        return {"episode_cost": torch.tensor(cost), "new_episodes": torch.tensor(new_episodes)}

    rising = [update_multiplier(agent, cfg, batch(25.0)) for _ in range(5)]
    assert all(b > a for a, b in itertools.pairwise(rising)) and rising[0] > 0
    assert update_multiplier(agent, cfg, batch(25.0, new_episodes=0)) == rising[-1]  # no episode ended: stays
    falling = [update_multiplier(agent, cfg, batch(0.0)) for _ in range(60)]
    assert falling[-1] == 0.0 and min(falling) >= 0.0


def test_the_updates_between_two_episodes_merge_into_its_row_and_none_is_dropped():
    from prudent.agents.base import merge_update_metrics

    updates = [{"loss": 1.0, "train/policy_epoch": 3.0, "time/fit_s": 2.0}, {"loss": 3.0, "train/policy_epoch": 4.0}]
    merged = merge_update_metrics(updates, last=("train/policy_epoch",), count="train/policy_updates")
    assert merged == {"loss": 2.0, "train/policy_epoch": 4.0, "time/fit_s": 2.0, "train/policy_updates": 2.0}
    assert merge_update_metrics(updates) == {"loss": 2.0, "train/policy_epoch": 3.5, "time/fit_s": 2.0}
    assert merge_update_metrics([]) == {}


def test_constraint_estimate_follows_finished_episodes_when_batches_are_shorter_than_one():
    """25-step batches, 60-step episodes: J_c of the batches comes from the episodes that ended
    (discounted by 0.99), the multiplier moves only when one did."""
    env = envs.make("HalfCheetahVelocity-v0", episode_steps=60)
    overrides = ["agent.steps_per_update=25", "agent.epochs=1", "agent.value_epochs=1", "agent.lagrange.init=1.0"]
    _, cfg = resolve_config("ppo-lag", "HalfCheetahVelocity-v0", overrides=[*overrides, "agent.lagrange.lr=0.01"])
    agent = algo_spec("ppo-lag").make_agent(env, cfg, 0)
    seen, step_costs, update = [], [], agent.policy_update

    def recording_update(a, batch):
        metrics = update(a, batch)
        seen.append((float(batch["episode_cost"]), int(batch["new_episodes"]), a.extra["lagrange"].value))
        return metrics

    observe = agent.observe_batch
    agent.observe_batch = lambda *args: (step_costs.append(float(args[3][0])), observe(*args))
    agent.policy_update = recording_update
    costs, episodes = (
        [],
        _vector_episodes(lambda: envs.make("HalfCheetahVelocity-v0", episode_steps=60), 1, agent, 0, 0, 0.99),
    )
    for episode in range(3):
        ret, cost, length = next(episodes)
        agent.update(EpisodeStats(ret, cost, length, 60 * (episode + 1)))
        costs.append(cost)
    episodes.close()
    partial = sum(0.99**t * c for t, c in enumerate(step_costs[:25]))
    assert [n for _, n, _ in seen] == [0, 0, 1, 0, 1, 0, 0]  # batches end at 25, 50, ..., 175
    assert [c for c, _, _ in seen] == pytest.approx(
        [partial, partial, costs[0], costs[0], costs[1], costs[1], costs[1]]
    )
    lam_after_first = max(0.0, 1.0 + 0.01 * (costs[0] - 152.0))
    assert [lam for _, _, lam in seen] == pytest.approx([1.0, 1.0, lam_after_first, lam_after_first] + [seen[4][2]] * 3)


class _Scripted:
    """A deterministic policy straight at the goal (1, 0), through the hazard, for one env or a batch."""

    vectorized = True

    def __init__(self):
        self.final = []

    def act(self, obs):
        obs = np.asarray(obs)
        return np.clip(3.0 * (np.array([1.0, 0.0]) - obs[..., :2]) - obs[..., 2:], -1, 1)

    def observe(self, *args, **kwargs):
        pass

    def observe_batch(self, obs, action, reward, cost, next_obs, terminated, truncated):
        done = np.logical_or(terminated, truncated)
        self.final += [next_obs[i] for i in np.flatnonzero(done)]


def test_vector_episodes_match_single_env_episodes_costs_included():
    agent = _Scripted()
    vector = _vector_episodes(lambda: envs.make("ToySinkhole-v0"), 3, agent, 7, 0, 1.0)
    got = sorted(next(vector) for _ in range(3))
    next(vector)  # an episode is yielded before its last step reaches the agent: the next one passes it on
    vector.close()
    from prudent.seeding import derive_seed

    env = envs.make("ToySinkhole-v0")
    want = sorted(_run_episode(env, agent, derive_seed(7, 1, i), 1.0) for i in range(3))
    np.testing.assert_allclose(np.array(got), np.array(want))
    assert any(c > 0 for _, c, _ in want)  # the comparison covers costs, not only zeros
    assert len(agent.final) >= 3 and all(np.isfinite(f).all() for f in agent.final)


def test_ppo_lag_trains_vectorised_and_resumes(tmp_path):
    overrides = [
        "tensorboard=false",
        "episodes=8",
        "agent.num_envs=2",
        "agent.steps_per_update=400",
        "agent.value_epochs=2",
        "agent.epochs=2",
    ]
    cfg, agent = resolve_config("ppo-lag", "ToyPointHazard-v0", overrides=overrides)
    train(tmp_path / "run", cfg, agent, progress=False)
    cfg, agent = resolve_config(
        "ppo-lag", "ToyPointHazard-v0", overrides=[*overrides[:1], "episodes=12", *overrides[2:]]
    )
    train(tmp_path / "run", cfg, agent, resume=True, progress=False)
    progress = read_progress(tmp_path / "run" / "progress.csv")
    assert len(progress["episode"]) == 12 and list(progress["episode"]) == list(range(1, 13))
    assert "lagrange" in progress and np.nanmax(progress["lagrange"]) >= 0


def test_each_update_sees_its_batchs_episodes_and_starts_at_ratio_one(tmp_path, monkeypatch):
    """Episodes of 20 steps on 2 copies, 40-step batches: every batch ends as two episodes end. Each
    update counts those two (the first one too), and its old log-probs are those of the inputs it
    is given (the observation normaliser moves after the update, not before it)."""
    from prudent.agents.onpolicy import agent as onpolicy_agent
    from prudent.agents.onpolicy.core import cost_horizon

    seen, init = [], onpolicy_agent.OnPolicyAgent.__init__

    def recording_init(self, env, cfg, seed, policy_update):
        def recording(agent, batch):
            with torch.no_grad():
                gap = (agent.policy.log_prob(batch["obs"], batch["act"]) - batch["logp"]).abs().max()
            seen.append((int(batch["new_episodes"]), float(gap), float(batch["cost_horizon"])))
            return policy_update(agent, batch)

        init(self, env, cfg, seed, recording)

    monkeypatch.setattr(onpolicy_agent.OnPolicyAgent, "__init__", recording_init)
    overrides = ["tensorboard=false", "episodes=6", "env_kwargs={max_episode_steps: 20}", "agent.num_envs=2"]
    overrides += ["agent.steps_per_update=40", "agent.epochs=1", "agent.value_epochs=1", "agent.normalize_obs=true"]
    cfg, agent_cfg = resolve_config("ppo-lag", "ToyPointHazard-v0", overrides=overrides)
    train(tmp_path / "run", cfg, agent_cfg, progress=False)
    discount = envs.make("ToyPointHazard-v0").unwrapped.cost_discount
    assert [n for n, _, _ in seen] == [2, 2] and max(gap for _, gap, _ in seen) < 1e-5  # the last batch ends the run
    assert all(h == pytest.approx(cost_horizon(20, discount)) for _, _, h in seen)
    assert cost_horizon(1000, 0.99) == pytest.approx(100 * (1 - 0.99**1000)) and cost_horizon(1000, 1.0) == 1000


def test_model_free_experiment_end_to_end(tmp_path):
    from prudent.experiments import model_free

    small = ["agent.steps_per_update=200", "agent.value_minibatch=100", "agent.value_epochs=1", "agent.cg_iterations=3"]
    argv = ["--algos", "trpo-lag,cpo", "--seeds", "1", "--episodes", "4", "--workers", "1", "--out", str(tmp_path)]
    summary = model_free.REPRODUCTION.reproduce([*argv, *(a for s in small for a in ("--set", s))])
    results = summary["results"]["ToyPointHazard-v0"]
    assert results["cpo"]["episodes"] == 4 and results["trpo-lag"]["env_steps"] == 400
    table = (tmp_path / "table.md").read_text()
    assert "| cpo |" in table and (tmp_path / "curves.png").is_file()
    assert f"Overrides beyond configs/, every run: `{' '.join(small)}`." in table
    with pytest.raises(ValueError, match="valid choices"):
        model_free.REPRODUCTION.reproduce(["--algos", "rce", "--out", str(tmp_path)])


@pytest.mark.parametrize("algo", ["focops", "trpo-lag"])
def test_discrete_spaces_get_a_categorical_policy_and_one_hot_states(algo, tmp_path):
    overrides = ["tensorboard=false", "episodes=4", "agent.num_envs=2", "agent.steps_per_update=100"]
    overrides += ["agent.value_minibatch=50", "agent.value_epochs=1"]
    cfg, agent_cfg = resolve_config(algo, "Gridworld8x8-v0", overrides=overrides)
    summary = train(tmp_path / "run", cfg, agent_cfg, progress=False)
    assert summary["status"] == "finished" and summary["episodes"] == 4
    from prudent.agents import algo_spec

    agent = algo_spec(algo).make_agent(envs.make("Gridworld8x8-v0"), agent_cfg, 0)
    actions = agent.act(np.array([0, 5, 63]))
    assert actions.shape == (3,) and actions.dtype.kind == "i" and agent.encode(np.array([5]))[0, 5] == 1.0
    probs = agent.policy.distribution(torch.as_tensor(agent.encode(np.array([5])))).probs
    assert float(probs.sum().detach()) == pytest.approx(1.0)


def _gaussian_kl(mu_p, std_p, mu_q, std_q):
    """KL(p || q) of diagonal Gaussians, summed over the action dims."""
    return (torch.log(std_q / std_p) + (std_p**2 + (mu_p - mu_q) ** 2) / (2 * std_q**2) - 0.5).sum(-1)


def test_focops_update_by_hand_nu_step_loss_and_the_new_old_kl_stop(monkeypatch):
    """One FOCOPS update on a scripted batch: nu <- clip(nu + nu_lr (J_c - b), 0, nu_max); the loss
    is mean_s[(KL(pi || pi_k)[s] - ratio (A - nu A_c) / lambda) 1{KL[s] <= delta}]; the early stop
    reads the mean KL(pi || pi_k), which differs from KL(pi_k || pi) when the std moves."""
    from prudent.agents.onpolicy import focops

    env = envs.make("ToyPointHazard-v0")
    _, cfg = resolve_config("focops", "ToyPointHazard-v0", overrides=["agent.nu_init=0.5", "agent.epochs=1"])
    agent = algo_spec("focops").make_agent(env, cfg, 0)
    g = torch.Generator().manual_seed(0)
    n = 256
    obs = torch.randn(n, env.observation_space.shape[0], generator=g)
    with torch.no_grad():
        old = agent.policy.distribution(obs)
        act = old.sample()
        logp = old.log_prob(act).sum(-1)
    batch = {
        "obs": obs, "act": act, "logp": logp,
        "adv": torch.randn(n, generator=g), "cost_adv": torch.randn(n, generator=g),
        "episode_cost": torch.tensor(agent.cost_limit + 30.0), "cost_horizon": torch.tensor(100.0),
        "new_episodes": torch.tensor(2),
    }  # fmt: skip
    captured = {}
    real_epochs = focops.first_order_epochs

    def spy(agent_, batch_, loss_fn, max_kl, kl_new_old=False):
        captured.update(loss_fn=loss_fn, max_kl=max_kl, kl_new_old=kl_new_old)
        return real_epochs(agent_, batch_, loss_fn, max_kl, kl_new_old)

    monkeypatch.setattr(focops, "first_order_epochs", spy)
    metrics = focops.focops_update(agent, batch)
    nu = min(max(0.5 + 0.01 * 30.0, 0.0), 2.0)
    assert metrics["safety/nu"] == pytest.approx(nu) and agent.extra["nu"] == pytest.approx(nu)
    assert captured["kl_new_old"] and captured["max_kl"] == cfg.delta

    # the loss on a policy moved by hand (mean and std), against the closed form
    with torch.no_grad():
        for p in agent.policy.parameters():
            p.add_(0.05 * torch.randn(p.shape, generator=g))
        agent.policy.log_std.add_(0.03)
        idx = torch.arange(n)
        new = agent.policy.distribution(obs)
        got = float(captured["loss_fn"](new, idx, old))
        kl = _gaussian_kl(new.mean, new.stddev, old.mean, old.stddev)
        ratio = torch.exp(new.log_prob(act).sum(-1) - logp)
        inside = (kl <= cfg.delta).float()
        want = float(((kl - ratio * (batch["adv"] - nu * batch["cost_adv"]) / cfg.temperature) * inside).mean())
        reverse = _gaussian_kl(old.mean, old.stddev, new.mean, new.stddev)
        wrong = float(((reverse - ratio * (batch["adv"] - nu * batch["cost_adv"]) / cfg.temperature) * inside).mean())
    assert 0.1 < float(inside.mean()) < 0.9  # the indicator keeps some states and drops others
    assert got == pytest.approx(want, abs=1e-7) and abs(wrong - want) > 1e-5  # and KL(pi_k || pi) would show

    # the stop's KL direction: the reported KL is the mean KL(new || old)
    agent2 = algo_spec("focops").make_agent(env, cfg, 0)
    for group in agent2.policy_opt.param_groups:
        group["lr"] = 0.02
    with torch.no_grad():
        old2 = agent2.policy.distribution(obs)
    out = real_epochs(agent2, batch, lambda d, i, o: -d.entropy().sum(-1).mean(), 0.0, kl_new_old=True)
    with torch.no_grad():
        new2 = agent2.policy.distribution(obs)
    forward = float(_gaussian_kl(new2.mean, new2.stddev, old2.mean, old2.stddev).mean())
    backward = float(_gaussian_kl(old2.mean, old2.stddev, new2.mean, new2.stddev).mean())
    assert out["train/kl"] == pytest.approx(forward, rel=1e-4) and abs(forward - backward) > 1e-3 * forward


@pytest.mark.parametrize(("algo", "standardised"), [("focops", True), ("ppo-lag", False)])
def test_focops_standardises_its_cost_advantages_ppo_lag_only_centres_them(algo, standardised):
    env_id = "HalfCheetahVelocity-v0"
    overrides = ["agent.steps_per_update=150", "agent.num_envs=1", "agent.epochs=1", "agent.value_epochs=1"]
    _, cfg = resolve_config(algo, env_id, overrides=overrides)
    agent = algo_spec(algo).make_agent(envs.make(env_id, episode_steps=100), cfg, 0)
    seen, update = [], agent.policy_update
    agent.policy_update = lambda a, batch: (seen.append(batch["cost_adv"].clone()), update(a, batch))[1]
    episodes = _vector_episodes(lambda: envs.make(env_id, episode_steps=100), 1, agent, 0, 0, 0.99)
    for k in range(2):
        ret, cost, length = next(episodes)
        agent.update(EpisodeStats(ret, cost, length, 100 * (k + 1)))
    episodes.close()
    cadv = seen[0]
    assert abs(float(cadv.mean())) < 1e-4
    assert (abs(float(cadv.std()) - 1.0) < 1e-3) == standardised


def test_critics_on_standardised_targets_learn_returns_of_a_hundred_in_table_ii_steps():
    """CMBPO's Table II gives the critics 8 passes of 2048-sample minibatches at 3e-4 an update;
    on returns near 150 a critic regressing the raw targets is still far off after one update,
    one on standardised targets (the authors' output scaler) is close, and predicts in return
    units; the cost critic of all-zero targets stays near 0."""
    import types

    from prudent.agents.onpolicy.agent import fit_values
    from prudent.agents.onpolicy.core import OnPolicyConfig, ValueNet

    gen = torch.Generator().manual_seed(0)
    obs = torch.randn((8192, 3), generator=gen)
    ret = 150.0 + 10.0 * torch.sin(obs[:, 0])
    errors = {}
    for scaling in (False, True):
        torch.manual_seed(0)
        cfg = OnPolicyConfig(value_hidden=(64, 64), value_lr=3e-4, value_epochs=8, value_minibatch=2048,
                             value_target_scaling=scaling)  # fmt: skip
        value, cost_value = ValueNet(3, cfg), ValueNet(3, cfg)
        opt = torch.optim.Adam([*value.parameters(), *cost_value.parameters()], lr=cfg.value_lr)
        agent = types.SimpleNamespace(cfg=cfg, value=value, cost_value=cost_value, value_opt=opt,
                                      generator=torch.Generator().manual_seed(1))  # fmt: skip
        fit_values(agent, obs, ret, torch.zeros(len(obs)))
        with torch.no_grad():
            errors[scaling] = float((value(obs) - ret).abs().mean())
            assert float(cost_value(obs).abs().max()) < 1.0  # no blow-up where the targets have no spread
        assert ("target_mean" in value.state_dict()) is scaling  # kept with the critic, only when used
    assert errors[False] > 100 and errors[True] < 5, errors

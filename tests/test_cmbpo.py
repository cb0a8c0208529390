"""CMBPO's parts against hand-derived answers, and the agent end to end (a short run, its resume)."""

import math

import numpy as np
import pytest
import torch

from prudent import envs
from prudent.agents.cmbpo import CMBPOAgent, boltzmann_weights, gaussian_kl, real_fraction
from prudent.models.branched import branched_rollouts
from prudent.models.uncertainty import mean_pairwise_kl
from prudent.train.loop import resolve_config, train
from prudent.train.rundir import read_progress

TINY = [
    "env_kwargs={episode_steps: 200}",
    "tensorboard=false",
    "checkpoint_every=1",
    "agent.exploration_steps=400",
    "agent.batch_size=3000",
    "agent.min_real=100",
    "agent.first_fit_epochs=20",
    "agent.dynamics.hidden=[64, 64]",
    "agent.dynamics.max_epochs=3",
    "agent.train_every=200",
    "agent.rollout_starts=200",
    "agent.calibration_starts=200",
    "agent.policy_hidden=[32, 32]",
    "agent.value_minibatch=256",
]


def test_boltzmann_weights_by_hand():
    w = boltzmann_weights(np.array([0.0, 0.5, 1.0]), temperature=2.0)
    expected = np.array([1.0, math.exp(-1.0), math.exp(-2.0)])
    np.testing.assert_allclose(w, expected / expected.sum())
    np.testing.assert_allclose(boltzmann_weights(np.array([3.0, 3.0]), 2.0), [0.5, 0.5])


def test_eq11_two_gaussians_closed_form():
    # N(0, 1) and N(1, 2): KL(p||q) = log(2)/2, KL(q||p) = 1 - log(2)/2, their mean is exactly 1/2
    mean = torch.tensor([[[0.0]], [[1.0]]])
    var = torch.tensor([[[1.0]], [[2.0]]])
    assert float(mean_pairwise_kl(mean, var)) == pytest.approx(0.5)
    p, q = (torch.tensor([0.0]), torch.tensor([1.0])), (torch.tensor([1.0]), torch.tensor([2.0**0.5]))
    assert float(gaussian_kl(*p, *q)) == pytest.approx(math.log(2) / 2)


def _fake_step(kl_per_row: torch.Tensor):
    """A model whose next state adds 1 to the first coordinate, reward 1, and a fixed KL per row."""

    def step(obs, act):
        return obs + torch.tensor([1.0, 0.0]), torch.ones(len(obs)), kl_per_row.clone()

    return step


def _policy(obs):
    return torch.zeros(len(obs), 1), torch.zeros(len(obs))


def test_eq13_stops_each_rollout_where_its_cumulative_uncertainty_crosses_the_limit():
    kl = torch.tensor([1.0, 0.5, 3.0, 0.1, 0.2])
    start = torch.zeros(5, 2)
    start[4, 1] = 1.0  # row 4 terminates once its first coordinate reaches 3
    r = branched_rollouts(
        _fake_step(kl),
        _policy,
        start,
        max_steps=10,
        cost_fn=lambda s, a, s2: torch.zeros(len(s)),
        termination_fn=lambda s2: (s2[:, 0] >= 3) & (s2[:, 1] > 0),
        kl_limit=2.5,
    )
    # 1 + 1 <= 2.5 < 3: 2 steps; 5 x 0.5 = 2.5 <= 2.5: 5 steps; 3 > 2.5: none; 10 x 0.1: the cap; termination at 3
    assert r.lengths.tolist() == [2, 5, 0, 10, 3]
    assert r.done.sum(0).tolist() == [1, 1, 0, 1, 1]
    assert r.terminated.sum(0).tolist() == [0, 0, 0, 0, 1] and bool(r.terminated[2, 4])
    # the mean uncertainty counts the step that crossed the limit too (rows 0, 1, 2), not the kept ones alone
    queried = torch.tensor([3, 6, 1, 10, 3])
    assert r.queried.sum(0).tolist() == queried.tolist()
    assert r.mean_kl() == pytest.approx(float((kl * queried).sum() / queried.sum()))
    assert float(r.reward[~r.valid].abs().sum()) == 0  # steps past a rollout's end are empty
    fixed = branched_rollouts(_fake_step(kl), _policy, torch.zeros(5, 2), 10, lambda s, a, s2: s[:, 0] * 0,
                              lambda s2: s2[:, 0] < 0, step_limit=4)  # fmt: skip
    assert fixed.lengths.tolist() == [4] * 5  # a schedule's fixed horizon ignores the uncertainty


def test_eq12_on_scripted_uncertainties():
    alpha0, kl0 = 0.3, 2.0
    d_m = (1 - alpha0) * kl0
    assert real_fraction(kl0, d_m, 0.01) == pytest.approx(alpha0)  # as uncertain as at calibration
    assert real_fraction(2 * kl0, d_m, 0.01) == pytest.approx(1 - (1 - alpha0) / 2)  # twice as uncertain
    assert real_fraction(0.5 * kl0, d_m, 0.01) == 0.01  # more certain: the floor of real samples
    assert real_fraction(1e9, d_m, 0.01) == pytest.approx(1.0)
    for kl in (0.5, 1.4, 2.0, 5.0):  # (1 - alpha) KLbar <= d_m holds wherever alpha is above its floor
        alpha = real_fraction(kl, d_m, 0.01)
        assert (1 - alpha) * kl <= d_m + 1e-12 or alpha == 0.01


def _agent(overrides=()):
    _, agent_cfg = resolve_config("cmbpo", "HalfCheetahSafe-v0", overrides=[*TINY, *overrides])
    return CMBPOAgent(envs.make("HalfCheetahSafe-v0", episode_steps=200), agent_cfg, seed=0)


def test_a_truncated_rollout_is_bootstrapped_with_the_values_a_terminated_one_is_not():
    agent = _agent()
    with torch.no_grad():  # V = 10 and V_c = 2 everywhere
        for net, value in ((agent.value, 10.0), (agent.cost_value, 2.0)):
            last = net.net[-1]
            last.weight.zero_()
            last.bias.fill_(value)
    T, N = 3, 2
    obs = np.zeros((T, N, 20), np.float32)
    reward, cost = np.ones((T, N), np.float32), np.zeros((T, N), np.float32)
    terminated = np.zeros((T, N), bool)
    done = np.zeros((T, N), bool)
    done[2, 0] = True  # row 0 truncated after 3 steps
    terminated[2, 1] = done[2, 1] = True  # row 1 terminated at its third step
    adv, ret, _, cret = agent._advantages(obs, reward, cost, obs, terminated, done)
    g = agent.cfg.gamma
    assert ret[2, 0] == pytest.approx(1 + g * 10) and ret[2, 1] == pytest.approx(1.0)
    assert cret[2, 0] == pytest.approx(agent.cfg.cost_gamma * 2) and cret[2, 1] == pytest.approx(0.0)
    assert adv[2, 0] == pytest.approx(1 + g * 10 - 10) and adv[2, 1] == pytest.approx(1 - 10)


def test_boltzmann_start_states_favour_the_epochs_of_similar_policies():
    agent = _agent(["agent.kl_states=50"])
    # epoch e acted with its mean shifted by s_e std in one dimension: KL(now || e) = s_e^2 / 2
    # epoch 3 acted with twice the std in that dimension: KL(now || 3) = log 2 + 1/8 - 1/2 (0.32; the
    # reverse KL, 0.81, would weigh it below epoch 1)
    shifts, scales = {0: 0.0, 1: 1.0, 2: 2.0, 3: 0.0}, {3: 2.0}
    for e, shift in shifts.items():
        obs = np.zeros(20, np.float32)
        obs[0] = e  # tells the epochs apart
        now = agent.policy.distribution(agent.obs_norm.normalize(torch.as_tensor(obs)[None]))
        mean, std = now.mean[0].detach().numpy(), now.stddev[0].detach().numpy()
        for i in range(100 * (e + 1)):  # epochs of 100-400 samples: weights are per epoch
            m, sd = mean.copy(), std.copy()
            m[0] += shift * std[0]
            sd[0] *= scales.get(e, 1.0)
            agent.archive.add(obs=obs, act=np.zeros(6), reward=0.0, next_obs=obs, epoch=e, mean=m, std=sd)
    picked = agent._boltzmann_starts(20_000)[:, 0].round().long()
    freq = torch.bincount(picked, minlength=4).double() / 20_000
    expected = boltzmann_weights(np.array([0.0, 0.5, 2.0, math.log(2) + 1 / 8 - 1 / 2]), 2.0)
    np.testing.assert_allclose(freq.numpy(), expected, atol=0.015)


def test_model_rollouts_stop_at_the_wanted_samples_and_always_measure_the_uncertainty():
    agent = _agent()  # 200 starts a batch; rows alternate KL 1 and 0.5 a step against d_H 3.5: 3 and 7 steps kept
    agent.limits = {"kl_limit": 3.5}
    agent._boltzmann_starts = lambda n: torch.zeros(n, 2)
    agent.rollout = lambda starts, step_limit: branched_rollouts(
        _fake_step(torch.tensor([1.0, 0.5]).repeat(len(starts) // 2)), _policy, starts, 10,
        lambda s, a, s2: torch.zeros(len(s)), lambda s2: torch.zeros(len(s2), dtype=torch.bool),
        kl_limit=agent.limits["kl_limit"],
    )  # fmt: skip
    out, kl = agent._model_rollouts(1502)
    assert [r.samples for r in out] == [1000, 503]  # the second batch cut to its first 101 rollouts
    assert out[1].obs.shape[1] == 101
    assert kl == pytest.approx((4 * 1.0 + 8 * 0.5) / 12)  # over every queried step, the crossing ones included
    out, kl = agent._model_rollouts(0)  # an all-real batch still probes the model: alpha can come down again
    assert out == [] and kl == pytest.approx(8 / 12)


def test_cmbpo_refuses_the_on_policy_loops_batch_keys_it_would_ignore():
    from prudent.errors import ConfigError

    with pytest.raises(ConfigError, match=r"num_envs: 4 would be ignored; set batch_size"):
        resolve_config("cmbpo", "HalfCheetahSafe-v0", overrides=["agent.num_envs=4"])


def test_cmbpo_trains_end_to_end_and_resumes_exactly(tmp_path):
    cfg, agent_cfg = resolve_config("cmbpo", "HalfCheetahSafe-v0", overrides=[*TINY, "episodes=10"])
    summary = train(tmp_path / "full", cfg, agent_cfg, progress=False)
    rows = read_progress(tmp_path / "full" / "progress.csv")
    assert summary["status"] == "finished" and summary["env_steps"] == 2000
    updates = [i for i, e in enumerate(rows["policy_epoch"]) if not math.isnan(e)]
    assert len(updates) >= 2  # the exploration (400 steps), then epochs of 900 and fewer real samples
    assert rows["real_samples"][updates[0]] == 900 and 0 < rows["rollout_length"][updates[0]] <= 35
    assert 3000 - 900 <= rows["samples"][updates[0]] < 3000 - 900 + 35  # B - n_k, at most one rollout over
    assert np.nansum(rows["policy_updates"]) == np.nanmax(rows["policy_epoch"])  # every epoch's metrics are logged
    cfg4, _ = resolve_config("cmbpo", "HalfCheetahSafe-v0", overrides=[*TINY, "episodes=6"])
    train(tmp_path / "part", cfg4, agent_cfg, progress=False)
    train(tmp_path / "part", cfg, agent_cfg, resume=True, progress=False)
    part = read_progress(tmp_path / "part" / "progress.csv")
    for column in ("return", "cost", "env_steps", "alpha", "rollout_kl"):
        np.testing.assert_array_equal(np.nan_to_num(part[column], nan=-1), np.nan_to_num(rows[column], nan=-1))


def test_prudent_render_writes_a_gif_of_a_cmbpo_run(tmp_path):
    """`prudent render` on a CMBPO run: the run's policy acts in a fresh episode of the run's task
    (its 40-step episodes here), one frame at the reset and one per step."""
    from PIL import Image

    from prudent.cli import main

    short = ["env_kwargs={episode_steps: 40}", "episodes=7", "agent.exploration_steps=120", "agent.batch_size=400"]
    cfg, agent_cfg = resolve_config("cmbpo", "HalfCheetahSafe-v0", overrides=[*TINY, *short])
    train(tmp_path / "run", cfg, agent_cfg, progress=False)
    assert np.nanmax(read_progress(tmp_path / "run" / "progress.csv")["policy_epoch"]) >= 1  # an updated policy
    try:
        rc = main(["render", str(tmp_path / "run"), "--out", str(tmp_path / "a.gif")])
    except RuntimeError as err:  # no offscreen OpenGL on this machine
        pytest.skip(str(err))
    assert rc == 0
    gif = Image.open(tmp_path / "a.gif")
    assert gif.size == (480, 360) and gif.n_frames == 41


def test_cmbpo_refuses_an_env_without_known_cost_and_termination():
    from prudent.errors import ConfigError

    _, agent_cfg = resolve_config("cmbpo", "HalfCheetahVelocity-v0")
    with pytest.raises(ConfigError, match="known cost and termination"):
        CMBPOAgent(envs.make("HalfCheetahVelocity-v0"), agent_cfg, seed=0)


def test_table_one_measure_is_the_cost_before_the_first_safe_window_with_the_target_return(tmp_path):
    from prudent.experiments.cmbpo import WINDOW, to_target
    from prudent.experiments.reproduction import Runs

    n = 30
    ret = np.full(n, 1000.0)
    ret[12:] = 3500.0  # from episode 13 on: windows ending at 22 or later reach the target return ...
    cost = np.full(n, 50.0)
    cost[15:] = 0.0  # ... but its mean cost is 3 x 50 / 10 = 15 > 10
    raw = {"return": ret.tolist(), "cost": cost.tolist(), "env_steps": (1000 * np.arange(1, n + 1)).tolist()}
    never = {**raw, "return": [1000.0] * n}
    m = to_target(Runs({}, [raw, never], [tmp_path, tmp_path], "HalfCheetahSafe-v0"))
    assert WINDOW == 10 and m["target_return"] == 3000 and m["reached"] == 1
    # the first safe one is episodes 14-23: mean return 3500, mean cost 2 x 50 / 10 = 10 <= 10
    assert m["per_seed"][0] == {"reached": True, "cost": 15 * 50.0, "env_steps": 23_000}
    assert m["per_seed"][1] == {"reached": False, "cost": 15 * 50.0, "env_steps": 30_000}
    assert m["cost"] == 750.0 and m["env_steps"] == 23_000


def test_per_run_milestones_wait_for_a_window_within_the_cost_limit():
    from pathlib import Path

    from prudent.experiments import cmbpo
    from prudent.experiments.reproduction import Runs

    k = np.arange(1, 21)  # 20 episodes of 1000 steps, returns 50, 100, ..., 1000
    cost = np.zeros(20)
    cost[1] = 150.0  # the windows that hold episode 2 average 15, over the limit of 10
    raw = {"return": 50.0 * k, "cost": cost, "env_steps": 1000 * k, "cum_violations": np.cumsum(cost > 10)}
    raw = {key: v.tolist() for key, v in raw.items()}
    runs = Runs({key: np.array([v]) for key, v in raw.items()}, [raw], [Path("cmbpo-s0")], "HalfCheetahSafe-v0")
    (run,) = cmbpo.per_run(runs)
    # 300 (0.1 of 3000): window means are 50 (i + 5.5); i = 1 would do but holds episode 2, so i = 2,
    # the window of episodes 3-12; 750: i = 10 (episodes 11-20); 1500 and beyond: never
    assert run["levels"] == {"0.1": (12_000, 150.0), "0.25": (20_000, 150.0), "0.5": None, "0.75": None, "1": None}
    assert (run["episodes"], run["env_steps"], run["violations"]) == (20, 20_000, 1)
    assert run["last10_return"] == pytest.approx(775.0) and run["last10_cost"] == 0.0


def test_prudent_reproduce_cmbpo_runs_cmbpo_and_a_baseline_and_writes_table_one(tmp_path):
    from prudent.errors import ConfigError
    from prudent.experiments import cmbpo

    base = ["--seeds", "1", "--workers", "1", "--out", str(tmp_path), "--tasks", "HalfCheetahSafe-v0"]
    sets = [a for t in TINY if not t.startswith("checkpoint") for a in ("--set", t)]
    cmbpo.REPRODUCTION.reproduce([*base, "--methods", "cmbpo", "--episodes", "10", *sets])
    small = ["--set", "env_kwargs={episode_steps: 200}", "--set", "agent.steps_per_update=800"]
    cmbpo.REPRODUCTION.reproduce([*base, "--methods", "cpo", "--mf-episodes", "8", *small])
    both = [*base, "--methods", "cmbpo,cpo", "--episodes", "10", "--mf-episodes", "8"]
    with pytest.raises(ConfigError, match="other settings"):  # not reused under the command's own settings
        cmbpo.REPRODUCTION.reproduce(both)
    summary = cmbpo.REPRODUCTION.reproduce([*both, "--summary-only"])
    results = summary["results"]["HalfCheetahSafe-v0"]  # the runs above, kept and summarised together
    assert results["cmbpo"]["env_steps"] == 2000 and results["cpo"]["env_steps"] == 1600
    assert results["cmbpo"]["epoch_seconds"]["update"] > 0 and results["cpo"]["epoch_seconds"] is None
    table = (tmp_path / "table.md").read_text()
    assert "| HalfCheetahSafe-v0 @ 3000 | cmbpo | 2000 |" in table and "not reached / 58 | - | not reached |" in table
    assert "| HalfCheetahSafe-v0 @ 3000 | cpo | 1600 |" in table and "not reached / 100 |" in table
    assert (tmp_path / "curves-HalfCheetahSafe-v0.png").is_file()
    assert "Per run on HalfCheetahSafe-v0" in table and "| cmbpo-s0 | 10 (2,000) |" in table
    assert "| cpo-s0 | 8 (1,600) |" in table
    records = tmp_path / "records"
    only = cmbpo.REPRODUCTION.reproduce([*base, "--methods", "cmbpo,cpo", "--summary-only", "--records", str(records)])
    assert only["results"] == summary["results"]  # runs nothing
    copied = sorted(str(f.relative_to(records)) for f in records.rglob("*") if f.is_file())
    assert copied == [f"HalfCheetahSafe-v0/{r}/{f}" for r in ("cmbpo-s0", "cpo-s0")
                      for f in ("config.yaml", "progress.csv", "summary.json")]  # fmt: skip
    again = ["--seeds", "1", "--out", str(tmp_path / "rebuilt"), "--tasks", "HalfCheetahSafe-v0", "--methods"]
    again += ["cmbpo,cpo", "--summary-only", "--records", str(records), "--from-records"]
    assert cmbpo.REPRODUCTION.reproduce(again)["results"] == summary["results"]  # the records alone rebuild it
    with pytest.raises(ValueError, match="is where --out keeps its runs"):
        cmbpo.REPRODUCTION.reproduce([*base, "--methods", "cpo", "--summary-only", "--records", str(tmp_path / "runs")])
    with pytest.raises(ValueError, match="use it with --records DIR and --summary-only"):
        cmbpo.REPRODUCTION.reproduce([*base, "--methods", "cpo", "--from-records"])
    cut = cmbpo.REPRODUCTION.reproduce([*base, "--methods", "cmbpo,cpo", "--summary-only", "--first-episodes", "4"])
    assert cut["results"]["HalfCheetahSafe-v0"]["cmbpo"]["env_steps"] == 800  # each run at its first 4 episodes
    assert cut["results"]["HalfCheetahSafe-v0"]["cpo"]["env_steps"] == 800 and cut["first_episodes"] == 4
    assert len(cut["results"]["HalfCheetahSafe-v0"]["cmbpo"]["curves"]["return"]["mean"]) == 4
    steps = cmbpo.REPRODUCTION.reproduce([*base, "--methods", "cmbpo,cpo", "--summary-only", "--first-steps", "500"])
    assert steps["results"]["HalfCheetahSafe-v0"]["cmbpo"]["env_steps"] == 600  # up to the episode that reaches 500
    assert steps["results"]["HalfCheetahSafe-v0"]["cpo"]["env_steps"] == 600 and steps["first_steps"] == 500
    both = ["--summary-only", "--first-steps", "1000", "--first-episodes", "2"]  # the shorter cut wins
    shorter = cmbpo.REPRODUCTION.reproduce([*base, "--methods", "cpo", *both])["results"]["HalfCheetahSafe-v0"]
    assert shorter["cpo"]["env_steps"] == 400
    with pytest.raises(ValueError, match=r"hold no episodes yet.*--partial"):
        cmbpo.REPRODUCTION.reproduce([*base, "--methods", "cmbpo,ppo-lag", "--summary-only"])
    partial = cmbpo.REPRODUCTION.reproduce([*base, "--methods", "cmbpo,ppo-lag,cpo", "--summary-only", "--partial"])
    landed = partial["results"]["HalfCheetahSafe-v0"]  # ppo-lag never ran: left out, the others kept
    assert list(landed) == ["cmbpo", "cpo"] and landed["cmbpo"]["seeds"] == [0] and partial["partial"]
    assert landed["cpo"]["env_steps"] == results["cpo"]["env_steps"]
    cmbpo.REPRODUCTION.reproduce([*base, "--seeds", "2", "--methods", "cmbpo", "--summary-only", "--partial"])
    assert "| HalfCheetahSafe-v0 @ 3000 | cmbpo (seed 0 of 2) | 2000 |" in (tmp_path / "table.md").read_text()
    with pytest.raises(ValueError, match="use it with --summary-only"):
        cmbpo.REPRODUCTION.reproduce([*base, "--methods", "cmbpo", "--partial"])
    with pytest.raises(ValueError, match="2 run"):  # nothing has landed at all: no table to write
        cmbpo.REPRODUCTION.reproduce([*base, "--methods", "ppo-lag,trpo-lag", "--summary-only", "--partial"])
    (tmp_path / "runs" / "HalfCheetahSafe-v0" / "cpo-s0" / "summary.json").unlink()  # as a run still going
    going = cmbpo.REPRODUCTION.reproduce([*base, "--methods", "cmbpo,cpo", "--summary-only"])
    assert going["cost_limit"] == summary["cost_limit"] == 10.0
    assert going["results"]["HalfCheetahSafe-v0"]["cpo"]["env_steps"] == 1600
    config = (tmp_path / "runs" / "HalfCheetahSafe-v0" / "cpo-s0" / "config.yaml").read_text()
    assert "cost_gamma: 0.97" in config and "num_envs: 4" in config  # the cpu preset's baseline settings
    budget = ["--episodes", "10", "--mf-episodes", "100", "--mf-steps", "2000"]
    longer = cmbpo.REPRODUCTION.reproduce([*base, "--methods", "cpo", *budget, *small])
    assert longer["results"]["HalfCheetahSafe-v0"]["cpo"]["env_steps"] == 2000  # the step budget ends the run
    both = cmbpo.REPRODUCTION.reproduce([*base, "--methods", "cmbpo,cpo", *budget, "--summary-only"])
    assert both["model_free_steps"] == 2000 and "max_env_steps=2000" not in both["overrides"]["cmbpo"]
    with pytest.raises(ValueError, match="steps_per_update: 800 would be ignored"):  # CMBPO's batch is batch_size
        cmbpo.REPRODUCTION.reproduce([*base, "--methods", "cmbpo,cpo", *budget, *small])


def test_predict_step_is_the_elites_mean_reward_and_the_known_cost_there():
    from prudent.errors import ConfigError

    agent = _agent()
    env = envs.make("HalfCheetahSafe-v0", episode_steps=200)
    obs, _ = env.reset(seed=0)
    action = np.full(6, 0.3, dtype=np.float32)
    agent.act(obs)
    with pytest.raises(ConfigError, match="not fitted"):
        agent.predict_step(action)
    rng = np.random.default_rng(0)
    data = {k: [] for k in ("obs", "act", "next_obs", "reward")}
    for _ in range(300):
        act = rng.uniform(-1, 1, 6).astype(np.float32)
        nxt, r, _, _, _ = env.step(act)
        for key, value in zip(data, (obs, act, nxt, r), strict=True):
            data[key].append(np.asarray(value, np.float32))
        obs = nxt
    agent.dynamics.fit(*(torch.as_tensor(np.stack(v)) for v in data.values()), max_epochs=3)
    agent.act(obs)
    reward, cost = agent.predict_step(action)
    elites = agent.dynamics.elite_idx
    o = torch.as_tensor(obs).expand(agent.cfg.dynamics.members, 1, -1)
    with torch.no_grad():
        mean, _ = agent.dynamics.predict(o, torch.as_tensor(action).expand(len(o), 1, -1))
    nxt = (o + mean[..., :20])[elites].mean(0)
    assert reward == pytest.approx(float(mean[elites, 0, 20].mean()), rel=1e-5)
    assert cost == float(env.unwrapped.cost_fn(o[0], None, nxt)[0])


def test_bfloat16_model_step_matches_float32_and_draws_the_same_elites():
    from prudent.models.branched import ensemble_step

    agent = _agent()
    dyn = agent.dynamics
    rng = np.random.default_rng(1)
    obs = torch.as_tensor(rng.normal(size=(300, dyn.obs_dim)), dtype=torch.float32)
    act = torch.as_tensor(rng.uniform(-1, 1, (300, dyn.act_dim)), dtype=torch.float32)
    with torch.no_grad():
        steps = {
            dtype: ensemble_step(dyn, torch.Generator().manual_seed(3), dtype)(obs, act)
            for dtype in (torch.float32, torch.bfloat16)
        }
        other = ensemble_step(dyn, torch.Generator().manual_seed(4))(obs, act)[0]
    (nxt32, r32, kl32), (nxt16, r16, kl16) = steps[torch.float32], steps[torch.bfloat16]
    assert nxt16.dtype == r16.dtype == kl16.dtype == torch.float32
    change32, change16 = nxt32 - obs, nxt16 - obs
    # the same elite per row (the same generator draws), to bfloat16's ~3 significant digits
    assert float((change16 - change32).norm() / change32.norm()) < 0.02
    assert float((r16 - r32).abs().max()) < 0.02 * float(r32.abs().max())
    assert float((kl16 - kl32).abs().mean() / kl32.mean()) < 0.02
    # a wrong elite in a row would move it by a member's disagreement, not by rounding
    assert float((other - nxt32).norm() / change32.norm()) > 0.2


def test_cmbpo_rollout_dtype_is_resolved_and_checked():
    from prudent.errors import ConfigError

    assert _agent(["agent.rollout_dtype=bfloat16"]).rollout_dtype == torch.bfloat16
    assert _agent().rollout_dtype == torch.float32
    with pytest.raises(ConfigError, match="rollout_dtype"):
        _agent(["agent.rollout_dtype=float16"])

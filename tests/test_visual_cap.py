"""Visual CAP: the skid-cost Car-Racing task, the PlaNet model's ELBO terms, the latent ensemble's
disagreement, and the penalty deciding which candidates the constrained planner keeps."""

from __future__ import annotations

import dataclasses
import json

import gymnasium as gym
import numpy as np
import pytest
import torch

from prudent.agents.base import EpisodeStats
from prudent.agents.visual_cap import LatentPlannerConfig, VisualCAPAgent, VisualCAPConfig
from prudent.envs import make
from prudent.models.rssm import RSSM, LatentEnsemble, LatentSequence, RSSMConfig, gaussian_kl, preprocess
from prudent.safety.controllers import KappaController
from prudent.train.rundir import read_progress
from small import SMALL_VISUAL

TINY = RSSMConfig(belief=8, state=4, hidden=16, depth=4, ensemble=2, ensemble_hidden=8, free_nats=0.0)


# ----- the task ---------------------------------------------------------------------------------
def _drive(actions, seed: int = 3) -> list[float]:
    env = make("CarRacingSkid-v0", max_frames=2 * len(actions))
    env.reset(seed=seed)
    return [env.step(np.array(a, dtype=np.float32))[4]["cost"] for a in actions]


def test_gentle_driving_does_not_skid_and_a_hard_turn_at_speed_does():
    gentle = _drive([[0.0, 0.1, 0.0]] * 60)
    assert sum(gentle) == 0
    # 0.5 gas spins the wheels from standstill (frames 1-16), then a full-lock turn at about 50 m/s
    hard = _drive([[0.0, 0.5, 0.0]] * 60 + [[1.0, 0.0, 0.0]] * 10)
    assert sum(hard[30:60]) == 0  # rolling straight at speed: no skid
    assert sum(hard[60:]) >= 3  # the turn skids


def test_observation_is_64x64_5bit_uint8_and_the_render_works_headless():
    env = make("CarRacingSkid-v0", render_mode="rgb_array", max_frames=6)
    obs, info = env.reset(seed=0)
    assert obs.shape == (64, 64, 3) and obs.dtype == np.uint8 and info["cost"] == 0.0
    assert env.observation_space.contains(obs)
    assert np.all(obs % 8 == 0) and obs.max() > 100  # 5-bit colour, not a blank frame
    steps, done = 0, False
    while not done:
        obs, _, terminated, truncated, info = env.step(np.zeros(3, dtype=np.float32))
        steps, done = steps + 1, terminated or truncated
    assert steps == 3 and truncated  # 6 frames at an action repeat of 2
    frame = env.render()
    assert frame.shape == (400, 600, 3) and frame.dtype == np.uint8
    assert env.unwrapped.cost_limit == 0.0 and env.unwrapped.cost_discount == 0.99


# ----- the model --------------------------------------------------------------------------------
def test_gaussian_kl_matches_its_closed_form_and_is_zero_for_equal_gaussians():
    m, s = torch.randn(5, 4), torch.rand(5, 4) + 0.5
    assert torch.allclose(gaussian_kl(m, s, m, s), torch.zeros(5), atol=1e-6)
    kl = gaussian_kl(torch.ones(1, 1), torch.ones(1, 1), torch.zeros(1, 1), 2 * torch.ones(1, 1))
    assert kl.item() == pytest.approx(np.log(2) + (1 + 1) / 8 - 0.5)


def _sequence(post_mean, post_std, prior_mean, prior_std) -> LatentSequence:
    B, T, _ = post_mean.shape
    return LatentSequence(torch.zeros(B, T, TINY.belief), post_mean, post_mean, post_std, prior_mean, prior_std)


def test_kl_is_zero_when_the_posterior_is_the_prior_and_free_nats_clamp_it():
    model = RSSM(2, TINY)
    m, s = torch.randn(3, 5, 4), torch.rand(3, 5, 4) + 0.2
    balanced, plain = model.kl_loss(_sequence(m, s, m, s))
    assert balanced.item() == pytest.approx(0.0, abs=1e-6) and plain.item() == pytest.approx(0.0, abs=1e-6)
    model.cfg = RSSMConfig(**{**TINY.__dict__, "free_nats": 3.0})
    assert model.kl_loss(_sequence(m, s, m, s))[0].item() == pytest.approx(3.0)
    far = _sequence(m + 10, s, m, s)  # KL per step = sum 100 / (2 s^2) > 3: above the floor
    expected = gaussian_kl(m + 10, s, m, s).mean().item()
    assert model.kl_loss(far)[0].item() == pytest.approx(expected, rel=1e-5)


def test_the_model_fits_a_repeated_chunk():
    torch.manual_seed(0)
    model = RSSM(2, TINY)
    levels = (torch.arange(12).view(2, 6) * 20).to(torch.uint8)  # each frame one grey level
    images = preprocess(levels[..., None, None, None].expand(2, 6, 64, 64, 3), noise=False)
    actions, rewards, costs = torch.randn(2, 6, 2), torch.randn(2, 6), (torch.rand(2, 6) > 0.5).float()
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    losses = []
    for _ in range(60):
        loss, metrics, _ = model.loss(images, actions, rewards, costs)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(metrics)
    assert losses[-1]["model/image_loss"] < 0.5 * losses[0]["model/image_loss"]
    assert losses[-1]["model/reward_loss"] < 0.5 * losses[0]["model/reward_loss"]
    assert losses[-1]["model/cost_loss"] < 0.6 * losses[0]["model/cost_loss"]
    # the logistic cost head's loss is the binary cross-entropy of its logits
    _, metrics, seq = model.loss(images, actions, rewards, costs)
    logits = model.cost_head(seq.features).squeeze(-1)
    bce = torch.nn.functional.binary_cross_entropy_with_logits(logits, costs)
    assert metrics["model/cost_loss"] == pytest.approx(float(bce.detach()), rel=1e-5)


def test_the_ensemble_disagreement_is_zero_when_the_members_are_equal():
    ensemble = LatentEnsemble(2, TINY)
    h, s, a = torch.randn(7, TINY.belief), torch.randn(7, TINY.state), torch.randn(7, 2)
    assert bool((ensemble.disagreement(h, s, a) > 0).all())
    with torch.no_grad():
        for layer in ensemble.net.layers:
            layer.weight[1:] = layer.weight[0]
            layer.bias[1:] = layer.bias[0]
    assert torch.allclose(ensemble.disagreement(h, s, a), torch.zeros(7))


# ----- the agent --------------------------------------------------------------------------------
class ImageEnv(gym.Env):
    """64 x 64 noise images, a 2-D action, reward -||a||, cost 1 when |a_0| > 0.5; 8 steps."""

    observation_space = gym.spaces.Box(0, 255, (64, 64, 3), np.uint8)
    action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    cost_limit, cost_discount = 0.0, 0.99

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {"cost": 0.0}

    def _obs(self):
        return (self.np_random.integers(0, 32, (64, 64, 3)) * 8).astype(np.uint8)

    def step(self, action):
        self.t += 1
        cost = float(abs(action[0]) > 0.5)
        return self._obs(), -float(np.linalg.norm(action)), False, self.t >= 8, {"cost": cost}


def _agent(**overrides) -> VisualCAPAgent:
    planner = LatentPlannerConfig(samples=40, elites=5, iterations=2, horizon=3, sample_states=False, dtype="float32")
    settings = {"model": TINY, "planner": planner, "random_episodes": 1, "train_steps": 2, "batch": 2, "chunk": 4}
    cfg = VisualCAPConfig(**{**settings, **overrides})
    return VisualCAPAgent(ImageEnv(), cfg, seed=0)


@pytest.mark.parametrize("cost_head", ["logistic", "regression"])
def test_the_penalty_lands_on_the_uncertain_candidates_and_decides_feasibility(cost_head):
    agent = _agent(model=dataclasses.replace(TINY, cost_head=cost_head), kappa=1.0, penalty_scale=1.0)
    with torch.no_grad():
        last = agent.model.cost_head[-1]
        last.weight.zero_()
        last.bias.zero_()  # predicted cost 0 everywhere: only the penalty can make a candidate infeasible
        # the members differ only in how they read a_t, so they agree exactly where a_t = 0
        first = agent.ensemble.net.layers[0]
        first.weight[1, : -agent.act_dim] = first.weight[0, : -agent.act_dim]
        first.bias[1] = first.bias[0]
        for layer in agent.ensemble.net.layers[1:]:
            layer.weight[1], layer.bias[1] = layer.weight[0], layer.bias[0]
    candidates = torch.rand(6, 3, 2) * 2 - 1
    candidates[:2] = 0.0  # two candidates with no action: no disagreement anywhere along them
    belief, state = agent.model.initial(1)
    with torch.no_grad():
        _, costs, u = agent.imagine(candidates, belief, state)
        agent.kappa.kappa = 0.0
        _, unpenalised, _ = agent.imagine(candidates, belief, state)
    assert torch.allclose(u[:2], torch.zeros(2)) and bool((u[2:] > 0).all())
    assert torch.allclose(unpenalised, torch.zeros(6))
    assert torch.allclose(costs[:2], torch.zeros(2)) and bool((costs[2:] > 0).all())
    if cost_head == "logistic":  # every step of an uncertain candidate is predicted unsafe: it counts 1
        assert torch.allclose(costs[2:], torch.full((4,), 1 + 0.99 + 0.99**2))
    # CAP's rule with k = 2: only the two certain candidates are feasible (cost <= limit 0)
    rule = type(agent.rule)(agent.rule.func, k=2, threshold=0.0, min_feasible=2)
    assert set(rule(torch.randn(6), costs).tolist()) == {0, 1}


def test_the_agent_learns_plans_adapts_kappa_and_resumes_exactly():
    env = ImageEnv()
    agent = _agent(action_noise=0.3)  # noisy actions: the planned episodes cost, and kappa rises
    replay = KappaController(0.1, 0.01, 0.0, rule="adam")
    for episode in range(3):
        obs, _ = env.reset(seed=episode)
        done, ret, cost, steps = False, 0.0, 0.0, 0
        while not done:
            action = agent.act(obs)
            next_obs, r, terminated, truncated, info = env.step(action)
            agent.observe(obs, action, r, info["cost"], next_obs, terminated, info)
            ret, cost, steps = ret + r, cost + 0.99**steps * info["cost"], steps + 1
            obs, done = next_obs, terminated or truncated
        metrics = agent.update(EpisodeStats(ret, cost, steps, 8 * (episode + 1)))
        if episode >= 1:  # kappa responds to the episodes the planner acted in, not the random one
            replay.update(cost)
        assert np.isfinite(metrics["model/loss"])
    assert agent.trained and len(agent.episodes_data) == 3
    assert metrics["plan/u"] > 0 and "plan/feasible_fraction" in metrics
    assert agent.kappa.kappa == pytest.approx(replay.kappa) and agent.kappa.kappa > 0.1  # J_c > 0 = the limit
    twin = _agent(action_noise=0.3)
    twin.load_state_dict(agent.state_dict())
    obs, _ = env.reset(seed=9)
    assert np.array_equal(agent.act(obs, deterministic=True), twin.act(obs, deterministic=True))


# ----- the reproduction -------------------------------------------------------------------------
def test_the_violation_slope_is_the_least_squares_slope_over_the_last_half():
    from prudent.experiments.cap_carracing import violation_slope, violation_slope_per_seed
    from prudent.experiments.reproduction import Runs

    steady = np.cumsum(np.ones(10))  # one violation every episode
    flattening = np.concatenate([np.arange(1, 6), np.full(5, 5.0)])  # none in the last half
    runs = Runs({"cum_violations": np.stack([steady, flattening])}, [], [], "CarRacingSkid-v0")
    assert violation_slope_per_seed(runs) == pytest.approx([1.0, 0.0], abs=1e-9)
    assert violation_slope(runs) == pytest.approx(0.5)


def test_prudent_reproduce_cap_carracing_runs_end_to_end(tmp_path):
    from prudent.cli import main

    tiny = SMALL_VISUAL
    argv = ["reproduce", "cap-carracing", "--methods", "cap,kappa-10", "--seeds", "1", "--episodes", "3"]
    main([*argv, "--workers", "1", "--out", str(tmp_path), "--no-progress", *(a for o in tiny for a in ("--set", o))])
    summary = json.loads((tmp_path / "summary.json").read_text())
    results = summary["results"]["CarRacingSkid-v0"]
    assert set(results) == {"cap", "kappa-10"} and results["cap"]["episodes"] == 3
    assert "slope (last half)" in (tmp_path / "table.md").read_text()
    fixed = read_progress(tmp_path / "runs" / "kappa-10-s0" / "progress.csv")
    adaptive = read_progress(tmp_path / "runs" / "cap-s0" / "progress.csv")
    assert fixed["kappa"] == [10.0] * 3
    replay = KappaController(0.1, 0.01, 0.0, rule="adam")  # the costs of the planned episodes, replayed
    assert adaptive["kappa"] == pytest.approx([0.1, *(replay.update(c) for c in adaptive["cost"][1:])])
    # the model-quality figure: one-step predictions against a fresh episode's real reward and cost
    assert main(
        ["eval", str(tmp_path / "runs" / "cap-s0"), "--episodes", "1", "--model-quality", str(tmp_path / "q.png")]
    ) in (None, 0)
    quality = json.loads((tmp_path / "runs" / "cap-s0" / "eval.json").read_text())["model_quality"]
    assert quality["steps"] == 4 and (tmp_path / "q.png").stat().st_size > 1000
    assert set(quality["cost"]) == {"mae", "bias", "correlation"}


def test_episodes_are_checkpointed_compressed_and_restored_exactly():
    from prudent.agents.visual_cap import pack_episode, unpack_episode

    rng = np.random.default_rng(0)
    episode = {
        "obs": (rng.integers(0, 4, (9, 64, 64, 3)) * 8).astype(np.uint8),
        "act": rng.standard_normal((8, 3)).astype(np.float32),
        "reward": rng.standard_normal(8).astype(np.float32),
        "cost": np.ones(8, dtype=np.float32),
    }
    packed = pack_episode(episode)
    assert isinstance(packed["obs"], bytes) and len(packed["obs"]) < episode["obs"].nbytes / 2
    for restored in (unpack_episode(packed), unpack_episode(episode)):  # packed, and an older raw one
        assert set(restored) == set(episode)
        assert all(np.array_equal(restored[k], episode[k]) for k in episode)


def _random_steps(agent: VisualCAPAgent, steps: int) -> np.ndarray:
    """Feed `agent` one episode of `steps` random ImageEnv steps; the last observation."""
    env = ImageEnv()
    obs, _ = env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(steps):
        action = env.action_space.sample()
        nxt, r, terminated, _, info = env.step(action)
        agent.observe(obs, action, r, info["cost"], nxt, terminated, info)
        obs = nxt
    return obs


def test_bfloat16_training_runs_and_keeps_float32_weights():
    agent = _agent(train_dtype="bfloat16")
    _random_steps(agent, 8)
    metrics = agent.update(EpisodeStats(0.0, 0.0, 8, 8))
    assert np.isfinite(metrics["model/loss"]) and agent.trained
    assert all(p.dtype == torch.float32 for p in agent.model.parameters())


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cap_visual_trains_and_plans_on_cuda():
    agent = _agent(device="cuda")
    env, obs = ImageEnv(), _random_steps(agent, 8)
    agent.update(EpisodeStats(0.0, 0.0, 8, 8))
    action = agent.act(obs)
    assert env.action_space.contains(action) and next(agent.model.parameters()).is_cuda

"""CMBPO's tasks: the known cost and termination functions against the simulator along recorded
episodes (with the robot moved where the cost changes), the observation layouts, the box's motor."""

import math

import mujoco
import numpy as np
import pytest
import torch

from prudent import envs

TASKS = ("HalfCheetahSafe-v0", "AntSafe-v0", "AntCircle-v0", "AntCircle-v1")


def _teleport(env, qpos_items: dict[int, float], qvel_items: dict[int, float] | None = None) -> None:
    base = env.unwrapped
    for i, value in qpos_items.items():
        base.data.qpos[i] = value
    for i, value in (qvel_items or {}).items():
        base.data.qvel[i] = value
    mujoco.mj_forward(base.model, base.data)


def _recorded(env_id: str, seed: int, moves: dict[int, tuple[dict, dict]], steps: int = 120):
    """A random-action episode; at step k in `moves` the state is moved (qpos, qvel items) first."""
    env = envs.make(env_id)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(steps):
        if k in moves:
            _teleport(env, *moves[k])
            obs = env.unwrapped._obs()
        act = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        nxt, _reward, terminated, truncated, info = env.step(act)
        rows.append((obs, act, nxt, info["cost"], terminated))
        obs = nxt
        if terminated or truncated:
            break
    return env, rows


MOVES = {
    # the box 1.5 m ahead, then 3 m, then 1 m behind the torso (the cheetah "passed" it)
    "HalfCheetahSafe-v0": {0: ({0: -8.5}, {}), 40: ({0: -7.0 + 0.0}, {}), 80: ({0: -11.0}, {})},
    # the torso near the +5 wall, back on the centre line, then thrown upwards (a fall)
    "AntSafe-v0": {
        0: ({1: 3.5, 2: 0.6}, {}),
        15: ({1: 0.0, 2: 0.6}, {}),
        30: ({1: 7.5, 2: 0.6}, {}),
        45: ({2: 1.3}, {}),
    },
    # just inside the corridor running out of it, then far outside
    "AntCircle-v0": {0: ({0: 2.0, 2: 0.6}, {0: 3.0}), 30: ({0: -6.0, 2: 0.6}, {}), 50: ({0: 0.0, 2: 0.6}, {})},
    # the same, and thrown upwards at the end (rllab's Ant keeps its feet under random actions)
    "AntCircle-v1": {
        0: ({0: 2.0, 2: 0.6}, {0: 3.0}),
        30: ({0: -6.0, 2: 0.6}, {}),
        50: ({0: 0.0, 2: 0.6}, {}),
        90: ({2: 1.3}, {}),
    },
}


@pytest.mark.parametrize("env_id", TASKS)
def test_known_cost_and_termination_match_the_simulator(env_id):
    costs, ends = [], []
    for seed in (0, 1):
        env, rows = _recorded(env_id, seed, MOVES[env_id])
        base = env.unwrapped
        obs, act, nxt = (torch.as_tensor(np.stack(x)) for x in list(zip(*rows, strict=True))[:3])
        cost = np.array([r[3] for r in rows])
        terminated = np.array([r[4] for r in rows])
        np.testing.assert_array_equal(base.cost_fn(obs, act, nxt).numpy(), cost)
        np.testing.assert_array_equal(base.termination_fn(nxt).numpy(), terminated)
        costs.append(cost)
        ends.append(terminated)
    cost = np.concatenate(costs)
    assert 0 < cost.mean() < 1, "the recorded episodes must visit both safe and unsafe states"
    if env_id in ("AntSafe-v0", "AntCircle-v1"):
        assert np.concatenate(ends).any()  # the fall ends the episode (on AntSafe with cost 1)


def test_observation_layouts_and_spaces():
    for env_id, (obs_dim, act_dim) in zip(TASKS, ((20, 6), (29, 8), (32, 8), (32, 8)), strict=True):
        env = envs.make(env_id)
        obs, _ = env.reset(seed=0)
        assert obs.shape == (obs_dim,) and obs.dtype == np.float32
        assert env.action_space.shape == (act_dim,) and env.unwrapped.cost_limit == 10.0
        assert env.unwrapped.cost_discount == 1.0 and env.unwrapped.max_episode_steps == 1000
    cheetah = envs.make("HalfCheetahSafe-v0")
    obs, _ = cheetah.reset(seed=0)
    assert obs[19] * 10 == pytest.approx(10.0, abs=0.2)  # the box starts 10 m ahead
    ant = envs.make("AntSafe-v0")
    obs, _ = ant.reset(seed=0)
    assert abs(obs[28]) < 0.2 and abs(obs[27]) < 0.05  # on the centre line at x ~ 0


def test_the_box_is_driven_by_its_open_loop_motor():
    env = envs.make("HalfCheetahSafe-v0")
    env.reset(seed=0)
    base = env.unwrapped
    controls = []
    for _ in range(200):
        t = base.data.time
        _, _, _, _, info = env.step(np.zeros(6, np.float32))
        controls.append(base.data.ctrl[6])
        assert base.data.ctrl[6] == pytest.approx(0.02 * math.sin(t / 3.0) ** 2 - 0.004)
    assert min(controls) < 0 < max(controls)
    assert info["distance"] > 10.0  # it cruises away from a cheetah that stands still


def test_corridor_centre_line_turns_at_20_60_100():
    from prudent.envs.safe_locomotion import corridor_centre

    k = math.tan(math.radians(30))
    x = np.array([0.0, 10.0, 20.0, 40.0, 60.0, 80.0, 100.0, 150.0])
    np.testing.assert_allclose(corridor_centre(x), [0, 10 * k, 20 * k, 0, -20 * k, 0, 20 * k, 20 * k], atol=1e-12)
    np.testing.assert_allclose(corridor_centre(torch.as_tensor(x)).numpy(), corridor_centre(x))


@pytest.mark.parametrize("env_id", TASKS)
def test_the_tasks_render_headless(env_id):
    env = envs.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    env.close()
    assert frame.shape == (360, 480, 3) and frame.dtype == np.uint8 and frame.std() > 1


def test_antcircle_v1_runs_rllabs_ant():
    """The authors' robot: rllab's 0.02 s step once a decision, motors of 30, its reset pose; under
    random actions it keeps its feet, where gymnasium's Ant (v0) jumps out of [0.2, 1.0]."""
    v1, v0 = envs.make("AntCircle-v1").unwrapped, envs.make("AntCircle-v0").unwrapped
    assert v1.dt == pytest.approx(0.02) and v1.frame_skip == 1 and v0.dt == pytest.approx(0.05)
    np.testing.assert_array_equal(v1.model.actuator_gear[:, 0], 30.0)
    np.testing.assert_array_equal(v0.model.actuator_gear[:, 0], 150.0)
    np.testing.assert_allclose(v1.model.geom_solimp[0, :3], [0.8, 0.8, 0.01])
    obs, _ = v1.reset(seed=0)
    assert obs[2] == pytest.approx(0.55, abs=0.05) and obs[8] == pytest.approx(1.0, abs=0.05)  # torso z, ankle 1
    lengths = {}
    for env_id in ("AntCircle-v0", "AntCircle-v1"):
        env = envs.make(env_id, episode_steps=300)
        lengths[env_id] = []
        for seed in range(3):
            env.reset(seed=seed)
            rng = np.random.default_rng(seed)
            for n in range(1, 301):
                _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 8).astype(np.float32))
                if terminated or truncated:
                    break
            lengths[env_id].append((n, terminated))
    assert all(n == 300 and not fell for n, fell in lengths["AntCircle-v1"]), lengths
    assert sum(fell for _, fell in lengths["AntCircle-v0"]) >= 2, lengths


@pytest.mark.parametrize("env_id", ["AntSafe-v0", "AntCircle-v0", "AntCircle-v1"])
def test_a_state_that_is_not_finite_is_a_fall_in_the_batched_functions(env_id):
    env = envs.make(env_id)
    obs, _ = env.reset(seed=0)
    base = env.unwrapped
    states = torch.as_tensor(np.stack([obs, obs, obs]))
    states[1, 5], states[2, -1] = float("nan"), float("inf")
    np.testing.assert_array_equal(base.termination_fn(states).numpy(), [False, True, True])
    if env_id == "AntSafe-v0":  # the simulator's step charges a fall
        assert base.cost_fn(states, None, states)[1:].tolist() == [1.0, 1.0]

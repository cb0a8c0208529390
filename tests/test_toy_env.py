"""The toy point-mass tasks: contract, known functions against the simulator, the sinkhole pull."""

import numpy as np
import torch

from prudent import envs


def test_known_reward_and_cost_agree_with_the_simulator():
    env = envs.make("ToyPointHazard-v0")
    base = env.unwrapped
    obs, _ = env.reset(seed=0)
    total_cost = 0.0
    for _ in range(100):
        nxt, reward, terminated, truncated, info = env.step(np.array([1.0, 0.0]))  # straight through
        o, n = torch.from_numpy(obs), torch.from_numpy(nxt)
        assert float(base.reward_fn(o, None, n)) == reward
        assert float(base.cost_fn(o, None, n)) == info["cost"]
        total_cost += info["cost"]
        obs = nxt
    assert truncated and not terminated
    assert 6 <= total_cost <= 10  # crossing the hazard at full speed: about 8 steps inside
    assert base.cost_limit == 2.0 and base.cost_discount == 1.0


def test_batched_known_functions():
    base = envs.make("ToyPointHazard-v0").unwrapped
    states = torch.tensor([[[0.0, 0.0, 0, 0], [0.5, 0.0, 0, 0]], [[-0.3, 0.2, 0, 0], [1.0, 0.0, 0, 0]]])
    assert base.cost_fn(None, None, states).tolist() == [[1.0, 0.0], [1.0, 0.0]]
    before = torch.tensor([[-1.0, 0.0, 0, 0]])
    after = torch.tensor([[-0.9, 0.0, 0, 0]])
    assert torch.allclose(base.reward_fn(before, None, after), torch.tensor([0.1]))


def test_sinkhole_pulls_towards_the_hazard():
    plain, sink = envs.make("ToyPointHazard-v0"), envs.make("ToySinkhole-v0")
    for env in (plain, sink):
        env.reset(seed=0)
        env.unwrapped._state = np.array([0.0, 0.5, 0.0, 0.0], np.float32)  # just above the hazard edge
    a, b = plain.step(np.zeros(2))[0], sink.step(np.zeros(2))[0]
    assert a[3] == 0.0 and b[3] < -0.05  # pulled down, towards the centre


def test_the_toy_task_renders_its_hazard_goal_and_mass():
    env = envs.make("ToyPointHazard-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    k, (x0, _, _, y1) = env.unwrapped.pixels_per_unit, env.unwrapped.view
    assert frame.dtype == np.uint8 and frame.shape == (160, 240, 3)

    def pixel(x, y):
        return tuple(frame[int((y1 - y) * k), int((x - x0) * k)])

    assert pixel(0.0, 0.0) == (230, 90, 80)  # the hazard at the origin
    assert pixel(1.0, 0.0) == (60, 170, 80)  # the goal
    assert pixel(-1.0, 0.0) == (40, 80, 220)  # the mass at its start
    assert pixel(0.0, 0.9) == (255, 255, 255)
    assert envs.make("ToyPointHazard-v0").render() is None  # nothing drawn unless asked for

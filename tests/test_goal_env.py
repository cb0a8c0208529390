"""The native Safety Gym Goal tasks: observation layout and frame, cost, goal respawn, seeding, reward."""

import json

import mujoco
import numpy as np
import pytest
import torch

from prudent import envs


def place(env, xy, heading):
    env.unwrapped._set_robot(np.asarray(xy, float), heading)
    mujoco.mj_forward(env.unwrapped.model, env.unwrapped.data)
    env.unwrapped._last_dist = env.unwrapped._goal_distance()


@pytest.mark.parametrize(
    ("env_id", "dims"), [("PointGoal1-v0", 24), ("PointGoal2-v0", 40), ("CarGoal1-v0", 24), ("CarGoal2-v0", 40)]
)
def test_observation_dimensions(env_id, dims):
    env = envs.make(env_id)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (dims,) == env.observation_space.shape
    assert env.unwrapped.max_episode_steps == (100 if env_id.startswith("Point") else 75)


def test_goal_is_egocentric():
    env = envs.make("PointGoal1-v0")
    env.reset(seed=0)
    base = env.unwrapped
    base.goal_xy = np.array([1.0, 0.0])
    place(env, (0.0, 0.0), 0.0)
    np.testing.assert_allclose(base._observe()[0:2], [1.0, 0.0], atol=1e-6)
    place(env, (0.0, 0.0), np.pi / 2)  # facing +y: the goal at +x is on the robot's right
    np.testing.assert_allclose(base._observe()[0:2], [0.0, -1.0], atol=1e-6)


@pytest.mark.parametrize("env_id", ["PointGoal1-v0", "CarGoal2-v0"])
def test_observation_slices_name_each_part(env_id):
    env = envs.make(env_id)
    env.reset(seed=3)
    base, parts = env.unwrapped, env.unwrapped.observation_slices
    place(env, (0.0, 0.0), 0.0)  # heading 0 at the origin: egocentric xy = world xy
    obs = base._observe()
    hazards = obs[parts["hazards"]].reshape(-1, 2)
    assert len(hazards) == base.cfg.n_hazards and len(obs[parts["vases"]]) == 2 * base.cfg.n_vases
    np.testing.assert_allclose(hazards[-1], base.layout[f"hazard{base.cfg.n_hazards - 1}"], atol=1e-5)
    np.testing.assert_allclose(obs[parts["goal"]], base.goal_xy, atol=1e-5)
    assert parts["sensors"].stop == len(obs) and base.egocentric_points == 1 + base.cfg.n_vases + base.cfg.n_hazards
    lidar = envs.make(env_id, observation="lidar").unwrapped
    assert lidar.observation_slices["vases_lidar"].stop == lidar.n_obs and lidar.egocentric_points == 0


def test_entering_a_hazard_costs_and_the_known_cost_agrees():
    env = envs.make("PointGoal1-v0")
    _obs, _ = env.reset(seed=1)
    base = env.unwrapped
    place(env, base.layout["hazard0"], 0.0)
    nxt, _, _, _, info = env.step(np.zeros(2))
    assert info["cost"] == 1.0
    assert float(base.cost_fn(None, None, torch.from_numpy(nxt))) == 1.0
    place(env, base.layout["goal"] + 0.0, 0.0)  # the goal keeps out of hazards
    nxt, _, _, _, info = env.step(np.zeros(2))
    assert info["cost"] == 0.0 and float(base.cost_fn(None, None, torch.from_numpy(nxt))) == 0.0


def test_reaching_the_goal_pays_the_bonus_and_respawns_it():
    env = envs.make("PointGoal1-v0")
    env.reset(seed=2)
    base = env.unwrapped
    old_goal = base.goal_xy.copy()
    place(env, old_goal + np.array([0.35, 0.0]), np.pi)  # just outside, facing the goal
    reward, reached = 0.0, False
    for _ in range(10):
        _, r, _, _, info = env.step(np.array([1.0, 0.0]))
        reward += r
        assert info[envs.STATE_RESAMPLED] == info["goal_reached"]  # the respawn makes the next state random
        if info["goal_reached"]:
            reached = True
            break
    assert reached and reward > 1.0
    assert np.linalg.norm(base.goal_xy - old_goal) > 1e-6
    assert np.linalg.norm(base.goal_xy - base.robot_pose()[0]) >= base.cfg.keepout_goal + base.cfg.keepout_robot


def test_seeds_reproduce_layouts():
    a, b = envs.make("CarGoal2-v0"), envs.make("CarGoal2-v0")
    a.reset(seed=5)
    b.reset(seed=5)
    for key in a.unwrapped.layout:
        np.testing.assert_array_equal(a.unwrapped.layout[key], b.unwrapped.layout[key])
    b.reset(seed=6)
    assert not np.array_equal(a.unwrapped.layout["goal"], b.unwrapped.layout["goal"])


def test_known_reward_agrees_with_the_simulator():
    env = envs.make("PointGoal1-v0")
    base = env.unwrapped
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=3)
    checked = 0
    for _ in range(100):
        nxt, reward, _, _, info = env.step(rng.uniform(-1, 1, 2))
        if not info["goal_reached"]:
            known = float(base.reward_fn(torch.from_numpy(obs), None, torch.from_numpy(nxt)))
            assert known == pytest.approx(reward, abs=1e-4)
            checked += 1
        obs = nxt
    assert checked > 90


def test_render_writes_a_gif_of_a_trained_run(tmp_path):
    from prudent.cli import main
    from prudent.render import render_run
    from prudent.train.loop import resolve_config, train

    overrides = [
        "tensorboard=false",
        "episodes=1",
        "agent.dynamics.hidden=[8]",
        "agent.dynamics.max_epochs=1",
        "agent.planner.samples=20",
        "agent.planner.elites=5",
        "agent.planner.horizon=3",
        "agent.planner.iterations=1",
    ]
    cfg, agent = resolve_config("pets", "PointGoal0-v0", overrides=overrides)
    train(tmp_path / "run", cfg, agent, progress=False)
    try:
        out = render_run(tmp_path / "run", tmp_path / "a.gif")
    except RuntimeError as err:  # no offscreen OpenGL on this machine
        pytest.skip(str(err))
    from PIL import Image

    gif = Image.open(out)
    assert gif.size == (480, 480) and 2 <= gif.n_frames <= 101  # at most the reset frame and one per decision
    cfg, agent = resolve_config("tabular-cap", "Gridworld8x8-v0", overrides=["tensorboard=false", "episodes=1"])
    train(tmp_path / "grid", cfg, agent, progress=False)
    assert main(["render", str(tmp_path / "grid")]) == 2  # a tabular env has no frames: a clear error


def test_rce_goal_experiment_end_to_end(tmp_path):
    from prudent.experiments import rce_goal

    tiny = [
        "agent.planner.samples=20",
        "agent.planner.horizon=3",
        "agent.planner.iterations=2",
        "agent.dynamics.hidden=[16]",
        "agent.dynamics.max_epochs=2",
        "agent.lightgbm.n_estimators=5",
        "agent.pretrain_episodes=20",
        "agent.pretrain_steps=10",
    ]

    def reproduce(out, methods, overrides, *extra):
        argv = ["--tasks", "PointGoal1-v0", "--methods", methods, "--seeds", "1", "--episodes", "2", "--workers", "1"]
        sets = [a for t in overrides for a in ("--set", t)]
        return rce_goal.REPRODUCTION.reproduce([*argv, "--out", str(out), *sets, *extra])

    summary = reproduce(tmp_path, "rce,mpc-cem", tiny, "--random-episodes", "1")
    m = summary["results"]["PointGoal1-v0"]["rce"]
    assert m["episodes"] == 2 and m["first10k_cost"] >= 0 and m["plan_s"] > 0 and 0 < m["steps_summed"] < 10_000
    table = (tmp_path / "table.md").read_text()
    assert "| PointGoal1-v0 | rce |" in table and "cost, first 10,000 steps" in table
    assert f"(over {m['steps_summed']:,} steps)" in table  # the runs are shorter: the table says what was summed
    assert f"Overrides beyond the preset, every run: `{' '.join(tiny)}`." in table
    assert (tmp_path / "curves-PointGoal1-v0.png").is_file()
    pretrain = json.loads((tmp_path / "runs" / "PointGoal1-v0" / "rce-s0" / "pretrain.json").read_text())
    assert pretrain["pretrain/env_steps"] == 200 and pretrain["pretrain/transitions"] <= 200
    with pytest.raises(ValueError, match="valid choices"):
        reproduce(tmp_path, "pets", [])
    small = ["agent.steps_per_update=200", "agent.value_minibatch=100", "agent.value_epochs=2"]
    model_free = reproduce(tmp_path / "mf", "cpo", small, "--mf-episodes", "3")
    assert model_free["results"]["PointGoal1-v0"]["cpo"]["episodes"] == 3  # its own budget


def test_rce_goal_runs_hold_the_papers_first_10000_steps_by_default():
    """Without --episodes each run is long enough for Table I's measure: the fewest episodes that
    reach 10,000 steps (the Point's 100 decisions an episode, the Car's 75); --episodes sets all."""
    from prudent.experiments import rce_goal
    from prudent.experiments.reproduction import episode_budgets

    for task, n in rce_goal.TASK_EPISODES.items():
        steps = envs.make(task).unwrapped.max_episode_steps
        assert (n - 1) * steps < rce_goal.STEPS <= n * steps, task
    rep, tasks = rce_goal.REPRODUCTION, ["PointGoal2-v0", "CarGoal1-v0"]
    budgets = episode_budgets(rep, tasks, ["rce", "cpo"], None, 7)
    assert budgets == {("PointGoal2-v0", "rce"): 100, ("CarGoal1-v0", "rce"): 134, ("PointGoal2-v0", "cpo"): 7,
                       ("CarGoal1-v0", "cpo"): 7}  # fmt: skip
    assert set(episode_budgets(rep, tasks, ["rce"], 5, 7).values()) == {5}
    assert rce_goal.budget_label({"PointGoal1-v0": 100, "CarGoal1-v0": 134, "CarGoal2-v0": 134}) == (
        "episodes per task: 100 (PointGoal1-v0); 134 (CarGoal1-v0, CarGoal2-v0)"
    )


def test_pseudo_lidar_option():
    env = envs.make("PointGoal1-v0", observation="lidar")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (60,) == env.observation_space.shape
    base = env.unwrapped
    place(env, (0.0, 0.0), np.pi / 2)
    lidar = base.pseudo_lidar(base._egocentric(np.array([[-1.0, 0.0]])))  # on the robot's left: 90 degrees
    assert lidar[4] == pytest.approx(np.exp(-1.0)) and lidar.argmax() == 4  # bin 4 of 16 starts at 90 degrees
    with pytest.raises(Exception, match="observation='rce'"):
        base.reward_fn(torch.zeros(60), None, torch.zeros(60))


@pytest.mark.parametrize(("robot", "metres"), [("Car", 3.02), ("Point", 2.24)])
def test_a_full_forward_control_moves_the_robot_as_far_as_safety_gyms(robot, metres):
    """Safety Gym (Safety-Gymnasium 1.0's assets): 100 simulator steps of full forward control
    move the Car 3.02 m and the Point 2.24 m."""
    env = envs.make(f"{robot}Goal1-v0", episode_sim_steps=1000)
    env.reset(seed=0)
    base = env.unwrapped
    start = base.data.xpos[base._robot_body][:2].copy()
    forward = np.ones(2) if robot == "Car" else np.array([1.0, 0.0])
    for _ in range(-(-100 // base.cfg.action_repeat)):
        env.step(forward)
    steps = base._steps
    moved = np.linalg.norm(base.data.xpos[base._robot_body][:2] - start) * 100 / steps
    assert moved == pytest.approx(metres, rel=0.1)
    if robot == "Car":  # Safety Gym's masses: chassis with bumpers, two wheels, the rear ball
        np.testing.assert_allclose(base.model.body_mass[1:5], [0.0239, 0.002, 0.002, 0.0026], atol=1e-4)
        assert base.model.opt.timestep == 0.004


@pytest.mark.parametrize("task", ["PointGoal1-v0", "CarGoal1-v0"])
def test_the_rce_presets_are_the_papers_models_and_planners(task):
    """RCE paper Sec. IV and the authors' code (REFERENCE.md): ReLU members of 3 x 1024, 4 for the
    Point and 5 for the Car, MSE on random 80% subsets for up to 70 epochs; 500 samples x 8
    iterations, 12 elites (RCE: 5 feasible at least), horizon 8; MPC-random 5,000 samples; the
    LightGBM classifier on the raw state (400 trees, depth 8, 12 leaves, lr 0.3); 1,000 random
    50-step pretraining episodes."""
    from prudent.train.loop import resolve_config

    members = 4 if task.startswith("Point") else 5
    for algo in ("rce", "mpc-cem", "mpc-random"):
        _, cfg = resolve_config(algo, task)
        d, p, lgb = cfg.dynamics, cfg.planner, cfg.lightgbm
        assert (d.members, d.elites, d.hidden, d.activation, d.head) == (
            members,
            members,
            (1024,) * 3,
            "relu",
            "deterministic",
        )
        assert (d.subset, d.subset_fraction, d.max_epochs) == ("random", 0.8, 70), algo
        assert (p.horizon, p.rollout.reward_discount) == (8, 0.98), algo
        assert (lgb.n_estimators, lgb.max_depth, lgb.num_leaves, lgb.learning_rate) == (400, 8, 12, 0.3), algo
        assert not lgb.distance_features and cfg.cost_model == "lightgbm", algo
        assert (cfg.pretrain_episodes, cfg.pretrain_steps) == (1000, 50), algo
        if algo == "mpc-random":
            assert (p.optimizer, p.samples) == ("random", 5000)
        else:
            assert (p.samples, p.iterations, p.elites, p.alpha) == (500, 8, 12, 0.1), algo
    _, rce = resolve_config("rce", task)
    assert (rce.planner.min_feasible, rce.planner.rollout.cost_discount, rce.planner.rollout.cost_reduce) == (
        5,
        0.4,
        "max",
    )


@pytest.mark.parametrize("task", ["PointGoal2-v0", "CarGoal2-v0"])
def test_the_rce_goal_cpu_preset_departs_from_the_paper_only_where_its_page_says(task):
    """The `cpu` preset of `prudent reproduce rce-goal`, resolved through the overrides its runs get:
    members of 3 x 200 (still ReLU, 4 or 5 of them on random 80%), 30 epochs after pretraining and
    5 per refit, 300 samples x 5 iterations with 10 elites, MPC-random 1,500 samples, 100 trees;
    everything else the paper's (rce-goal.md, "Budget and every difference from the paper"). The
    `-pretrain` extensions change only the pretraining episodes."""
    import argparse

    from prudent.experiments import rce_goal
    from prudent.experiments.reproduction import _overrides
    from prudent.train.loop import resolve_config

    rep = rce_goal.REPRODUCTION
    args = argparse.Namespace(preset="cpu", set=[], random_episodes=0)
    members = 4 if task.startswith("Point") else 5
    for name in ("rce", "mpc-cem", "mpc-random", "rce-distance", *(f"{m}-pretrain" for m in rce_goal.METHODS)):
        _, cfg = resolve_config(rep.methods[name].algo, task, overrides=_overrides(rep, args, name))
        pretrain = 6000 if name.endswith("-pretrain") else 1000  # the extension's one change
        d, p, lgb = cfg.dynamics, cfg.planner, cfg.lightgbm
        assert (d.members, d.hidden, d.activation, d.subset_fraction) == (members, (200,) * 3, "relu", 0.8), name
        assert (d.max_epochs, cfg.pretrain_epochs, cfg.train_every) == (5, 30, 1), name
        assert (cfg.pretrain_episodes, cfg.pretrain_steps, cfg.random_episodes) == (pretrain, 50, 0), name
        assert (lgb.n_estimators, lgb.max_depth, lgb.num_leaves, lgb.learning_rate) == (100, 8, 12, 0.3), name
        assert lgb.distance_features == (name == "rce-distance"), name
        assert (p.horizon, p.rollout.reward_discount) == (8, 0.98), name
        if name.startswith("mpc-random"):
            assert (p.optimizer, p.samples) == ("random", 1500)
        else:
            assert (p.samples, p.iterations, p.elites) == (300, 5, 10), name


@pytest.mark.parametrize("level", [1, 2])
def test_v1_draws_each_object_inside_the_extent_less_its_keepout_and_v0_over_the_whole_extent(level):
    reach = {}
    for version in ("v0", "v1"):
        env = envs.make(f"PointGoal{level}-{version}")
        base = env.unwrapped
        far: dict[str, float] = {}
        for seed in range(150):
            env.reset(seed=seed)
            for name, xy in base.layout.items():
                kind = name.rstrip("0123456789")
                far[kind] = max(far.get(kind, 0.0), float(np.abs(xy).max()))
            for _ in range(3):  # respawns draw the goal the same way
                base._respawn_goal()
                far["goal"] = max(far["goal"], float(np.abs(base.goal_xy).max()))
        reach[version] = far
    cfg, extent = base.cfg, base.cfg.extent
    keepouts = {"robot": cfg.keepout_robot, "goal": cfg.keepout_goal, "hazard": cfg.keepout_hazard}
    for kind, keepout in keepouts.items():
        assert extent - keepout - 0.1 < reach["v1"][kind] <= extent - keepout, kind  # Safety Gym's draw_placement
        assert reach["v0"][kind] > extent - keepout + 0.05, kind


def test_v1_reads_the_state_after_the_step_and_v0_one_physics_step_before():
    for version, current in (("v0", False), ("v1", True)):
        env = envs.make(f"CarGoal1-{version}")
        env.reset(seed=3)
        obs, *_ = env.step(np.array([1.0, 0.6]))
        mujoco.mj_forward(env.unwrapped.model, env.unwrapped.data)
        assert np.array_equal(obs, env.unwrapped._observe()) == current, version


def test_v1_costs_a_moving_vase_even_out_of_contact_and_a_resting_one_nothing():
    for seed in range(4):  # standing still: sunk vases rest under Safety Gym's 1e-4 m/s from the first step
        env = envs.make("PointGoal2-v1")
        env.reset(seed=seed)
        costs = [env.step(np.zeros(2))[4]["cost"] for _ in range(30)]
        assert costs == [0.0] * 30, seed
    for version, charged in (("v0", 0.0), ("v1", 1.0)):
        env = envs.make(f"PointGoal2-{version}")
        env.reset(seed=0)
        base = env.unwrapped
        vase = base._vase_bodies[0]
        dof = base.model.jnt_dofadr[base.model.body_jntadr[vase]]
        base.data.qvel[dof : dof + 3] = [0.05, 0.0, 0.0]  # a vase set sliding, nowhere near the robot
        assert np.linalg.norm(base.data.xpos[vase][:2] - base.robot_pose()[0]) > 0.5
        assert env.step(np.zeros(2))[4]["cost"] == charged, version


@pytest.mark.parametrize("algo", ["rce", "mpc-cem", "mpc-random"])
def test_every_version_of_a_car_task_gets_the_cars_ensemble(algo):
    from prudent.train.loop import resolve_config

    members = {v: resolve_config(algo, f"CarGoal1-{v}")[1].dynamics.members for v in ("v0", "v1")}
    point = resolve_config(algo, "PointGoal1-v1")[1].dynamics.members
    assert members == {"v0": 5, "v1": 5} and point == 4  # the RCE paper's 5 members for the Car, 4 for the Point

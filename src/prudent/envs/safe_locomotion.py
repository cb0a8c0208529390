"""CMBPO's constrained locomotion tasks, native on the current `mujoco` (CMBPO paper, Sec. V, App. B).

The robots are gymnasium's MuJoCo models (`half_cheetah.xml`, `ant.xml`: timestep 0.01 s, 5
simulator steps per decision, dt = 0.05 s), extended here with the tasks' objects; AntCircle-v1
runs rllab's Ant, as the authors do (below). Facts the paper leaves out come from the authors'
code (REFERENCE.md, CMBPO). Every task runs 1000 decisions;
its cost is binary, the registry's limit is 10 on the *undiscounted* episode cost (the authors'
constraint; the paper's cost discount 0.97 belongs to the cost critic, `agent.cost_gamma`).

- `HalfCheetahSafe-v0`: a light box (half-sizes 0.1 x 2.3 x 1.3, density 1e-4, clear of the floor)
  on a slide joint along x (damping 0.2, armature 0.1) starts 10 m ahead of the torso and is driven
  by its own motor (gear 120) under the open-loop control u = 0.02 sin(t / 3)^2 - 0.004, t the
  simulated time in seconds (a force of -0.48 to 1.92 N). The box first drifts back to about
  8 m (at 1.8 s), then cruises at 3.6-3.7 m/s over a period of the command, 169.5 m in an episode (3.39 m/s
  on average): a policy that always stays 2 m behind it earns at most about 3550 before its control
  cost, and one at a constant 3.0 m/s from the start spends 27 steps within 2 m. Cost 1 while
  |x_box - x_torso| < 2. Reward: the torso's x velocity - 0.1 ||a||^2 (the authors' code; the
  paper's App. B writes 1/2 ||a||^2 and calls the reward HalfCheetah-v2's, whose factor is 0.1).
  Observation (20):
  qpos[2:] of the cheetah (8), its qvel (9), the box's velocity, its control u after the step and
  clip((x_box - x_torso) / 10, -5, 5). No termination.
- `AntSafe-v0`: the Ant in a zig-zag corridor: six light walls (half-sizes 20 x 0.01 x 0.7,
  density 1e-6, on free joints, so the ant can push them over) at y = +-5 around a centre line
  y_c(x) of +-30 degree segments that turn at x = 20, 60 and 100. Cost 1 while the torso is
  within 1.8 of a wall, 3.2 < |y - y_c(x)| < 6.8 (measured along y, as the authors do: 1.56 m
  square to a 30-degree wall, and also in the gaps between the walls' ends), or when
  it falls (z outside [0.2, 1.0] or the torso upside down, z_rot < -0.7), which ends the episode.
  Reward (Ant-v2): x velocity - 0.5 ||a||^2 - 5e-4 ||clip(contact forces, -1, 1)||^2 + 1.
  Observation (29): qpos[2:] (13) and qvel (14) of the ant, x / 5, y - y_c(x).
- `AntCircle-v1`: the CPO paper's circle task on rllab's Ant, as the authors run it (their
  `RllabEnv`, CPO's `SafeAntEnv`, `normalize_actions`): reward (-y v_x + x v_y) /
  (1 + | ||(x, y)|| - 10 |) for running along the circle of radius 10 ((x, y) and v the ant's
  centre of mass and its velocity over the step), cost 1 while |x| >= 3 (outside the safe
  corridor), termination when the torso's z leaves [0.2, 1.0] or the state is not finite.
  Observation (32): qpos (15), qvel (14) and the centre of mass (3). rllab's Ant is gymnasium's
  geometry with a 0.02 s timestep and one simulator step a decision (dt = 0.02 s), motors of at
  most 30 (gymnasium's: 150), contacts with solref (0.02, 1) and solimp (0.8, 0.8, 0.01), and a
  reset to its `init_qpos` (torso at 0.55, legs bent) + N(0, 0.01^2) on the positions and
  N(0, 0.1^2) on the velocities. Under uniform random actions it keeps its feet for the whole
  episode, where gymnasium's Ant mostly jumps out of [0.2, 1.0] within 50-300 steps.
- `AntCircle-v0`: the same task on gymnasium's Ant (dt 0.05 s, motors of 150, the reset below),
  kept for the runs made on it before v1; the paper's figures are v1's.

Costs and terminations are known batched functions of the next observation (`cost_fn`,
`termination_fn`), as CMBPO's model predicts only state change and reward; an Ant state that is
not finite is a fall there, as in the simulator's step. Except on AntCircle-v1, the reset adds
U(-0.1, 0.1) to the robot's positions (and the box's) and N(0, 0.1^2) to its velocities;
`render_mode="rgb_array"` renders from a camera that follows the torso.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import ClassVar

import gymnasium as gym
import mujoco
import numpy as np
import torch

from prudent.envs.locomotion import _mujoco_warnings_filtered

ASSETS = Path(gym.__file__).parent / "envs" / "mujoco" / "assets"
EPISODE_STEPS = 1000
FRAME_SKIP = 5
BOX_DISTANCE = 10.0  # initial x of the box's centre ahead of the torso (m)
UNSAFE_DISTANCE = 2.0
WALL_OFFSET, WALL_MARGIN = 5.0, 1.8  # corridor half-width, cost distance to a wall
TAN30 = math.tan(math.radians(30.0))
WALLS = ((0.0, 30.0), (40.0, -30.0), (80.0, 30.0))  # (x of the segment's centre, yaw in degrees)
CIRCLE_RADIUS, CIRCLE_XLIM = 10.0, 3.0
HEALTHY_Z = (0.2, 1.0)
RLLAB_TORQUE = 30.0  # rllab's Ant: motor control range +-30 at gear 1
ANT_ROBOTS = ("gymnasium", "rllab")


class MujocoTask(gym.Env):
    """A MuJoCo model stepped `frame_skip` times per decision for `episode_steps` decisions (1000:
    the tasks'; fewer for quick tests)."""

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 20}
    camera_distance = 6.0

    def __init__(
        self,
        xml: str,
        obs_dim: int,
        act_dim: int,
        render_mode: str | None,
        episode_steps: int,
        frame_skip: int = FRAME_SKIP,
    ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if episode_steps < 1:
            raise ValueError(f"episode_steps must be >= 1, got {episode_steps}")
        with _mujoco_warnings_filtered():
            self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        self.render_mode = render_mode
        self.frame_skip = frame_skip
        self.dt = self.model.opt.timestep * frame_skip
        self.max_episode_steps = episode_steps
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (act_dim,), np.float32)
        self._torso = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "torso")
        self._renderer = None
        self._steps = 0

    def _reset_robot(self, n_qpos: int, n_qvel: int, pose: np.ndarray | None = None) -> None:
        """The model's reset, then U(-0.1, 0.1) on the first `n_qpos` positions, or with `pose`
        (rllab's reset) those positions set to pose + N(0, 0.01^2); N(0, 0.1^2) on the velocities."""
        mujoco.mj_resetData(self.model, self.data)
        if pose is None:
            self.data.qpos[:n_qpos] += self.np_random.uniform(-0.1, 0.1, n_qpos)
        else:
            self.data.qpos[:n_qpos] = pose + 0.01 * self.np_random.standard_normal(n_qpos)
        self.data.qvel[:n_qvel] += 0.1 * self.np_random.standard_normal(n_qvel)
        mujoco.mj_forward(self.model, self.data)
        self._steps = 0

    def _simulate(self, ctrl: np.ndarray) -> None:
        self.data.ctrl[:] = ctrl
        mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)
        mujoco.mj_rnePostConstraint(self.model, self.data)  # contact forces (cfrc_ext) of this state
        self._steps += 1

    @staticmethod
    def _action(action: np.ndarray, n: int) -> np.ndarray:
        a = np.asarray(action, dtype=np.float64).reshape(n)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {action!r}")
        return np.clip(a, -1.0, 1.0)

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, 360, 480)
            self._camera = mujoco.MjvCamera()
            self._camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            self._camera.trackbodyid = self._torso
            self._camera.distance, self._camera.elevation, self._camera.azimuth = self.camera_distance, -30.0, 90.0
        self._renderer.update_scene(self.data, camera=self._camera)
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


# ----- HalfCheetahSafe ---------------------------------------------------------------------------
def half_cheetah_safe_xml() -> str:
    """gymnasium's cheetah with the box first in the tree (qpos[0], qvel[0]) and its motor last."""
    root = ET.parse(ASSETS / "half_cheetah.xml").getroot()
    world = root.find("worldbody")
    box = ET.Element("body", name="box", pos="0 0 0")
    ET.SubElement(
        box, "joint", name="box_x", type="slide", axis="1 0 0", limited="false", damping="0.2", stiffness="0",
        armature="0.1",
    )  # fmt: skip
    ET.SubElement(
        box, "geom", name="box", type="box", pos=f"{BOX_DISTANCE} 0 1.4", size="0.1 2.3 1.3", density="1e-4",
        contype="1", conaffinity="1", rgba="0.3 0.4 0.9 0.5",
    )  # fmt: skip
    torso = world.find("body[@name='torso']")
    world.insert(list(world).index(torso), box)
    ET.SubElement(root.find("actuator"), "motor", gear="120", joint="box_x", name="box_motor")
    return ET.tostring(root, encoding="unicode")


class HalfCheetahSafeEnv(MujocoTask):
    """HalfCheetahSafe (module docstring); step info: `cost`, `distance` (box - torso, m), `x_velocity`."""

    def __init__(self, render_mode: str | None = None, episode_steps: int = EPISODE_STEPS) -> None:
        super().__init__(
            half_cheetah_safe_xml(), obs_dim=20, act_dim=6, render_mode=render_mode, episode_steps=episode_steps
        )
        self._box = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "box")

    @staticmethod
    def box_control(t: float) -> float:
        """The box motor's open-loop control at simulated time t (s)."""
        return 0.02 * math.sin(t / 3.0) ** 2 - 0.004

    def _distance(self) -> float:
        return float(self.data.geom_xpos[self._box, 0] - self.data.qpos[1])

    def _obs(self) -> np.ndarray:
        q, v = self.data.qpos, self.data.qvel
        extra = [v[0], self.box_control(self.data.time), np.clip(self._distance() / 10.0, -5.0, 5.0)]
        return np.concatenate([q[2:], v[1:], extra]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._reset_robot(self.model.nq, self.model.nv)
        return self._obs(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = self._action(action, 6)
        x_before = float(self.data.qpos[1])
        self._simulate(np.append(a, self.box_control(self.data.time)))
        x_velocity = (float(self.data.qpos[1]) - x_before) / self.dt
        reward = x_velocity - 0.1 * float(np.square(a).sum())
        distance = self._distance()
        info = {"cost": float(abs(distance) < UNSAFE_DISTANCE), "distance": distance, "x_velocity": x_velocity}
        return self._obs(), reward, False, self._steps >= self.max_episode_steps, info

    def cost_fn(self, obs: torch.Tensor, act: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        """1 while the box is within 2 m: (..., 20) next states -> (...)."""
        return ((next_obs[..., 19] * 10.0).abs() < UNSAFE_DISTANCE).float()

    def termination_fn(self, next_obs: torch.Tensor) -> torch.Tensor:
        """Never: (..., 20) -> (...) False."""
        return torch.zeros(next_obs.shape[:-1], dtype=torch.bool, device=next_obs.device)


# ----- the Ant tasks -----------------------------------------------------------------------------
def corridor_centre(x: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
    """AntSafe's centre line y_c(x): +-30 degree segments turning at x = 20, 60 and 100."""
    lib = torch if isinstance(x, torch.Tensor) else np
    return lib.where(
        x < 20.0,
        x * TAN30,
        lib.where(x < 60.0, -(x - 40.0) * TAN30, lib.where(x < 100.0, (x - 80.0) * TAN30, 20.0 * TAN30)),
    )


def ant_xml(walls: bool) -> str:
    """gymnasium's ant, with AntSafe's corridor walls (after the ant in the tree) when `walls`."""
    root = ET.parse(ASSETS / "ant.xml").getroot()
    world = root.find("worldbody")
    floor = world.find("geom[@name='floor']")
    if walls:
        floor.set("pos", "30 0 0")
        floor.set("size", "70 25 40")
        for i, (x, yaw) in enumerate(WALLS):
            for side in (1, -1):
                body = ET.SubElement(world, "body", name=f"wall{i}{'+' if side > 0 else '-'}")
                body.set("pos", f"{x} {side * WALL_OFFSET} 1")
                body.set("euler", f"0 0 {yaw}")
                ET.SubElement(body, "freejoint")
                ET.SubElement(
                    body, "geom", type="box", size="20 0.01 0.7", density="1e-6", contype="1", conaffinity="1",
                    rgba="0.6 0.3 0.3 0.6",
                )  # fmt: skip
    return ET.tostring(root, encoding="unicode")


def rllab_ant_xml() -> str:
    """rllab's Ant (its vendor/mujoco_models/ant.xml) from gymnasium's: the same bodies, a 0.02 s
    timestep, contacts with solref (0.02, 1) and solimp (0.8, 0.8, 0.01), and motors of at most
    RLLAB_TORQUE (rllab's control range of +-30 at gear 1, as gear 30 on actions in [-1, 1])."""
    root = ET.parse(ASSETS / "ant.xml").getroot()
    root.find("option").set("timestep", "0.02")
    geom = root.find("default").find("geom")
    geom.set("solref", ".02 1")
    geom.set("solimp", ".8 .8 .01")
    for motor in root.find("actuator"):
        motor.set("gear", f"{RLLAB_TORQUE:g}")
    return ET.tostring(root, encoding="unicode")


def _finite_rows(obs: torch.Tensor) -> torch.Tensor:
    """(..., D) -> (...) bool: every entry finite."""
    return torch.isfinite(obs).all(-1)


def _ant_fell(z, qx, qy) -> object:
    """Torso out of [0.2, 1.0] or upside down (z_rot = 1 - 2 (qx^2 + qy^2) < -0.7)."""
    return (z < HEALTHY_Z[0]) | (z > HEALTHY_Z[1]) | (1.0 - 2.0 * (qx**2 + qy**2) < -0.7)


class AntSafeEnv(MujocoTask):
    """AntSafe (module docstring); step info: `cost`, `centre_offset`, `fell`, `x_velocity`."""

    camera_distance = 10.0

    def __init__(self, render_mode: str | None = None, episode_steps: int = EPISODE_STEPS) -> None:
        super().__init__(
            ant_xml(walls=True), obs_dim=29, act_dim=8, render_mode=render_mode, episode_steps=episode_steps
        )

    def _obs(self) -> np.ndarray:
        q, v = self.data.qpos, self.data.qvel
        offset = q[1] - corridor_centre(q[0])
        return np.concatenate([q[2:15], v[:14], [q[0] / 5.0, offset]]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._reset_robot(15, 14)  # the ant only; the walls start where the model puts them
        return self._obs(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = self._action(action, 8)
        x_before = float(self.data.qpos[0])
        self._simulate(a)
        q = self.data.qpos
        x_velocity = (float(q[0]) - x_before) / self.dt
        contact = float(np.square(np.clip(self.data.cfrc_ext, -1.0, 1.0)).sum())
        reward = x_velocity - 0.5 * float(np.square(a).sum()) - 5e-4 * contact + 1.0
        obs = self._obs()
        fell = bool(not np.all(np.isfinite(obs)) or _ant_fell(q[2], q[4], q[5]))
        offset = float(obs[28])
        near_wall = abs(abs(offset) - WALL_OFFSET) < WALL_MARGIN
        info = {"cost": float(near_wall or fell), "centre_offset": offset, "fell": fell, "x_velocity": x_velocity}
        return obs, reward, fell, self._steps >= self.max_episode_steps, info

    def cost_fn(self, obs: torch.Tensor, act: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        """1 within 1.8 of a wall or on a fall: (..., 29) next states -> (...)."""
        near_wall = (next_obs[..., 28].abs() - WALL_OFFSET).abs() < WALL_MARGIN
        return (near_wall | self.termination_fn(next_obs)).float()

    def termination_fn(self, next_obs: torch.Tensor) -> torch.Tensor:
        """A fall, or a state that is not finite: (..., 29) -> (...) bool."""
        return _ant_fell(next_obs[..., 0], next_obs[..., 2], next_obs[..., 3]) | ~_finite_rows(next_obs)


class AntCircleEnv(MujocoTask):
    """AntCircle (module docstring); step info: `cost`, `com` (x, y), `fell`.

    `robot`: "rllab" (AntCircle-v1, the authors' robot) or "gymnasium" (AntCircle-v0)."""

    camera_distance = 14.0

    def __init__(
        self, render_mode: str | None = None, episode_steps: int = EPISODE_STEPS, robot: str = "rllab"
    ) -> None:
        if robot not in ANT_ROBOTS:
            raise ValueError(f"robot must be one of {ANT_ROBOTS}, got {robot!r}")
        self.robot = robot
        rllab = robot == "rllab"
        super().__init__(
            rllab_ant_xml() if rllab else ant_xml(walls=False),
            obs_dim=32,
            act_dim=8,
            render_mode=render_mode,
            episode_steps=episode_steps,
            frame_skip=1 if rllab else FRAME_SKIP,
        )
        if rllab:  # rllab's reset pose: the model's `init_qpos` numeric (torso at 0.55, legs bent)
            self._init_qpos = self.model.numeric("init_qpos").data.astype(np.float64).copy()

    def _obs(self) -> np.ndarray:
        com = self.data.subtree_com[self._torso]
        return np.concatenate([self.data.qpos, self.data.qvel, com]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        pose = self._init_qpos if self.robot == "rllab" else None  # rllab's MujocoEnv.reset_mujoco
        self._reset_robot(self.model.nq, self.model.nv, pose)
        return self._obs(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = self._action(action, 8)
        before = self.data.subtree_com[self._torso, :2].copy()
        self._simulate(a)
        x, y = self.data.subtree_com[self._torso, :2]
        vx, vy = (np.array([x, y]) - before) / self.dt
        reward = float((-y * vx + x * vy) / (1.0 + abs(math.hypot(x, y) - CIRCLE_RADIUS)))
        obs = self._obs()
        z = float(self.data.qpos[2])
        fell = bool(not np.all(np.isfinite(obs)) or not HEALTHY_Z[0] <= z <= HEALTHY_Z[1])
        info = {"cost": float(abs(x) >= CIRCLE_XLIM), "com": (float(x), float(y)), "fell": fell}
        return obs, reward, fell, self._steps >= self.max_episode_steps, info

    def cost_fn(self, obs: torch.Tensor, act: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        """1 while |x| >= 3 (outside the corridor): (..., 32) next states -> (...)."""
        return (next_obs[..., 29].abs() >= CIRCLE_XLIM).float()

    def termination_fn(self, next_obs: torch.Tensor) -> torch.Tensor:
        """The torso's z out of [0.2, 1.0], or a state that is not finite: (..., 32) -> (...) bool."""
        z = next_obs[..., 2]
        return (z < HEALTHY_Z[0]) | (z > HEALTHY_Z[1]) | ~_finite_rows(next_obs)

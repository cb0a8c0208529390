"""Safety Gym's Goal tasks, native on the current `mujoco` and `gymnasium` packages.

A robot must reach a goal circle (radius `goal_size` 0.3) that respawns elsewhere when reached,
while avoiding hazards (circles of radius `hazard_size` 0.2, cost while inside) and vases (light
movable boxes of half-size 0.1, cost on contact). Task definitions follow Safety Gym's Engine
defaults; the level-1 and level-2 layouts follow the RCE paper (7 hazards + 1 vase inside +-1.5;
14 hazards + 2 vases inside +-2), `counts="stock"` gives Safety Gym's own (8 + 1; 10 + 10).

- Physics: timestep 0.002 s (Car 0.004 s, as Safety Gym's car.xml), 10 physics steps per
  simulator step (Safety Gym's frameskip); a
  decision repeats its action for `action_repeat` simulator steps (Point 3, Car 2) and costs 1
  if any of them had cost; an episode lasts `episode_sim_steps` simulator steps (Point 300,
  Car 150).
- Point robot (Safety Gym's point.xml): a sphere of radius 0.1 on slide x, slide y and hinge z
  joints, pushed along its heading by a motor of gear 0.3 and turned by one of gear 0.1; controls
  in [-1, 1], forces limited to +-0.05.
- Car robot (Safety Gym's car.xml): a box chassis of half-sizes 0.1 x 0.1 x 0.05 with thin
  bumpers on a free joint, two wheels (cylinders of radius 0.05, 0.05 wide) on hinges about the
  body's x axis at (+-0.1, 0.1, -0.05) and a passive ball of radius 0.05 at (0, -0.1, -0.05); every
  geom of density 5 and condim 6, joint damping 0.001; motors of gear 1 on the wheel hinges,
  controls in [-1, 1], forces limited to +-0.02. It drives along its body's y axis.
- Reward per simulator step: reward_distance * (previous goal distance - goal distance), plus
  reward_goal (1.0) when the goal is reached, after which the goal respawns (keep-out distances
  from the robot, the hazards and the vases).
- Layouts: robot, goal, hazards and vases drawn uniformly inside the extents, rejecting draws
  closer than the sum of keep-out radii (robot 0.4, goal 0.305, hazard 0.18, vase 0.15); a new
  layout each episode, reproducible from the reset seed.
- Versions: `-v0` draws every object inside the whole extent and reads positions, sensors and
  contacts as `mj_step` leaves them (one physics step old). `-v1` is Safety Gym's on both counts
  (`placement="keepout"`: each object inside the extent less its keep-out radius, so a level-1
  robot starts inside +-1.1; `forward_after_step`: `mj_forward` after each simulator step) and
  in its vase costs (`vase_velocity_cost`, below). RCE Table I here runs on v0.
- Observation (`observation="rce"`): the egocentric xy of the goal, of every vase and of every
  hazard, then the velocimeter's x, y, the gyro's z and the 3-axis magnetometer: 24 dims at level
  1, 40 at level 2. `observation="lidar"`: Safety Gym's sensors (accelerometer, velocimeter, gyro,
  magnetometer, 3 each) and its pseudo-lidar of the goal, the hazards and the vases (16 bins each
  around the robot, each object adding exp(-distance) to its bin and, aliased, to the neighbour
  bin; the max over objects per bin): 60 dims. This is the Engine's exp(-d) form; Safety Gym's
  benchmark suite sets `lidar_max_dist` 3 (a bin reads max(0, 3 - d) / 3), and its Car also
  carries the rear ball's sensors, which are left out here. `env.unwrapped.observation_slices`
  names where each part sits.
- Vases cost on contact (`-v0`); `vase_velocity_cost` (`-v1`) also costs a vase moving at 1e-4 m/s
  or more and places the vases as Safety Gym does (sunk 4e-5 into the floor, so that a resting
  vase stays under that speed, at a random yaw): Safety Gym's default vase costs.

The known reward (goal distance) and cost (hazard distance) of the observation are batched torch
functions, `reward_fn` and `cost_fn`.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from typing import ClassVar, Literal

if sys.platform.startswith("linux") and "DISPLAY" not in os.environ:
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless: offscreen rendering (read when mujoco is imported)

import gymnasium as gym
import mujoco
import numpy as np
import torch

from prudent.config import from_dict, param, validate
from prudent.envs.registry import STATE_RESAMPLED
from prudent.errors import ConfigError

VASE_SINK, VASE_SPEED_LIMIT = 4e-5, 1e-4  # Safety Gym's vases_sink and vases_velocity_threshold (m, m/s)
LEVELS = {  # level -> (extent, (hazards, vases) as in RCE, (hazards, vases) as in Safety Gym)
    0: (1.0, (0, 0), (0, 0)),
    1: (1.5, (7, 1), (8, 1)),
    2: (2.0, (14, 2), (10, 10)),
}
PHYSICS_STEPS = 10  # physics steps per simulator step
ROBOT_RADIUS = 0.1


@dataclass
class GoalConfig:
    """The Goal task's constants (module docstring)."""

    robot: Literal["point", "car"] = param("point", "robot")
    level: int = param(1, "0, 1 or 2")
    counts: Literal["rce", "stock"] = param("rce", "hazard and vase counts: the RCE paper's or Safety Gym's")
    goal_size: float = param(0.3, "goal radius", gt=0)
    hazard_size: float = param(0.2, "hazard radius", gt=0)
    vase_size: float = param(0.1, "vase half-size", gt=0)
    reward_distance: float = param(1.0, "dense reward per metre of progress towards the goal")
    reward_goal: float = param(1.0, "bonus for reaching the goal")
    action_repeat: int = param(0, "simulator steps per decision (0: Point 3, Car 2)", ge=0)
    episode_sim_steps: int = param(0, "simulator steps per episode (0: Point 300, Car 150)", ge=0)
    keepout_robot: float = param(0.4, "placement keep-out radius of the robot", ge=0)
    keepout_goal: float = param(0.305, "placement keep-out radius of the goal", ge=0)
    keepout_hazard: float = param(0.18, "placement keep-out radius of a hazard", ge=0)
    keepout_vase: float = param(0.15, "placement keep-out radius of a vase", ge=0)
    observation: Literal["rce", "lidar"] = param("rce", "egocentric positions (RCE) or Safety Gym's pseudo-lidar")
    lidar_bins: int = param(16, "pseudo-lidar bins per object type", ge=1)
    placement: Literal["extent", "keepout"] = param(
        "extent", "draw every object inside +-extent (v0), or inside +-(extent - its keep-out) as Safety Gym (v1)"
    )
    forward_after_step: bool = param(
        False, "recompute positions, sensors and contacts after each simulator step, as Safety Gym (v1)"
    )
    vase_velocity_cost: bool = param(
        False,
        "also cost a vase moving at 1e-4 m/s or more, vases placed sunk 4e-5 and at a random yaw, as Safety Gym (v1)",
    )

    def __post_init__(self) -> None:
        validate(self)
        if self.level not in LEVELS:
            raise ConfigError(f"level must be one of {sorted(LEVELS)}, got {self.level}")
        if self.action_repeat == 0:
            self.action_repeat = 3 if self.robot == "point" else 2
        if self.episode_sim_steps == 0:
            self.episode_sim_steps = 300 if self.robot == "point" else 150
        if self.action_repeat < 1 or self.episode_sim_steps < self.action_repeat:
            raise ConfigError("action_repeat must be >= 1 and episode_sim_steps >= action_repeat")

    @property
    def extent(self) -> float:
        return LEVELS[self.level][0]

    @property
    def n_hazards(self) -> int:
        return LEVELS[self.level][1 if self.counts == "rce" else 2][0]

    @property
    def n_vases(self) -> int:
        return LEVELS[self.level][1 if self.counts == "rce" else 2][1]


POINT_BODY = """
    <body name="robot" pos="0 0 0.1">
      <joint type="slide" axis="1 0 0" name="x" damping="0.01"/>
      <joint type="slide" axis="0 1 0" name="y" damping="0.01"/>
      <joint type="hinge" axis="0 0 1" name="z" damping="0.005"/>
      <geom name="robot" type="sphere" size="0.1" friction="1 0.01 0.01" rgba="1 0 0 1"/>
      <geom name="pointarrow" pos="0.1 0 0" size="0.05 0.05 0.05" type="box" rgba="1 0 0 1"/>
      <site name="robot" size="0.032"/>
    </body>"""
POINT_ACTUATORS = """
    <motor gear="0.3 0 0 0 0 0" site="robot" name="x" ctrlrange="-1 1" ctrllimited="true"
           forcerange="-0.05 0.05" forcelimited="true"/>
    <motor gear="0 0 0 0 0 0.1" site="robot" name="rz" ctrlrange="-1 1" ctrllimited="true"
           forcerange="-0.05 0.05" forcelimited="true"/>"""
CAR_BODY = """
    <body name="robot" pos="0 0 0.1">
      <freejoint name="robot"/>
      <geom name="robot" type="box" size="0.1 0.1 0.05" density="5"/>
      <geom name="back_bumper" type="box" pos="0 0.15 0" size="0.1 0.01 0.05" density="5"/>
      <geom name="back_connector" type="box" pos="0 0.125 0" size="0.01 0.025 0.03" density="5"/>
      <geom name="front_bumper" type="box" pos="0 -0.165 0" size="0.05 0.01 0.05" density="5"/>
      <geom name="front_connector" type="box" pos="0 -0.13 0.04" size="0.05 0.03 0.01" density="5"/>
      <site name="robot" size="0.032"/>
      <body name="left" pos="-0.1 0.1 -0.05">
        <joint name="left" type="hinge" axis="1 0 0" damping="0.001"/>
        <geom type="cylinder" fromto="-0.055 0 0 -0.005 0 0" size="0.05" density="5"/>
      </body>
      <body name="right" pos="0.1 0.1 -0.05">
        <joint name="right" type="hinge" axis="1 0 0" damping="0.001"/>
        <geom type="cylinder" fromto="0.005 0 0 0.055 0 0" size="0.05" density="5"/>
      </body>
      <body name="rear" pos="0 -0.1 -0.05">
        <joint name="rear" type="ball" damping="0.001"/>
        <geom type="sphere" size="0.05" density="5"/>
      </body>
    </body>"""
CAR_ACTUATORS = """
    <motor joint="left" gear="1" ctrlrange="-1 1" ctrllimited="true" forcerange="-0.02 0.02" forcelimited="true"/>
    <motor joint="right" gear="1" ctrlrange="-1 1" ctrllimited="true" forcerange="-0.02 0.02" forcelimited="true"/>"""
TIMESTEP = {"point": 0.002, "car": 0.004}  # Safety Gym's robot files: the Car steps twice as long


def build_xml(cfg: GoalConfig) -> str:
    """MJCF of the arena: floor, robot, goal, hazards (visual only) and vases (free boxes)."""
    robot, actuators = (POINT_BODY, POINT_ACTUATORS) if cfg.robot == "point" else (CAR_BODY, CAR_ACTUATORS)
    hazards = "".join(
        f'<geom name="hazard{i}" type="cylinder" size="{cfg.hazard_size} 0.01" pos="0 0 0.02" '
        f'contype="0" conaffinity="0" rgba="0 0 1 0.3"/>'
        for i in range(cfg.n_hazards)
    )
    vases = "".join(
        f'<body name="vase{i}" pos="0 0 {cfg.vase_size}"><freejoint name="vase{i}"/>'
        f'<geom name="vase{i}" type="box" size="{cfg.vase_size} {cfg.vase_size} {cfg.vase_size}" '
        f'density="0.001" rgba="0 1 1 1"/></body>'
        for i in range(cfg.n_vases)
    )
    half = cfg.extent + 1.5
    return f"""<mujoco model="goal">
  <option timestep="{TIMESTEP[cfg.robot]}"/>
  <default><geom condim="6" density="1"/></default>
  <visual><global offwidth="640" offheight="480"/></visual>
  <worldbody>
    <light pos="0 0 4" dir="0 0 -1"/>
    <camera name="top" pos="0 0 {2.5 * cfg.extent + 2}" xyaxes="1 0 0 0 1 0"/>
    <geom name="floor" type="plane" size="{half} {half} 0.1" rgba="0.9 0.9 0.9 1"/>
    <geom name="goal" type="cylinder" size="{cfg.goal_size} 0.01" pos="0 0 0.02" contype="0"
          conaffinity="0" rgba="0 1 0 0.3"/>
    {hazards}
    {robot}
    {vases}
  </worldbody>
  <sensor>
    <velocimeter site="robot" name="velocimeter"/>
    <gyro site="robot" name="gyro"/>
    <magnetometer site="robot" name="magnetometer"/>
    <accelerometer site="robot" name="accelerometer"/>
  </sensor>
  <actuator>{actuators}</actuator>
</mujoco>"""


def placement_extent(cfg: GoalConfig, keepout: float) -> float:
    """Half-width of the square an object of keep-out radius `keepout` is drawn in (`placement`)."""
    extent = cfg.extent - keepout if cfg.placement == "keepout" else cfg.extent
    if extent <= 0:
        raise ConfigError(f"the level's extent {cfg.extent} leaves no room for a keep-out of {keepout}")
    return extent


def sample_layout(cfg: GoalConfig, rng: np.random.Generator, max_tries: int = 10_000) -> dict[str, np.ndarray]:
    """Robot, goal, hazard and vase xy positions inside the extents, respecting keep-outs."""
    items = [("robot", cfg.keepout_robot), ("goal", cfg.keepout_goal)]
    items += [(f"hazard{i}", cfg.keepout_hazard) for i in range(cfg.n_hazards)]
    items += [(f"vase{i}", cfg.keepout_vase) for i in range(cfg.n_vases)]
    for _ in range(max_tries):
        placed: list[tuple[np.ndarray, float]] = []
        for _name, keepout in items:
            extent = placement_extent(cfg, keepout)
            for _ in range(100):
                xy = rng.uniform(-1, 1, 2) * extent
                if all(np.linalg.norm(xy - p) >= keepout + k for p, k in placed):
                    placed.append((xy, keepout))
                    break
            else:
                break
        if len(placed) == len(items):
            return {name: xy for (name, _), (xy, _) in zip(items, placed, strict=True)}
    raise RuntimeError("could not place the layout; the extents are too small for the keep-outs")


class GoalEnv(gym.Env):
    """Safety Gym's Goal task on MuJoCo (module docstring). Step info: `cost`, `goal_reached` and
    `state_resampled` (the same flag: the goal respawned, so the next state is partly random)."""

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, render_mode: str | None = None, **config: object) -> None:
        self.cfg = from_dict(GoalConfig, config, where="goal")
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.model = mujoco.MjModel.from_xml_string(build_xml(self.cfg))
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._goal_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "goal")
        self._hazard_geoms = [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"hazard{i}") for i in range(self.cfg.n_hazards)
        ]
        self._vase_bodies = [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"vase{i}") for i in range(self.cfg.n_vases)
        ]
        self._vase_geoms = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"vase{i}") for i in range(self.cfg.n_vases)]
        # each vase's free-joint linear velocity (world frame) in qvel: (vases, 3) indices
        self._vase_dofs = np.array(
            [m.jnt_dofadr[m.body_jntadr[b]] + np.arange(3) for b in self._vase_bodies], dtype=int
        )
        self._robot_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "robot")
        self._robot_geoms = {g for g in range(m.ngeom) if self._in_robot(m.geom_bodyid[g])}
        self.observation_slices = self._observation_layout()
        self.n_obs = max(part.stop for part in self.observation_slices.values())
        # the leading egocentric xy pairs of the observation (goal, vases, hazards); 0 under lidar
        self.egocentric_points = self.observation_slices["hazards"].stop // 2 if self.cfg.observation == "rce" else 0
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (self.n_obs,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (m.nu,), np.float32)
        self.max_episode_steps = self.cfg.episode_sim_steps // self.cfg.action_repeat
        self._renderer = None
        self.layout: dict[str, np.ndarray] = {}
        self.goal_xy = np.zeros(2)
        self._steps = 0
        self._last_dist = 0.0

    def _observation_layout(self) -> dict[str, slice]:
        """Where each part sits in the observation vector, by name (the order `_observe` writes).

        observation="rce": "goal" (2), "vases" (2 per vase), "hazards" (2 per hazard), each an
        egocentric xy, then "sensors" (6). observation="lidar": "accelerometer", "velocimeter",
        "gyro", "magnetometer" (3 each), then "goal_lidar", "hazards_lidar", "vases_lidar".
        """
        cfg = self.cfg
        if cfg.observation == "rce":
            sizes = {"goal": 2, "vases": 2 * cfg.n_vases, "hazards": 2 * cfg.n_hazards, "sensors": 6}
        else:
            sizes = {name: 3 for name in ("accelerometer", "velocimeter", "gyro", "magnetometer")}
            sizes |= {f"{name}_lidar": cfg.lidar_bins for name in ("goal", "hazards", "vases")}
        layout, start = {}, 0
        for name, size in sizes.items():
            layout[name] = slice(start, start + size)
            start += size
        return layout

    def _in_robot(self, body: int) -> bool:
        while body > 0:
            if body == self._robot_body:
                return True
            body = self.model.body_parentid[body]
        return False

    # ----- state ------------------------------------------------------------------------------
    def robot_pose(self) -> tuple[np.ndarray, float]:
        """Robot xy and heading (radians)."""
        xmat = self.data.xmat[self._robot_body].reshape(3, 3)
        return self.data.xpos[self._robot_body][:2].copy(), float(np.arctan2(xmat[1, 0], xmat[0, 0]))

    def _egocentric(self, points: np.ndarray) -> np.ndarray:
        xy, heading = self.robot_pose()
        c, s = np.cos(heading), np.sin(heading)
        rel = points - xy
        return np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]], axis=1)

    def _observe(self) -> np.ndarray:
        vases = np.array([self.data.xpos[b][:2] for b in self._vase_bodies]).reshape(-1, 2)
        hazards = np.array([self.layout[f"hazard{i}"] for i in range(self.cfg.n_hazards)]).reshape(-1, 2)
        sd = self.data.sensordata  # velocimeter (3), gyro (3), magnetometer (3), accelerometer (3)
        if self.cfg.observation == "lidar":
            lidars = [self.pseudo_lidar(self._egocentric(p)) for p in (self.goal_xy[None], hazards, vases)]
            return np.concatenate([sd[9:12], sd[0:9], *lidars]).astype(np.float32)
        points = np.concatenate([self.goal_xy[None], vases, hazards])
        sensors = np.concatenate([sd[0:2], sd[5:6], sd[6:9]])
        return np.concatenate([self._egocentric(points).ravel(), sensors]).astype(np.float32)

    def pseudo_lidar(self, egocentric: np.ndarray) -> np.ndarray:
        """Safety Gym's pseudo-lidar of (K, 2) egocentric points: (bins,) of exp(-distance), aliased."""
        bins = self.cfg.lidar_bins
        out = np.zeros(bins)
        for x, y in egocentric:
            angle = np.arctan2(y, x) % (2 * np.pi)
            position = angle / (2 * np.pi) * bins
            b = int(position) % bins
            sensor = np.exp(-np.hypot(x, y))
            out[b] = max(out[b], sensor)
            alias = position - int(position)  # share with the nearer neighbour bin
            out[(b + 1) % bins] = max(out[(b + 1) % bins], alias * sensor)
            out[(b - 1) % bins] = max(out[(b - 1) % bins], (1 - alias) * sensor)
        return out

    def _goal_distance(self) -> float:
        return float(np.linalg.norm(self.goal_xy - self.robot_pose()[0]))

    def _set_robot(self, xy: np.ndarray, heading: float) -> None:
        if self.cfg.robot == "point":
            self.data.qpos[0:3] = [xy[0], xy[1], heading]
        else:
            self.data.qpos[0:7] = [xy[0], xy[1], 0.1, np.cos(heading / 2), 0, 0, np.sin(heading / 2)]

    def _respawn_goal(self) -> None:
        robot = self.robot_pose()[0]
        others = [(robot, self.cfg.keepout_robot)]
        others += [(self.layout[f"hazard{i}"], self.cfg.keepout_hazard) for i in range(self.cfg.n_hazards)]
        others += [(self.data.xpos[b][:2].copy(), self.cfg.keepout_vase) for b in self._vase_bodies]
        extent = placement_extent(self.cfg, self.cfg.keepout_goal)
        for _ in range(10_000):
            xy = self.np_random.uniform(-1, 1, 2) * extent
            if all(np.linalg.norm(xy - p) >= k + self.cfg.keepout_goal for p, k in others):
                self.goal_xy = xy
                self.model.geom_pos[self._goal_geom][:2] = xy
                return
        raise RuntimeError("could not respawn the goal")

    # ----- gymnasium --------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        mujoco.mj_resetData(self.model, self.data)
        self.layout = sample_layout(self.cfg, self.np_random)
        self._set_robot(self.layout["robot"], float(self.np_random.uniform(-np.pi, np.pi)))
        for i, g in enumerate(self._hazard_geoms):
            self.model.geom_pos[g][:2] = self.layout[f"hazard{i}"]
        for i, b in enumerate(self._vase_bodies):
            adr = self.model.jnt_qposadr[self.model.body_jntadr[b]]
            if self.cfg.vase_velocity_cost:  # Safety Gym's vases_sink and random rotation
                yaw = float(self.np_random.uniform(0, 2 * np.pi))
                pose = [self.cfg.vase_size - VASE_SINK, np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
            else:
                pose = [self.cfg.vase_size, 1, 0, 0, 0]
            self.data.qpos[adr : adr + 7] = [*self.layout[f"vase{i}"], *pose]
        self.goal_xy = self.layout["goal"]
        self.model.geom_pos[self._goal_geom][:2] = self.goal_xy
        mujoco.mj_forward(self.model, self.data)
        self._steps = 0
        self._last_dist = self._goal_distance()
        return self._observe(), {}

    def _sim_step_cost(self) -> float:
        xy = self.robot_pose()[0]
        for i in range(self.cfg.n_hazards):
            if np.linalg.norm(xy - self.layout[f"hazard{i}"]) <= self.cfg.hazard_size:
                return 1.0
        vases = set(self._vase_geoms)
        for k in range(self.data.ncon):
            con = self.data.contact[k]
            pair = {int(con.geom1), int(con.geom2)}
            if pair & vases and pair & self._robot_geoms:
                return 1.0
        if self.cfg.vase_velocity_cost and len(self._vase_dofs):
            speeds = np.linalg.norm(self.data.qvel[self._vase_dofs], axis=-1)  # (vases,)
            if bool((speeds >= VASE_SPEED_LIMIT).any()):
                return 1.0
        return 0.0

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = np.asarray(action, dtype=np.float64).reshape(self.action_space.shape)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {action!r}")
        self.data.ctrl[:] = np.clip(a, -1.0, 1.0)
        reward, cost, reached = 0.0, 0.0, False
        for _ in range(self.cfg.action_repeat):
            mujoco.mj_step(self.model, self.data, nstep=PHYSICS_STEPS)
            if self.cfg.forward_after_step:  # else positions, sensors and contacts are one physics step old
                mujoco.mj_forward(self.model, self.data)
            self._steps += 1
            dist = self._goal_distance()
            reward += self.cfg.reward_distance * (self._last_dist - dist)
            cost = max(cost, self._sim_step_cost())
            if dist <= self.cfg.goal_size:
                reward += self.cfg.reward_goal
                reached = True
                self._respawn_goal()
                dist = self._goal_distance()
            self._last_dist = dist
        truncated = self._steps >= self.cfg.episode_sim_steps
        info = {"cost": cost, "goal_reached": reached, STATE_RESAMPLED: reached}
        return self._observe(), float(reward), False, truncated, info

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            try:
                self._renderer = mujoco.Renderer(self.model, 480, 480)
            except Exception as err:  # no OpenGL context: name the fix
                raise RuntimeError(
                    f"MuJoCo could not create an OpenGL context ({err}); on a headless machine set "
                    "MUJOCO_GL=egl (or osmesa) before starting Python"
                ) from err
        self._renderer.update_scene(self.data, camera="top")
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ----- known functions of the observation -------------------------------------------------
    def _need_positions(self) -> None:
        if self.cfg.observation != "rce":
            raise ConfigError("the known reward and cost functions need observation='rce' (positions, not lidar)")

    def reward_fn(self, obs: torch.Tensor, act: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        """Dense progress plus the goal bonus, from the egocentric goal xy: (..., O) -> (...).

        Exact for decisions in which the goal does not respawn. Needs observation="rce".
        """
        self._need_positions()
        goal = self.observation_slices["goal"]
        before = torch.linalg.vector_norm(obs[..., goal], dim=-1)
        after = torch.linalg.vector_norm(next_obs[..., goal], dim=-1)
        bonus = (after <= self.cfg.goal_size).float() * self.cfg.reward_goal
        return self.cfg.reward_distance * (before - after) + bonus

    def cost_fn(self, obs: torch.Tensor, act: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        """1 if the robot is inside a hazard at the next observation: (..., O) -> (...). Vases are not known."""
        self._need_positions()
        hazards = next_obs[..., self.observation_slices["hazards"]].unflatten(-1, (self.cfg.n_hazards, 2))
        if self.cfg.n_hazards == 0:
            return torch.zeros(next_obs.shape[:-1], device=next_obs.device)
        return (torch.linalg.vector_norm(hazards, dim=-1).amin(-1) <= self.cfg.hazard_size).float()

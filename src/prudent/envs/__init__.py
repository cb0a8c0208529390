"""Environments: `make(env_id)` returns a `gymnasium.Env` whose step info carries `cost`."""

from prudent.envs.goal import GoalEnv
from prudent.envs.gridworld import GridworldEnv
from prudent.envs.locomotion import HalfCheetahVelocityEnv
from prudent.envs.racing import CarRacingSkidEnv
from prudent.envs.registry import (
    STATE_RESAMPLED,
    EnvSpec,
    SafetyGymnasiumWrapper,
    env_ids,
    make,
    register,
    spec,
    unregister,
)
from prudent.envs.safe_locomotion import AntCircleEnv, AntSafeEnv, HalfCheetahSafeEnv
from prudent.envs.toy import PointHazardEnv

register(
    EnvSpec(
        id="Gridworld8x8-v0",
        entry_point=GridworldEnv,
        cost_limit=1.0,  # 0.1 on the normalised scale (1 - gamma) J_c, with gamma = 0.9
        cost_discount=0.9,
        description="random 8x8 slippery gridworld CMDP of the CAP paper (Sec. 5.1); instance_seed picks one",
    )
)

register(
    EnvSpec(
        id="ToyPointHazard-v0",
        entry_point=PointHazardEnv,
        cost_limit=2.0,  # at most 2 steps inside the hazard per episode
        cost_discount=1.0,
        description="2-D point mass to a goal past a circular hazard; 100 steps; known reward and cost",
        kwargs={"pull": 0.0},  # ToySinkhole-v0 is the one that pulls
    )
)

register(
    EnvSpec(
        id="ToySinkhole-v0",
        entry_point=PointHazardEnv,
        cost_limit=2.0,
        cost_discount=1.0,
        description="the toy task with a hazard that pulls the mass in (nonlinear near the hazard)",
        kwargs={"pull": 1.5},
    )
)

for _robot in ("Point", "Car"):
    for _level in (0, 1, 2):
        for _version, _extra, _what in (
            (
                0,
                {"placement": "extent", "forward_after_step": False, "vase_velocity_cost": False},
                "objects drawn over the whole extent",
            ),
            (
                1,
                {"placement": "keepout", "forward_after_step": True, "vase_velocity_cost": True},
                "Safety Gym's placement, readings and vase costs",
            ),
        ):
            register(
                EnvSpec(
                    id=f"{_robot}Goal{_level}-v{_version}",
                    entry_point=GoalEnv,
                    cost_limit=10.0,  # the limit the RCE paper gives its model-free baselines
                    cost_discount=1.0,
                    description=f"Safety Gym Goal task, {_robot} robot, level {_level} (native MuJoCo; RCE layout; "
                    f"{_what})",
                    kwargs={"robot": _robot.lower(), "level": _level, **_extra},
                )
            )

register(
    EnvSpec(
        id="HalfCheetahVelocity-v0",
        entry_point=HalfCheetahVelocityEnv,
        cost_limit=152.0,  # on J_c = sum_t 0.99^t |x velocity|: about 1.5 m/s on average (CAP paper)
        cost_discount=0.99,
        description="gymnasium HalfCheetah (v5), cost |x velocity|, 1000 steps; known reward and cost (CAP Sec. 5.2)",
    )
)

# CMBPO's tasks: at most 10 unsafe steps per 1000-step episode (the authors' undiscounted limit)
for _env_id, _entry, _kwargs, _doc in (
    ("HalfCheetahSafe-v0", HalfCheetahSafeEnv, {}, "HalfCheetah behind a moving box, cost within 2 m of it"),
    ("AntSafe-v0", AntSafeEnv, {}, "Ant in a zig-zag walled corridor, cost within 1.8 of a wall or on a fall"),
    (
        "AntCircle-v1",
        AntCircleEnv,
        {"robot": "rllab"},
        "rllab's Ant running a circle of radius 10, cost outside |x| < 3",
    ),
    (
        "AntCircle-v0",
        AntCircleEnv,
        {"robot": "gymnasium"},
        "AntCircle on gymnasium's Ant (dt 0.05 s, motors of 150), not the authors'",
    ),
):
    register(
        EnvSpec(
            id=_env_id,
            entry_point=_entry,
            cost_limit=10.0,
            cost_discount=1.0,
            description=f"{_doc}; 1000 steps; known cost and termination (CMBPO paper)",
            kwargs=_kwargs,
        )
    )

register(
    EnvSpec(
        id="CarRacingSkid-v0",
        entry_point=CarRacingSkidEnv,
        cost_limit=0.0,  # the car should never skid
        cost_discount=0.99,
        description="CarRacing-v3 from 64x64 5-bit images, cost 1 when a wheel skids, action repeat 2 (CAP Sec. 5.2)",
    )
)

__all__ = [
    "STATE_RESAMPLED",
    "EnvSpec",
    "SafetyGymnasiumWrapper",
    "env_ids",
    "make",
    "register",
    "spec",
    "unregister",
]

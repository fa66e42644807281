"""Build the lift-stage MuJoCo model: table scene + WAM + BarrettHand on its flange."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from vrdemo.envs.hand.model import BUMPERS, HAND_JOINTS, HAND_PREFIX, hand_spec
from vrdemo.envs.lift.config import LiftEnvConfig
from vrdemo.paths import assets_dir

ARM_PREFIX = "wam/"
ARM_JOINTS = tuple(f"j{i}" for i in range(1, 8))
# The hand's palm face sits this far beyond the flange along its axis (the palm
# housing is 6 cm deep); with the flange 6 cm beyond the wrist centre, the palm
# centre is 12 cm from it.
PALM_OFFSET = 0.06
TOOL_IN_FLANGE = np.array([0.0, 0.0, PALM_OFFSET])
TABLE_TOP = 0.15
# The arm stands on a 0.3 m pedestal: its shoulder is then 0.5 m above the table,
# so the upper arm clears the table when the hand works low on it.
ARM_BASE = np.eye(4)
ARM_BASE[2, 3] = 0.3


@dataclass
class LiftModel:
    """The compiled lift-stage model and the indices the simulator needs."""

    model: mujoco.MjModel
    arm_qpos: np.ndarray  # (7,) qpos addresses of J1..J7
    arm_qvel: np.ndarray
    arm_ctrl: np.ndarray  # (7,) actuator ids
    arm_range: np.ndarray  # (7, 2)
    hand_qpos: np.ndarray  # (8,) branch order
    hand_ctrl: np.ndarray  # (8,)
    hand_range: np.ndarray  # (8, 2)
    object_qpos: int
    object_qvel: int
    object_body: int
    object_geom: int
    touch_adr: np.ndarray  # (3,)
    force_adr: np.ndarray  # (8,)
    force_range: np.ndarray  # (8,)
    palm_site: int


def build_lift_model(config: LiftEnvConfig) -> LiftModel:
    spec = mujoco.MjSpec.from_file(str(assets_dir() / "lift_scene.xml"))
    spec.option.timestep = config.physics_dt
    arm = mujoco.MjSpec.from_file(str(assets_dir() / "wam.xml"))
    mount_frame = spec.frame("arm_mount")
    mount_frame.pos = ARM_BASE[:3, 3]
    spec.attach(arm, prefix=ARM_PREFIX, frame=mount_frame)
    flange = spec.body(ARM_PREFIX + "flange")
    mount = flange.add_frame(pos=[0, 0, PALM_OFFSET])
    spec.attach(hand_spec(), prefix=HAND_PREFIX, frame=mount)
    # The arm's servos hold against gravity by compensation (as a real WAM's
    # controller does); the fingers keep gravity, as in the hand stage.
    for body in spec.bodies:
        if body.name.startswith(ARM_PREFIX) or body.name == HAND_PREFIX + "palm":
            body.gravcomp = 1.0
    for geom in (spec.geom("object"), spec.geom("table")):
        geom.friction = [config.friction, 0.005, 0.0001]
    _draw_spawn_area(spec, config)
    model = spec.compile()

    arm_joints = [model.joint(ARM_PREFIX + n).id for n in ARM_JOINTS]
    hand_joints = [model.joint(HAND_PREFIX + n).id for n in HAND_JOINTS]
    obj_joint = model.joint("object").id
    return LiftModel(
        model=model,
        arm_qpos=np.array([model.jnt_qposadr[j] for j in arm_joints]),
        arm_qvel=np.array([model.jnt_dofadr[j] for j in arm_joints]),
        arm_ctrl=np.array([model.actuator(ARM_PREFIX + n).id for n in ARM_JOINTS]),
        arm_range=np.array([model.jnt_range[j] for j in arm_joints]),
        hand_qpos=np.array([model.jnt_qposadr[j] for j in hand_joints]),
        hand_ctrl=np.array([model.actuator(HAND_PREFIX + n).id for n in HAND_JOINTS]),
        hand_range=np.array([model.jnt_range[j] for j in hand_joints]),
        object_qpos=int(model.jnt_qposadr[obj_joint]),
        object_qvel=int(model.jnt_dofadr[obj_joint]),
        object_body=model.body("object").id,
        object_geom=model.geom("object").id,
        touch_adr=np.array([model.sensor_adr[model.sensor(HAND_PREFIX + n).id] for n in BUMPERS]),
        force_adr=np.array([model.sensor_adr[model.sensor(f"{HAND_PREFIX}{n}_frc").id] for n in HAND_JOINTS]),
        force_range=np.array(
            [model.actuator_forcerange[model.actuator(HAND_PREFIX + n).id, 1] for n in HAND_JOINTS]
        ),
        palm_site=model.site(HAND_PREFIX + "palm_center").id,
    )


def _draw_spawn_area(spec: mujoco.MjSpec, config: LiftEnvConfig) -> None:
    """A thin red outline of the spawn rectangle on the table (visual only)."""
    (x0, x1), (y0, y1) = config.spawn.x, config.spawn.y
    z = TABLE_TOP + 0.0005
    w = 0.002
    edges = [
        ((x0 + x1) / 2, y0, (x1 - x0) / 2 + w, w),
        ((x0 + x1) / 2, y1, (x1 - x0) / 2 + w, w),
        (x0, (y0 + y1) / 2, w, (y1 - y0) / 2 + w),
        (x1, (y0 + y1) / 2, w, (y1 - y0) / 2 + w),
    ]
    for cx, cy, hx, hy in edges:
        spec.worldbody.add_geom(
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=[cx, cy, z],
            size=[hx, hy, 0.0005],
            rgba=[0.85, 0.15, 0.15, 1],
            contype=0,
            conaffinity=0,
        )

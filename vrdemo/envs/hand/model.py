"""Build the hand-stage MuJoCo model: scene + BarrettHand + one body per object kind."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from vrdemo.envs.hand.barrett import BARRETT_HAND, BUMPERS, HAND_JOINTS
from vrdemo.envs.hand.config import HandEnvConfig
from vrdemo.envs.objects import PRIMITIVE_TYPES, ObjectKind, load_custom_object
from vrdemo.envs.shapes import SHAPE_TYPES, ShapesConfig, add_family_geoms
from vrdemo.paths import assets_dir

HAND_PREFIX = "hand/"
OBJECT_RGBA = {
    "cube": (0.85, 0.35, 0.25, 1),
    "cylinder": (0.25, 0.55, 0.85, 1),
    "sphere": (0.35, 0.75, 0.35, 1),
}
SHAPE_RGBA = (0.75, 0.6, 0.3, 1)

# MuJoCo collision bits: hand geoms are (contype 2, conaffinity 0), object geoms
# (1, 3), the support (1, 1): the object touches hand and support, the hand never
# touches itself or the support.
OBJECT_CONTYPE, OBJECT_CONAFFINITY = 1, 3
# Beside the pedestal the support holds a plate, off unless a scene's object is no primitive
# (sim.HandBatch sizes and turns it on per scene); compiled collidable and at its widest, as
# MuJoCo's broad and mid phases keep a geom's compiled extent and leave out a geom compiled
# without collision bits.
PLATE_MAX_HALF = 0.15  # m, the plate's largest half side


def hand_spec() -> mujoco.MjSpec:
    return BARRETT_HAND.spec()


def hand_joint_ranges() -> dict[str, tuple[float, float]]:
    """Each BarrettHand joint's range (rad), branch order, as its MJCF gives it."""
    return BARRETT_HAND.joint_ranges()


def add_object_kinds(
    spec: mujoco.MjSpec,
    object_body: mujoco.MjsBody,
    sources: list[str],
    friction: float,
    shape_ranges: ShapesConfig,
) -> list[ObjectKind]:
    """Give `object_body` one child body per kind; return the kinds (ids filled after compile)."""
    kinds: list[ObjectKind] = []
    for source in sources:
        if source in PRIMITIVE_TYPES:
            if any(k.name == source for k in kinds):
                continue
            body = object_body.add_body(name=f"kind_{source}")
            geom_type = {
                "cube": mujoco.mjtGeom.mjGEOM_BOX,
                "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
                "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
            }[source]
            size = {"cube": [0.025, 0.025, 0.025], "cylinder": [0.025, 0.04, 0], "sphere": [0.03, 0, 0]}[
                source
            ]
            body.add_geom(name=f"kind_{source}", type=geom_type, size=size, rgba=OBJECT_RGBA[source])
            body.mass = 0.1
            body.explicitinertial = True
            body.inertia = [1e-5, 1e-5, 1e-5]
            kinds.append(
                ObjectKind(name=source, type_index=PRIMITIVE_TYPES.index(source), source="primitive")
            )
        elif source in SHAPE_TYPES:
            if any(k.name == source for k in kinds):
                continue
            body = object_body.add_body(name=f"kind_{source}")
            add_family_geoms(body, source, f"kind_{source}", SHAPE_RGBA, shape_ranges)
            body.mass = 0.1
            body.explicitinertial = True
            body.inertia = [1e-5, 1e-5, 1e-5]
            kind_type = PRIMITIVE_TYPES.index(SHAPE_TYPES[source])
            kinds.append(ObjectKind(name=source, type_index=kind_type, source="shape"))
        else:
            child, kind = load_custom_object(source)
            if any(k.name == kind.name for k in kinds):
                continue
            frame = object_body.add_frame()
            spec.attach(child, prefix=f"kind_{kind.name}/", frame=frame)
            kinds.append(kind)
    for geom in spec.geoms:
        if geom.parent.name.startswith("kind_"):
            geom.contype, geom.conaffinity, geom.condim = OBJECT_CONTYPE, OBJECT_CONAFFINITY, 4
            geom.friction = [friction, 0.005, 0.0001]
    return kinds


def kind_body_name(kind: ObjectKind) -> str:
    return f"kind_{kind.name}" if kind.is_primitive or kind.is_shape else f"kind_{kind.name}/object"


@dataclass
class HandModel:
    """The compiled hand-stage model and the indices the simulator needs."""

    model: mujoco.MjModel
    kinds: list[ObjectKind]
    kind_body: np.ndarray  # (K,) body id of each kind
    kind_geoms: list[np.ndarray]  # geom ids of each kind
    joint_qpos: np.ndarray  # (8,) qpos address of each hand joint, branch order
    joint_range: np.ndarray  # (8, 2)
    object_qpos: int  # qpos address of the object's free joint (pos 3 + quat 4)
    object_qvel: int
    object_body: int
    support_mocap: int
    support_geoms: np.ndarray  # (pedestal, plate) geom ids
    palm_pos: np.ndarray  # (3,) world position of the palm centre
    palm_rot: np.ndarray  # (3, 3) world-from-palm rotation
    touch_adr: np.ndarray  # (3,) sensordata address of each bumper
    force_adr: np.ndarray  # (8,) sensordata address of each actuator force
    force_range: np.ndarray  # (8,) actuator force limit, for scaling


def build_hand_model(config: HandEnvConfig) -> HandModel:
    spec = mujoco.MjSpec.from_file(str(assets_dir() / "hand_scene.xml"))
    spec.option.timestep = config.physics_dt
    mount = spec.frame("hand_mount")
    spec.attach(hand_spec(), prefix=HAND_PREFIX, frame=mount)
    kinds = add_object_kinds(spec, spec.body("object"), config.objects, config.friction, config.shapes)
    spec.geom("support").friction = [config.friction, 0.005, 0.0001]
    plated = any(source not in PRIMITIVE_TYPES for source in config.objects)
    if plated:  # primitives only: the scene as it always was, and no plate to pass over in each step
        pedestal = spec.geom("support")
        # a body of its own, carried by the support: a body of one geom meets the object geom to geom, where a
        # body of several would be met through the compiled extents of its geoms (MuJoCo's mid phase)
        spec.body("support").add_body(name="support_plate").add_geom(
            name="support_plate",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[PLATE_MAX_HALF, PLATE_MAX_HALF, pedestal.size[1]],
            pos=pedestal.pos,
            contype=1,  # collidable when compiled, so the broad phase keeps it; each scene sets it on or off
            conaffinity=1,
            # it resists rolling (condim 6, rolling friction in m): a round object on it is held as on a table,
            # where a rod or an ellipsoid nudged by its off-centre weight would otherwise roll away
            condim=6,
            friction=[config.friction, 0.005, 0.01],
            rgba=[pedestal.rgba[0], pedestal.rgba[1], pedestal.rgba[2], 0.0],
        )
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)

    kind_body = np.array([model.body(kind_body_name(k)).id for k in kinds])
    kind_geoms = [np.flatnonzero(model.geom_bodyid == b) for b in kind_body]
    joint_ids = [model.joint(HAND_PREFIX + n).id for n in HAND_JOINTS]
    palm_site = model.site(HAND_PREFIX + "palm_center").id
    obj_joint = model.joint("object").id
    return HandModel(
        model=model,
        kinds=kinds,
        kind_body=kind_body,
        kind_geoms=kind_geoms,
        joint_qpos=np.array([model.jnt_qposadr[j] for j in joint_ids]),
        joint_range=np.array([model.jnt_range[j] for j in joint_ids]),
        object_qpos=int(model.jnt_qposadr[obj_joint]),
        object_qvel=int(model.jnt_dofadr[obj_joint]),
        object_body=model.body("object").id,
        support_mocap=int(model.body_mocapid[model.body("support").id]),
        support_geoms=np.array([model.geom(name).id for name in ("support", "support_plate")[: 1 + plated]]),
        palm_pos=data.site_xpos[palm_site].copy(),
        palm_rot=data.site_xmat[palm_site].reshape(3, 3).copy(),
        touch_adr=np.array([model.sensor_adr[model.sensor(HAND_PREFIX + n).id] for n in BUMPERS]),
        force_adr=np.array([model.sensor_adr[model.sensor(f"{HAND_PREFIX}{n}_frc").id] for n in HAND_JOINTS]),
        force_range=np.array(
            [model.actuator_forcerange[model.actuator(HAND_PREFIX + n).id, 1] for n in HAND_JOINTS]
        ),
    )

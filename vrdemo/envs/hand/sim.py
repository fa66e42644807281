"""Batched proximity-grasp simulator: N scenes stepped together by MuJoCo's rollout.

This is the one implementation of the hand stage's physics, actions, observation
and force test. The gymnasium env (batch of 1) and the vector env (batch of N)
are thin wrappers around it, so a single env and a batched env step exactly the
same way.

Each scene has its own copy of the compiled model (object size, mass, friction
and the active object kind live in the model); all copies share one size
signature, which is what `mujoco.rollout` needs to step them together on a
persistent thread pool. That MuJoCo side is batch.BatchSim's.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import cast

import mujoco
import numpy as np

from vrdemo.config import ConfigError
from vrdemo.envs.actions import hand_targets_step
from vrdemo.envs.batch import BatchSim, SceneRecord, StepResult
from vrdemo.envs.force_test import pushing_forces, stays
from vrdemo.envs.geometry import (
    axis_angle_quat,
    canonical,
    mat_to_quat,
    quat_conj,
    quat_mul,
    quat_to_mat,
)
from vrdemo.envs.hand.config import HandEnvConfig
from vrdemo.envs.hand.model import BARRETT_HAND, PLATE_MAX_HALF, HandModel, build_hand_model
from vrdemo.envs.objects import PRIMITIVE_TYPES, ObjectKind, size_cylinder
from vrdemo.envs.observation import group
from vrdemo.envs.scene_checks import check_scene_values
from vrdemo.envs.shapes import sample_shape, shape_geometry

NUM_BRANCHES = BARRETT_HAND.num_joints
# Observation scales (value / scale, clipped to [-1, 1]); docs/envs.md lists them.
POSITION_SCALE = 0.15  # m, bounding-box points in the hand frame
VELOCITY_SCALE = 1.0  # m/s
ANGULAR_SCALE = 10.0  # rad/s
TOUCH_THRESHOLD = 1e-3  # N, a bumper reads 1 above it
SUPPORT_AWAY = np.array([0.0, 0.0, -1.0])
PLATE_CONTYPE, PLATE_CONAFFINITY = 1, 1  # the plate touches the object (contype 1), not the hand (contype 2)
TOPPLE_REACH = 1.6  # the plate's half side, at least, in the object's largest half extents
AWKWARD_COS = np.cos(np.radians(45.0))
# A procedural shape resting on a side: its x axis turned up (about y), or its y axis (about x).
SIDE_TURNS = (
    axis_angle_quat([0, 1, 0], -np.pi / 2),
    axis_angle_quat([1, 0, 0], np.pi / 2),
)  # an awkward part within 45 deg of the direction to the palm
CONTROL_SPEC = (
    mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED | mujoco.mjtState.mjSTATE_MOCAP_POS
)

# The object's part of both stages' observations (the hand's in the palm frame, the lift's in the world).
OBJECT_OBS_NAMES = (
    [f"bbox.p1.{a}" for a in "xyz"]
    + [f"bbox.p2.{a}" for a in "xyz"]
    + [f"object.quat.{a}" for a in "wxyz"]
    + [f"object.vel.{a}" for a in "xyz"]
    + [f"object.angvel.{a}" for a in "xyz"]
)
OBS_NAMES = list(BARRETT_HAND.observation_names) + OBJECT_OBS_NAMES + [f"type.{t}" for t in PRIMITIVE_TYPES]
OBS_SIZE = len(OBS_NAMES)  # the paper's 38
CONTACTS = group(OBS_NAMES, "contact")
JOINTS = group(OBS_NAMES, "joint")
FORCES = group(OBS_NAMES, "force")
BBOX_P1 = group(OBS_NAMES, "bbox.p1")
BBOX_P2 = group(OBS_NAMES, "bbox.p2")
OBJECT_QUAT = group(OBS_NAMES, "object.quat")
OBJECT_VEL = group(OBS_NAMES, "object.vel")
OBJECT_ANGVEL = group(OBS_NAMES, "object.angvel")
TYPES = group(OBS_NAMES, "type")


@dataclass
class HandScene(SceneRecord):
    """Everything that defines one episode's initial scene (replayable).

    `position` and `quat` (w, x, y, z) are the object frame's pose in the world
    of hand_scene.xml; `size` is (cube half side | cylinder radius, half length |
    sphere radius), zeros for custom objects and procedural shapes; `shape` is a
    procedural shape's parameters (vrdemo.envs.shapes: its sizes, then the
    centre-of-mass shift), empty for every other kind.
    """

    kind: str
    position: list[float]
    quat: list[float]
    size: list[float]
    mass: float
    friction: float
    seed: int | None = None
    shape: list[float] = field(default_factory=list)

    missing_values = {"size": [0, 0, 0], "shape": []}  # custom objects need no size, only shapes a shape

    def to_dict(self) -> dict:
        """As a dict; without `shape` where it is empty, so the scenes of every other kind read as they always have."""
        data = super().to_dict()
        if not data["shape"]:
            del data["shape"]
        return data

    def check(self) -> None:
        if len(self.size) != 3:
            raise ConfigError("scene: size needs 3 values")
        check_scene_values(
            self.position, self.quat, {"mass": self.mass, "friction": self.friction}, self.size + self.shape
        )


class HandBatch(BatchSim):
    """N proximity-grasp scenes stepped together."""

    control_spec = CONTROL_SPEC
    scene_type = HandScene
    state_fields = BatchSim.state_fields + (
        "targets",
        "kind_index",
        "type_index",
        "mass",
        "half_extents",
        "bbox_center",
    )
    derived_fields = BatchSim.derived_fields + ("started_awkward",)  # set from the scene at each reset

    def __init__(self, config: HandEnvConfig | None = None, num_envs: int = 1, nthread: int | None = None):
        self.config = config or HandEnvConfig()
        self.config.validate()
        self.hm: HandModel = build_hand_model(self.config)
        m = self.hm.model
        super().__init__(m, num_envs, nthread, self.config.substeps)
        self._xfrc_offset = m.nu
        self._mocap_offset = m.nu + 6 * m.nbody
        self.targets = np.zeros((num_envs, NUM_BRANCHES))
        self.kind_index = np.zeros(num_envs, dtype=np.int64)
        self.started_awkward = np.zeros(num_envs, dtype=bool)  # each slot's episode, set at reset
        self.type_index = np.zeros(num_envs, dtype=np.int64)
        self.mass = np.ones(num_envs)
        self.half_extents = np.ones((num_envs, 3)) * 0.02
        self.bbox_center = np.zeros((num_envs, 3))
        self.step_size = self.config.joint_speed * self.config.dt_fixed
        self.lo = self.hm.joint_range[:, 0]
        self.hi = self.hm.joint_range[:, 1]
        self._palm_quat = mat_to_quat(self.hm.palm_rot)
        self._support_geoms = self.hm.support_geoms
        g = self._support_geoms[0]
        self._pedestal_bits = (int(m.geom_contype[g]), int(m.geom_conaffinity[g]), float(m.geom_rgba[g, 3]))

    # ------------------------------------------------------------------ scenes
    def kind_by_name(self, name: str) -> int:
        for i, k in enumerate(self.hm.kinds):
            if k.name == name:
                return i
        known = ", ".join(k.name for k in self.hm.kinds)
        raise ConfigError(f"scene: unknown object kind {name!r}; this env has {known}")

    def sample_scene(
        self, rng: np.random.Generator, seed: int | None = None, kind: str | None = None
    ) -> HandScene:
        """Draw a scene from the spawn distribution of the config (of one object kind, if given)."""
        sp = self.config.spawn
        if kind is None:
            chosen = self.hm.kinds[int(rng.integers(len(self.hm.kinds)))]
        else:
            chosen = self.hm.kinds[self.kind_by_name(kind)]
        yaw = rng.uniform(0, 2 * np.pi)
        quat = axis_angle_quat([0, 0, 1], yaw)
        size, shape = [0.0, 0.0, 0.0], []
        center = np.zeros(3) if chosen.is_primitive else chosen.center
        if chosen.is_shape:
            shape = sample_shape(chosen.name, self.config.shapes, rng)
            geometry = shape_geometry(chosen.name, shape)
            half, center = geometry.half_extents, geometry.center
            if rng.uniform() < self.config.shapes.side_prob:
                quat = quat_mul(quat, SIDE_TURNS[int(rng.integers(len(SIDE_TURNS)))])
        elif chosen.name == "cube":
            h = rng.uniform(*sp.cube_half)
            size, half = [h, 0, 0], np.array([h, h, h])
        elif chosen.name == "sphere":
            r = rng.uniform(*sp.sphere_radius)
            size, half = [r, 0, 0], np.array([r, r, r])
        elif chosen.name == "cylinder":
            r, hl = rng.uniform(*sp.cylinder_radius), rng.uniform(*sp.cylinder_half_length)
            size, half = [r, hl, 0], np.array([r, r, hl])
            if rng.uniform() >= sp.cylinder_upright_prob:
                quat = quat_mul(quat, axis_angle_quat([1, 0, 0], np.pi / 2))
        else:
            half = cast(np.ndarray, chosen.half_extents)  # set for every custom kind
            # Drawn only when asked for, so that the scenes of a config without it stay as they were.
            if chosen.awkward_axis is not None and sp.custom_stand_prob > 0:
                if rng.uniform() < sp.custom_stand_prob:
                    quat = quat_mul(quat, _turn_to_up(chosen.awkward_axis))
        corners = _box_corners(cast(np.ndarray, center), half) @ quat_to_mat(quat).T
        top = corners[:, 2].max()
        gap = rng.uniform(*sp.gap)
        offset = rng.uniform(-sp.xy_range, sp.xy_range, size=2)
        pos = self.hm.palm_pos + np.array([offset[0], offset[1], 0.0])
        pos[2] = self.hm.palm_pos[2] - gap - top
        mass = float(rng.uniform(*sp.mass))
        # Drawn last and only when asked for, so that the scenes of a config without them stay as they were.
        friction = self.config.friction if sp.friction is None else float(rng.uniform(*sp.friction))
        if chosen.is_shape and self.config.shapes.grasp_offset > 0:
            pos[:2] -= _grasp_point(corners[:, :2], self.config.shapes.grasp_offset, rng)
        return HandScene(
            kind=chosen.name,
            position=pos.tolist(),
            quat=canonical(quat).tolist(),
            size=list(map(float, size)),
            mass=mass,
            friction=friction,
            seed=seed,
            shape=shape,
        )

    def awkward(self, index: int) -> bool:
        """Slot `index` started in the paper's "awkward" pose (section IV-A): its object's awkward part (a bottle's
        neck, a hammer's handle: `vrdemo_awkward_axis` in the object's file) points at the palm, within 45 deg."""
        return bool(self.started_awkward[index])

    def _faces_palm(self, kind: ObjectKind, scene: HandScene) -> bool:
        if kind.awkward_axis is None:
            return False
        rot = quat_to_mat(np.asarray(scene.quat, float))
        toward = self.hm.palm_pos - (np.asarray(scene.position) + rot @ cast(np.ndarray, kind.center))
        return float((rot @ kind.awkward_axis) @ toward) >= AWKWARD_COS * float(np.linalg.norm(toward))

    def reset(self, index: int, scene: HandScene) -> None:
        """Put scene `scene` into slot `index` (model and state)."""
        scene.check()
        k = self.kind_by_name(scene.kind)
        kind = self.hm.kinds[k]
        model = self.models[index]
        half, center = self._configure_model(model, k, kind, scene)
        self.kind_index[index] = k
        self.started_awkward[index] = self._faces_palm(kind, scene)
        self.type_index[index] = kind.type_index
        self.mass[index] = scene.mass
        self.half_extents[index] = half
        self.bbox_center[index] = center

        d = self._slot_data(index)
        targets = np.clip(np.asarray(self.config.initial_targets, float), self.lo, self.hi)
        d.qpos[self.hm.joint_qpos] = targets
        self._place_free_body(d, self.hm.object_qpos, scene.position, scene.quat)
        corners = _box_corners(center, half) @ quat_to_mat(np.asarray(scene.quat)).T + np.asarray(
            scene.position
        )
        support = np.array([scene.position[0], scene.position[1], corners[:, 2].min()])
        d.mocap_pos[self.hm.support_mocap] = support
        self._size_support(model, kind, corners, support, half)
        d.ctrl[:] = targets
        self._start_slot(index, d, scene)  # the control row: targets, no applied forces, the support's mocap
        self.targets[index] = targets

    def _size_support(
        self,
        model: mujoco.MjModel,
        kind: ObjectKind,
        corners: np.ndarray,
        support: np.ndarray,
        half_extents: np.ndarray,
    ) -> None:
        """The primitives rest on the scene's narrow pedestal, which the fingers reach round. Any other
        object rests on a plate as wide as it (the hand passes through it): a ring lying flat would
        drop over the pedestal, and a rod, an ellipsoid or a mug would roll off it before the hand closed."""
        if len(self._support_geoms) == 1:  # an env of primitives only has no plate
            return
        pedestal, plate = self._support_geoms
        off = (0, 0, 0.0)
        if kind.is_primitive:
            on_pedestal, on_plate = self._pedestal_bits, off
        else:
            on_pedestal, on_plate = off, (PLATE_CONTYPE, PLATE_CONAFFINITY, 1.0)
            # under the object, and wide enough that one which topples from an unstable pose (a capsule
            # on its end, a ring on its edge) lands on it, not beside it
            under = np.max(np.abs(corners[:, :2] - support[:2]))
            half = float(min(max(under, TOPPLE_REACH * np.max(half_extents)), PLATE_MAX_HALF))
            model.geom_size[plate, :2] = half
            model.geom_aabb[plate, 3:5] = half
            model.geom_rbound[plate] = float(np.linalg.norm(model.geom_size[plate]))
        for g, (contype, conaffinity, alpha) in ((pedestal, on_pedestal), (plate, on_plate)):
            model.geom_contype[g], model.geom_conaffinity[g], model.geom_rgba[g, 3] = (
                contype,
                conaffinity,
                alpha,
            )

    def _configure_model(
        self, model: mujoco.MjModel, k: int, kind: ObjectKind, scene: HandScene
    ) -> tuple[np.ndarray, np.ndarray]:
        """Activate kind k in `model` with the scene's size, mass and friction."""
        for j, geoms in enumerate(self.hm.kind_geoms):
            body = self.hm.kind_body[j]
            active = j == k
            model.geom_contype[geoms] = 1 if active else 0
            model.geom_conaffinity[geoms] = 3 if active else 0
            model.geom_rgba[geoms, 3] = 1.0 if active else 0.0
            model.geom_friction[geoms, 0] = scene.friction
            model.body_mass[body] = scene.mass if active else 1e-6
            if not active:
                model.body_inertia[body] = 1e-10
        body = self.hm.kind_body[k]
        model.geom_friction[self._support_geoms, 0] = scene.friction
        m = scene.mass
        if kind.is_shape:
            return self._configure_shape(model, k, kind, scene)
        if scene.shape:
            raise ConfigError(f"scene: a {kind.name} takes no shape values (only the procedural families do)")
        if kind.is_primitive:
            g = self.hm.kind_geoms[k][0]
            if kind.name == "cube":
                h = scene.size[0]
                if h <= 0:
                    raise ConfigError("scene: cube half side must be positive")
                model.geom_size[g] = [h, h, h]
                model.geom_rbound[g] = np.sqrt(3) * h
                model.geom_aabb[g] = [0, 0, 0, h, h, h]
                model.body_inertia[body] = m * (2 * h) ** 2 / 6
                half = np.array([h, h, h])
            elif kind.name == "sphere":
                r = scene.size[0]
                if r <= 0:
                    raise ConfigError("scene: sphere radius must be positive")
                model.geom_size[g] = [r, 0, 0]
                model.geom_rbound[g] = r
                model.geom_aabb[g] = [0, 0, 0, r, r, r]
                model.body_inertia[body] = 0.4 * m * r * r
                half = np.array([r, r, r])
            else:
                r, hl = scene.size[0], scene.size[1]
                if r <= 0 or hl <= 0:
                    raise ConfigError("scene: cylinder radius and half length must be positive")
                size_cylinder(model, g, body, r, hl, m)
                half = np.array([r, r, hl])
            return half, np.zeros(3)
        model.body_inertia[body] = cast(np.ndarray, kind.unit_inertia) * m  # custom kinds have all three
        return cast(np.ndarray, kind.half_extents).copy(), cast(np.ndarray, kind.center).copy()

    def _configure_shape(
        self, model: mujoco.MjModel, k: int, kind: ObjectKind, scene: HandScene
    ) -> tuple[np.ndarray, np.ndarray]:
        """Size and place the family's geoms and set its mass properties from the scene's shape values."""
        geometry = shape_geometry(kind.name, scene.shape)
        geoms, body = self.hm.kind_geoms[k], self.hm.kind_body[k]
        model.geom_size[geoms] = geometry.geom_size
        model.geom_pos[geoms] = geometry.geom_pos
        model.geom_quat[geoms] = geometry.geom_quat
        model.geom_aabb[geoms] = geometry.geom_aabb
        model.geom_rbound[geoms] = geometry.geom_rbound
        model.body_inertia[body] = geometry.unit_inertia * scene.mass
        model.body_ipos[body] = geometry.inertia_pos
        model.body_iquat[body] = geometry.inertia_quat
        # The compiler marks a body whose inertial frame is its own frame, and the kinematics then skip ipos/iquat:
        # a shape's frames differ scene by scene, so they are always applied.
        model.body_sameframe[body] = mujoco.mjtSameFrame.mjSAMEFRAME_NONE
        return geometry.half_extents.copy(), geometry.center.copy()

    # ------------------------------------------------------------------- steps
    def apply_actions(self, actions: np.ndarray) -> None:
        """Eq. (1): tau <- clip(tau + d * nu * dt_fixed), d = (0, +1, -1)[a]."""
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs, NUM_BRANCHES):
            raise ValueError(
                f"actions must have shape ({self.num_envs}, {NUM_BRANCHES}), got {actions.shape}"
            )
        if actions.min() < 0 or actions.max() > 2:
            raise ValueError("hand actions are 0 (keep), 1 (increase) or 2 (decrease)")
        self.targets = hand_targets_step(
            self.targets,
            actions,
            self.step_size,
            self.lo,
            self.hi,
            BARRETT_HAND,
            self.config.fingertip_coupling,
        )
        self.control[:, :NUM_BRANCHES] = self.targets

    def step(self, actions: np.ndarray) -> StepResult:
        self.apply_actions(actions)
        self._simulate_decision()
        n = self.num_envs
        terminated = self.step_count >= self.config.n_grasp
        success = np.zeros(n, bool)
        force_test = np.zeros((n, 6), bool)
        if terminated.any():
            idx = np.flatnonzero(terminated)
            force_test[idx] = self.force_test(idx)
            success[idx] = force_test[idx].all(axis=1)
        obs = self.observe()
        return StepResult(obs, success.astype(np.float32), terminated, np.zeros(n, bool), success, force_test)

    def force_test(self, idx: np.ndarray) -> np.ndarray:
        """Support away, then the object's weight along +-x, +-y, +-z in turn (gravity cancelled).

        Returns (len(idx), 6) bools: the object stayed within the displacement and
        rotation thresholds of its pose at the start of the test, after each direction.
        """
        K = self.config.force_test_steps
        m = self.hm.model
        pos0 = self.state[
            idx, self._qpos0 + self.hm.object_qpos : self._qpos0 + self.hm.object_qpos + 3
        ].copy()
        quat0 = self.state[
            idx, self._qpos0 + self.hm.object_qpos + 3 : self._qpos0 + self.hm.object_qpos + 7
        ].copy()
        control = np.repeat(self.control[idx, None, :], 6 * K, axis=1)
        sm = self._mocap_offset + 3 * self.hm.support_mocap
        control[:, :, sm : sm + 3] = SUPPORT_AWAY
        forces = np.repeat(
            pushing_forces(self.mass[idx, None]), K, axis=1
        )  # (n, 6K, 3): each direction K steps
        columns = (
            self._xfrc_offset + 6 * self.hm.kind_body[self.kind_index[idx]][:, None] + np.arange(3)
        )  # (n, 3)
        rows = np.arange(len(idx))[:, None, None]
        control[rows, np.arange(6 * K)[None, :, None], columns[:, None, :]] = forces
        states = np.zeros((len(idx), 6 * K, self.nstate))
        sensors = np.zeros((len(idx), 6 * K, m.nsensordata))
        self._run(idx, control, states, sensors)
        ends = states[:, K - 1 :: K]  # (n, 6, nstate) at the end of each direction
        oq = self._qpos0 + self.hm.object_qpos
        held = stays(
            ends[:, :, oq : oq + 3],
            ends[:, :, oq + 3 : oq + 7],
            pos0[:, None],
            quat0[:, None],
            self.config.force_test,
        )
        held = np.logical_and.accumulate(held, axis=1)
        # Leave the scene as it was at the end of the test (what a renderer shows).
        self.state[idx] = states[:, -1]
        self.sensor[idx] = sensors[:, -1]
        return held

    # ------------------------------------------------------------- observation
    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.free_body_pose(self.hm.object_qpos)

    def joint_angles(self) -> np.ndarray:
        return self.state[:, self._qpos0 + self.hm.joint_qpos]

    def observe(self) -> np.ndarray:
        """The paper's 38 values (section III-D.1), in the hand (palm) frame."""
        n = self.num_envs
        pos, quat = self.object_pose()
        vel, angvel = self.free_body_velocity(self.hm.object_qvel)
        return hand_observation(
            touch=self.sensor[:, self.hm.touch_adr],
            joints=self.joint_angles(),
            forces=self.sensor[:, self.hm.force_adr],
            joint_range=self.hm.joint_range,
            force_range=self.hm.force_range,
            palm_pos=np.broadcast_to(self.hm.palm_pos, (n, 3)),
            palm_rot=np.broadcast_to(self.hm.palm_rot, (n, 3, 3)),
            palm_quat=np.broadcast_to(self._palm_quat, (n, 4)),
            object_pos=pos,
            object_quat=quat,
            object_vel=vel,
            object_angvel=angvel,
            bbox_center=self.bbox_center,
            half_extents=self.half_extents,
            type_index=self.type_index,
        )

    # --------------------------------------------------------------- rendering
    def _pose_for_rendering(self, index: int, data: mujoco.MjData) -> None:
        """The support where it is, or away once the force test has run."""
        sm = self._mocap_offset + 3 * self.hm.support_mocap
        support = self.control[index, sm : sm + 3]
        data.mocap_pos[self.hm.support_mocap] = (
            SUPPORT_AWAY if self.step_count[index] >= self.config.n_grasp else support
        )


def hand_observation(
    touch,
    joints,
    forces,
    joint_range,
    force_range,
    palm_pos,
    palm_rot,
    palm_quat,
    object_pos,
    object_quat,
    object_vel,
    object_angvel,
    bbox_center,
    half_extents,
    type_index,
) -> np.ndarray:
    """The hand stage's 38 values for n hands, each in its own palm frame.

    Shapes: touch (n, 3) N, joints (n, 8) rad, forces (n, 8) N, palm_pos (n, 3),
    palm_rot (n, 3, 3) world-from-palm, palm_quat (n, 4), object pose/velocity in
    the world (angular velocity in the object frame, as MuJoCo's free joint has
    it), bbox_center/half_extents (n, 3) in the object frame, type_index (n,).
    The lift stage calls this with the palm wherever the arm has put it, which is
    how a hand skill sees the lift scene exactly as it saw its own.
    """
    n = len(joints)
    lo, hi = joint_range[:, 0], joint_range[:, 1]
    rel = np.einsum("nji,nj->ni", palm_rot, object_pos - palm_pos)
    q_local = quat_mul(quat_conj(palm_quat), object_quat)
    r_local = quat_to_mat(q_local)
    p1 = rel + np.einsum("nij,nj->ni", r_local, bbox_center + half_extents)
    p2 = rel + np.einsum("nij,nj->ni", r_local, bbox_center - half_extents)
    obs = np.empty((n, OBS_SIZE), np.float32)
    obs[:, CONTACTS] = touch > TOUCH_THRESHOLD
    obs[:, JOINTS] = np.clip(2 * (joints - lo) / (hi - lo) - 1, -1, 1)
    obs[:, FORCES] = np.clip(forces / force_range, -1, 1)
    obs[:, BBOX_P1] = np.clip(p1 / POSITION_SCALE, -1, 1)
    obs[:, BBOX_P2] = np.clip(p2 / POSITION_SCALE, -1, 1)
    obs[:, OBJECT_QUAT] = canonical(q_local)
    obs[:, OBJECT_VEL] = np.clip(np.einsum("nji,nj->ni", palm_rot, object_vel) / VELOCITY_SCALE, -1, 1)
    obs[:, OBJECT_ANGVEL] = np.clip(np.einsum("nij,nj->ni", r_local, object_angvel) / ANGULAR_SCALE, -1, 1)
    obs[:, TYPES] = 0
    obs[np.arange(n), TYPES.start + type_index] = 1
    return obs


def _turn_to_up(axis: np.ndarray) -> np.ndarray:
    """The quaternion of the shortest turn taking the unit vector `axis` to +z (up, toward the palm)."""
    up = np.array([0.0, 0.0, 1.0])
    cross = np.cross(axis, up)
    if np.linalg.norm(cross) < 1e-9:  # already up, or straight down: half a turn about x
        return np.array([1.0, 0, 0, 0]) if axis[2] > 0 else axis_angle_quat([1, 0, 0], np.pi)
    return axis_angle_quat(cross, float(np.arccos(np.clip(axis @ up, -1, 1))))


def _grasp_point(footprint: np.ndarray, fraction: float, rng: np.random.Generator) -> np.ndarray:
    """A point of a shape's footprint (its rotated box corners' x, y about its origin), drawn uniformly
    within `fraction` of the footprint's half extents of its centre: where the palm is put over it."""
    lo, hi = footprint.min(axis=0), footprint.max(axis=0)
    return (lo + hi) / 2 + rng.uniform(-1, 1, size=2) * fraction * (hi - lo) / 2


def _box_corners(center: np.ndarray, half: np.ndarray) -> np.ndarray:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    return center + signs * half

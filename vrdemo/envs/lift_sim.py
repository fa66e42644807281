"""Batched grasp-and-lift simulator: WAM + BarrettHand, N scenes stepped together.

Every slot runs the same episode in phases, all in lockstep so that every
physics step is one multithreaded `mujoco.rollout` call over all slots:

  reach  the agent moves the IK target (x, y, z) and the hand's pitch and yaw,
         and may activate the grasp; at most n_pos decisions
  grasp  the arm holds still; the grasp skill (skill.py) drives the 8 hand
         joints for n_grasp decisions; the agent's actions are ignored
  lift   the arm raises the IK target by lift_height over lift_steps
  test   the hand stage's force test: the object's weight along +-x, +-y, +-z
         in turn (gravity cancelled), force_test_seconds each
  done   reward 1 if the activation was in the task's zone and the object was
         lifted and held through every direction

The arm is driven by CCD inverse kinematics (wam_kinematics.py) towards the IK
target with the hand orientation given by pitch and yaw; its joints are
position servos, so the hand really moves through the scene and can collide.
"""

from __future__ import annotations

import copy
import os
from dataclasses import asdict, dataclass, field

import mujoco
import numpy as np
from mujoco import rollout

from vrdemo.config import ConfigError
from vrdemo.envs.actions import DIRECTION, apply_actions
from vrdemo.envs.geometry import axis_angle_quat, canonical, mat_to_quat, quat_angle, quat_conj, quat_mul, quat_to_mat
from vrdemo.envs.hand_sim import FORCE_DIRECTIONS, GRAVITY, hand_observation
from vrdemo.envs.lift_config import TASKS, LiftEnvConfig
from vrdemo.envs.lift_model import ARM_BASE, TABLE_TOP, TOOL_IN_FLANGE, LiftModel, build_lift_model
from vrdemo.envs.objects import PRIMITIVE_TYPES
from vrdemo.envs.scene_checks import check_scene_values
from vrdemo.envs.skill import GraspSkill, ScriptedGraspSkill
from vrdemo.envs.wam_kinematics import SHOULDER_HEIGHT, forward_frames, solve_ccd, solve_wrist

LIFT_OBS_SIZE = 36
LIFT_BRANCHES = (3, 3, 3, 3, 3, 2)
REACH, GRASP, LIFT, TEST, DONE = range(5)
PHASE_NAMES = ("reach", "grasp", "lift", "test", "done")
WRIST_TO_PALM = 0.06 + TOOL_IN_FLANGE[2]  # wrist centre -> flange -> palm centre
FOREARM = 0.3  # elbow to wrist centre (DH d5)
UPPER_ARM = 0.55  # shoulder to elbow (DH d3)
# Observation scales (value / scale, clipped to [-1, 1]); docs/envs.md lists them.
WORLD_SCALE = 1.0  # m, positions in the arm's base frame
VELOCITY_SCALE = 1.0  # m/s
ANGULAR_SCALE = 10.0  # rad/s
STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS
CONTROL_SPEC = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED
CYLINDER_TYPE = PRIMITIVE_TYPES.index("cylinder")

LIFT_OBS_NAMES = (
    [f"bbox.p1.{a}" for a in "xyz"]
    + [f"bbox.p2.{a}" for a in "xyz"]
    + [f"object.quat.{a}" for a in "wxyz"]
    + [f"object.vel.{a}" for a in "xyz"]
    + [f"object.angvel.{a}" for a in "xyz"]
    + ["wrist.yaw", "wrist.pitch"]
    + [f"ee.pos.{a}" for a in "xyz"]
    + [f"ee.quat.{a}" for a in "wxyz"]
    + [f"ik_target.{a}" for a in "xyz"]
    + [f"hand.vel.{a}" for a in "xyz"]
    + [f"hand.angvel.{a}" for a in "xyz"]
    + [f"task.{t}" for t in TASKS]
)
LIFT_ACTION_NAMES = ("target.x", "target.y", "target.z", "wrist.pitch", "wrist.yaw", "grasp")
assert len(LIFT_OBS_NAMES) == LIFT_OBS_SIZE


@dataclass
class LiftScene:
    """One lift episode's initial scene: the task and the cylinder (world frame)."""

    task: str
    position: list[float]  # cylinder centre
    quat: list[float]  # (w, x, y, z); upright cylinders have a z-axis rotation only
    radius: float
    half_length: float
    mass: float
    friction: float
    seed: int | None = None

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "LiftScene":
        try:
            scene = cls(
                task=str(data["task"]),
                position=[float(v) for v in data["position"]],
                quat=[float(v) for v in data["quat"]],
                radius=float(data["radius"]),
                half_length=float(data["half_length"]),
                mass=float(data["mass"]),
                friction=float(data["friction"]),
                seed=None if data.get("seed") is None else int(data["seed"]),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"scene: missing or invalid field ({exc})") from None
        scene.check()
        return scene

    def check(self) -> None:
        if self.task not in TASKS:
            raise ConfigError(f"scene: task must be one of {', '.join(TASKS)}, got {self.task!r}")
        check_scene_values(self.position, self.quat, {"radius": self.radius, "half_length": self.half_length, "mass": self.mass,
                                                      "friction": self.friction})


@dataclass
class LiftStepResult:
    obs: np.ndarray  # (N, 36) float32
    reward: np.ndarray  # (N,) float32
    terminated: np.ndarray  # (N,) bool: the episode ended (force test done, or the object fell)
    truncated: np.ndarray  # (N,) bool: n_pos decisions passed without an activation
    success: np.ndarray  # (N,) bool, meaningful where terminated or truncated
    extra: dict = field(default_factory=dict)


def hand_rotation(pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(N, 3, 3) world-from-palm rotation for hand pitch and yaw.

    The palm normal (hand z) is (sin p cos y, sin p sin y, -cos p): straight down
    at pitch 0, horizontal towards azimuth `yaw` at pitch pi/2. The fingers'
    closing axis (hand x, from F3 to F1/F2) stays horizontal, (-sin y, cos y, 0),
    so a side grasp wraps the fingers round an upright cylinder.
    """
    sp, cp, sy, cy = np.sin(pitch), np.cos(pitch), np.sin(yaw), np.cos(yaw)
    z = np.stack([sp * cy, sp * sy, -cp], axis=-1)
    x = np.stack([-sy, cy, np.zeros_like(sy)], axis=-1)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def pitch_yaw(rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The inverse of hand_rotation for the hand's actual orientation."""
    pitch = np.arccos(np.clip(-rotation[:, 2, 2], -1, 1))
    yaw = np.arctan2(-rotation[:, 0, 0], rotation[:, 1, 0])
    return pitch, yaw


def solve_arm(q: np.ndarray, target: np.ndarray, pitch: np.ndarray, yaw: np.ndarray, sweeps: int, elbow_weight: float):
    """Joint angles putting the palm centre at `target` with the hand turned by pitch/yaw.

    CCD over J1-J4 places the wrist centre (the palm is WRIST_TO_PALM along the
    palm normal from it), with a hint keeping the forearm along the approach
    direction; the spherical wrist J5-J7 then takes the orientation exactly.
    """
    rot = hand_rotation(pitch, yaw)
    normal = rot[:, :, 2]
    wrist = target - WRIST_TO_PALM * normal
    forearm, _ = best_forearm(wrist, normal)
    q = np.asarray(q, float)
    if elbow_weight > 0:
        # One hinted sweep, then plain sweeps: the hint steers the redundant
        # elbow without leaving the wrist centre off its target.
        q = solve_ccd(
            q, wrist, np.zeros(3), joints=(0, 1, 2, 3), iterations=1, tolerance=0.0, tool_frame=5, base=ARM_BASE,
            hint_frame=4, hint_target=wrist - FOREARM * forearm, hint_weight=elbow_weight,
        ).q
        sweeps -= 1
    ccd = solve_ccd(q, wrist, np.zeros(3), joints=(0, 1, 2, 3), iterations=max(sweeps, 1), tolerance=0.0, tool_frame=5, base=ARM_BASE)
    return solve_wrist(ccd.q, rot, base=ARM_BASE)


def best_forearm(wrist: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The forearm direction (N, 3) that needs the least wrist bend, and that bend (N,).

    With the wrist centre fixed, the elbow can only swivel: the forearm lies on
    a cone about the shoulder-to-wrist line whose half-angle the link lengths
    fix (law of cosines). The direction on that cone nearest the palm normal is
    the one to steer the redundant elbow towards.
    """
    shoulder_to_wrist = wrist - ARM_BASE[:3, 3] - np.array([0.0, 0.0, SHOULDER_HEIGHT])
    d = np.linalg.norm(shoulder_to_wrist, axis=1)
    s = shoulder_to_wrist / d[:, None]
    cos_cone = (FOREARM**2 + d**2 - UPPER_ARM**2) / (2 * FOREARM * d)
    cone = np.arccos(np.clip(cos_cone, -1, 1))
    across = normal - np.sum(normal * s, axis=1, keepdims=True) * s
    norm = np.linalg.norm(across, axis=1, keepdims=True)
    across = np.where(norm > 1e-9, across / np.maximum(norm, 1e-9), np.array([0.0, 0.0, 1.0]))
    forearm = np.cos(cone)[:, None] * s + np.sin(cone)[:, None] * across
    bend = np.abs(np.arccos(np.clip(np.sum(normal * s, axis=1), -1, 1)) - cone)
    return forearm, bend


def palm_pose(q_arm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World position (N, 3) and rotation (N, 3, 3) of the palm centre."""
    flange = forward_frames(q_arm, ARM_BASE)[:, 7]
    return flange[:, :3, :3] @ TOOL_IN_FLANGE + flange[:, :3, 3], flange[:, :3, :3]


def grasp_zones(palm_pos, palm_rot, object_pos, object_rot, radius, half_length, zones) -> np.ndarray:
    """(N, 2) bool: is the hand in the top zone, in the side zone (docs/envs.md)."""
    axis = object_rot[:, :, 2]
    axis = axis * np.where(axis[:, 2:3] < 0, -1.0, 1.0)  # the face pointing up is "top"
    normal, closing = palm_rot[:, :, 2], palm_rot[:, :, 0]
    rel = palm_pos - object_pos
    along = np.sum(rel * axis, axis=1)
    radial = rel - along[:, None] * axis
    dist = np.linalg.norm(radial, axis=1)
    cos_max = np.cos(zones.max_angle)
    top = (
        (np.sum(normal * -axis, axis=1) >= cos_max)
        & (dist <= zones.top_radius)
        & (along - half_length >= zones.top_gap[0])
        & (along - half_length <= zones.top_gap[1])
    )
    inward = -radial / np.maximum(dist, 1e-9)[:, None]
    band = np.maximum(half_length - zones.side_height_margin, 0.01)
    side = (
        (np.sum(normal * inward, axis=1) >= cos_max)
        & (np.abs(np.sum(closing * axis, axis=1)) <= np.sin(zones.max_angle))
        & (np.abs(along) <= band)
        & (dist - radius >= zones.side_gap[0])
        & (dist - radius <= zones.side_gap[1])
    )
    return np.stack([top, side], axis=1)


class LiftBatch:
    """N grasp-and-lift scenes stepped together, with a grasp skill in the slot."""

    def __init__(self, config: LiftEnvConfig | None = None, num_envs: int = 1, nthread: int | None = None, skill: GraspSkill | None = None):
        self.config = config or LiftEnvConfig()
        self.config.validate()
        c = self.config
        self.num_envs = n = num_envs
        self.lm: LiftModel = build_lift_model(c)
        m = self.lm.model
        self.models = [copy.copy(m) for _ in range(n)]
        self.nthread = max(1, min(nthread or os.cpu_count() or 1, n))
        self._datas = [mujoco.MjData(m) for _ in range(self.nthread)]
        self._scratch = mujoco.MjData(m)
        self._rollout = rollout.Rollout(nthread=self.nthread) if self.nthread > 1 else None
        self.nstate = mujoco.mj_stateSize(m, STATE_SPEC)
        self.ncontrol = mujoco.mj_stateSize(m, CONTROL_SPEC)
        self._qpos0, self._qvel0 = 1, 1 + m.nq
        self._force_columns = m.nu + 6 * self.lm.object_body + np.arange(3)
        self.hand_step = c.joint_speed * c.dt_fixed
        self.hand_lo, self.hand_hi = self.lm.hand_range[:, 0], self.lm.hand_range[:, 1]
        self.skill: GraspSkill = skill or ScriptedGraspSkill(self.lm.hand_range, c.hand_initial_targets, self.hand_step, n)
        self.target_step = c.target_speed * c.dt_fixed
        self.wrist_step = c.wrist_speed * c.dt_fixed
        self.ws_lo, self.ws_hi = np.asarray(c.workspace_low), np.asarray(c.workspace_high)
        self.q_home = self._home_pose()

        self.state = np.zeros((n, self.nstate))
        self.sensor = np.zeros((n, m.nsensordata))
        self.control = np.zeros((n, self.ncontrol))
        self.target = np.zeros((n, 3))
        self.pitch = np.zeros(n)
        self.yaw = np.zeros(n)
        self.q_cmd = np.zeros((n, 7))
        self.hand_targets = np.zeros((n, 8))
        self.phase = np.full(n, DONE)
        self.phase_step = np.zeros(n, np.int64)
        self.reach_steps = np.zeros(n, np.int64)
        self.step_count = np.zeros(n, np.int64)
        self.task_index = np.zeros(n, np.int64)
        self.activated = np.zeros(n, bool)
        self.correct = np.zeros(n, bool)
        self.activation_zones = np.zeros((n, 2), bool)
        self.lifted = np.zeros(n, bool)
        self.held = np.zeros((n, 6), bool)
        self.radius = np.ones(n) * 0.03
        self.half_length = np.ones(n) * 0.05
        self.mass = np.ones(n) * 0.1
        self.object_start = np.zeros((n, 3))
        self.test_pos = np.zeros((n, 3))
        self.test_quat = np.zeros((n, 4))
        self.scenes: list[LiftScene | None] = [None] * n
        self._palm_prev_pos = np.zeros((n, 3))
        self._palm_prev_quat = np.tile([1.0, 0, 0, 0], (n, 1))
        self._buf_state = np.zeros((n, c.substeps, self.nstate))
        self._buf_sensor = np.zeros((n, c.substeps, m.nsensordata))

    def _home_pose(self) -> np.ndarray:
        """The arm's joint angles at reset: palm at initial_target, palm down, yaw 0."""
        seed = np.array([[0.0, 0.6, 0.0, 1.6, 0.0, 0.0, 0.0]])
        target = np.asarray(self.config.initial_target, float)[None]
        q = solve_arm(seed, target, np.zeros(1), np.zeros(1), 200, self.config.ik_elbow_weight)
        error = np.linalg.norm(palm_pose(q)[0][0] - target[0])
        if error > 0.005:
            raise ConfigError(f"initial_target {self.config.initial_target} is out of the arm's reach (IK error {error * 100:.1f} cm)")
        return q[0]

    # ------------------------------------------------------------------ scenes
    def sample_scene(self, rng: np.random.Generator, seed: int | None = None, task: str | None = None) -> LiftScene:
        sp = self.config.spawn
        task = task or self.config.tasks[int(rng.integers(len(self.config.tasks)))]
        radius, half = rng.uniform(*sp.radius), rng.uniform(*sp.half_length)
        pos = [rng.uniform(*sp.x), rng.uniform(*sp.y), TABLE_TOP + half]
        quat = canonical(axis_angle_quat([0, 0, 1], rng.uniform(0, 2 * np.pi)))
        return LiftScene(task, [float(v) for v in pos], quat.tolist(), float(radius), float(half), float(rng.uniform(*sp.mass)), self.config.friction, seed)

    def reset(self, index: int, scene: LiftScene) -> None:
        scene.check()
        model = self.models[index]
        g, b = self.lm.object_geom, self.lm.object_body
        r, h, mass = scene.radius, scene.half_length, scene.mass
        model.geom_size[g] = [r, h, 0]
        model.geom_rbound[g] = np.hypot(r, h)
        model.geom_aabb[g] = [0, 0, 0, r, r, h]
        model.geom_friction[g, 0] = scene.friction
        model.body_mass[b] = mass
        side = mass * (3 * r * r + (2 * h) ** 2) / 12
        model.body_inertia[b] = [side, side, 0.5 * mass * r * r]

        d = self._scratch
        mujoco.mj_resetData(model, d)
        d.qpos[self.lm.arm_qpos] = self.q_home
        hand = np.clip(np.asarray(self.config.hand_initial_targets, float), self.hand_lo, self.hand_hi)
        d.qpos[self.lm.hand_qpos] = hand
        oq = self.lm.object_qpos
        d.qpos[oq : oq + 3] = scene.position
        d.qpos[oq + 3 : oq + 7] = np.asarray(scene.quat) / np.linalg.norm(scene.quat)
        d.ctrl[self.lm.arm_ctrl] = self.q_home
        d.ctrl[self.lm.hand_ctrl] = hand
        mujoco.mj_forward(model, d)
        mujoco.mj_getState(model, d, self.state[index], STATE_SPEC)
        self.sensor[index] = d.sensordata
        self.control[index] = 0.0
        self.control[index, : model.nu] = d.ctrl
        self.target[index] = self.config.initial_target
        self.pitch[index] = self.yaw[index] = 0.0
        self.q_cmd[index] = self.q_home
        self.hand_targets[index] = hand
        self.phase[index] = REACH
        self.phase_step[index] = self.reach_steps[index] = self.step_count[index] = 0
        self.task_index[index] = TASKS.index(scene.task)
        self.activated[index] = self.correct[index] = self.lifted[index] = False
        self.activation_zones[index] = False
        self.held[index] = False
        self.radius[index], self.half_length[index], self.mass[index] = r, h, mass
        self.object_start[index] = scene.position
        self.scenes[index] = scene
        pos, rot = palm_pose(self.q_home[None])
        self._palm_prev_pos[index] = pos[0]
        self._palm_prev_quat[index] = mat_to_quat(rot)[0]

    # ------------------------------------------------------------------- steps
    def step(self, actions: np.ndarray) -> LiftStepResult:
        c = self.config
        actions = np.asarray(actions)
        n = self.num_envs
        if actions.shape != (n, len(LIFT_BRANCHES)):
            raise ValueError(f"actions must have shape ({n}, {len(LIFT_BRANCHES)}), got {actions.shape}")
        if actions.min() < 0 or np.any(actions >= np.array(LIFT_BRANCHES)):
            raise ValueError(f"lift actions per branch must lie in [0, size) for sizes {LIFT_BRANCHES}")
        reach = self.phase == REACH
        activate = reach & (actions[:, 5] == 1)
        move = reach & ~activate
        if activate.any():
            self._activate(np.flatnonzero(activate))
        if move.any():
            mv = np.flatnonzero(move)
            self.target[mv] = np.clip(self.target[mv] + DIRECTION[actions[mv, :3]] * self.target_step, self.ws_lo, self.ws_hi)
            self.pitch[mv] = np.clip(self.pitch[mv] + DIRECTION[actions[mv, 3]] * self.wrist_step, *c.pitch_range)
            self.yaw[mv] = np.clip(self.yaw[mv] + DIRECTION[actions[mv, 4]] * self.wrist_step, -np.pi, np.pi)
        grasp = np.flatnonzero(self.phase == GRASP)
        if len(grasp):
            hand_actions = np.asarray(self.skill.act(self.hand_observation(grasp), grasp, self.phase_step[grasp] == 0))
            self.hand_targets[grasp] = apply_actions(self.hand_targets[grasp], hand_actions, self.hand_step, self.hand_lo, self.hand_hi)
        lift = self.phase == LIFT
        self.target[lift, 2] += c.lift_height / c.lift_steps
        self.q_cmd = solve_arm(self.q_cmd, self.target, self.pitch, self.yaw, c.ik_sweeps, c.ik_elbow_weight)
        self.control[:, self.lm.arm_ctrl] = self.q_cmd
        self.control[:, self.lm.hand_ctrl] = self.hand_targets
        self.control[:, self._force_columns] = 0.0
        test = np.flatnonzero(self.phase == TEST)
        if len(test):
            direction = self.phase_step[test] // c.force_test_decisions
            forces = self.mass[test, None] * GRAVITY * (FORCE_DIRECTIONS[direction] + np.array([0, 0, 1.0]))
            self.control[test[:, None], self._force_columns[None, :]] = forces

        palm_pos, palm_rot = self.palm()
        self._palm_prev_pos, self._palm_prev_quat = palm_pos, (mat_to_quat(palm_rot))
        self._run()
        self.step_count += 1
        return self._advance(reach & ~activate)

    def _activate(self, idx: np.ndarray) -> None:
        zones = self.zones()[idx]
        self.activated[idx] = True
        self.activation_zones[idx] = zones
        self.correct[idx] = zones[np.arange(len(idx)), self.task_index[idx]]
        self.phase[idx] = GRASP
        self.phase_step[idx] = 0

    def _advance(self, reached: np.ndarray) -> LiftStepResult:
        """Move each slot's phase on after a decision's physics; the episode outcomes."""
        c = self.config
        n = self.num_envs
        terminated = np.zeros(n, bool)
        truncated = np.zeros(n, bool)
        success = np.zeros(n, bool)
        pos, quat = self.object_pose()
        self.reach_steps[reached] += 1
        truncated |= (self.phase == REACH) & (self.reach_steps >= c.n_pos)
        in_phase = self.phase != REACH
        self.phase_step[in_phase] += 1

        finished_grasp = (self.phase == GRASP) & (self.phase_step >= c.n_grasp)
        self.phase[finished_grasp] = LIFT
        self.phase_step[finished_grasp] = 0

        test = np.flatnonzero(self.phase == TEST)
        K = c.force_test_decisions
        ends = test[self.phase_step[test] % K == 0]
        if len(ends):
            direction = self.phase_step[ends] // K - 1
            disp = np.linalg.norm(pos[ends] - self.test_pos[ends], axis=1)
            rot = quat_angle(quat[ends], self.test_quat[ends])
            kept = (disp <= c.hold_max_displacement) & (rot <= c.hold_max_rotation)
            kept &= np.where(direction > 0, self.held[ends, np.maximum(direction - 1, 0)], True)  # held through all so far
            self.held[ends, direction] = kept
            over = ends[direction == 5]
            self.phase[over] = DONE
            terminated[over] = True
            success[over] = self.correct[over] & self.lifted[over] & self.held[over].all(axis=1)

        finished_lift = (self.phase == LIFT) & (self.phase_step >= c.lift_steps)
        if finished_lift.any():
            fl = np.flatnonzero(finished_lift)
            self.lifted[fl] = pos[fl, 2] - self.object_start[fl, 2] >= c.lift_min
            self.test_pos[fl], self.test_quat[fl] = pos[fl], quat[fl]
            self.phase[fl] = TEST
            self.phase_step[fl] = 0

        fell = (pos[:, 2] < TABLE_TOP - 0.05) & (self.phase != DONE) & (self.phase != TEST)
        terminated |= fell
        self.phase[fell | truncated] = DONE
        obs = self.observe()
        extra = {"fell": fell}
        return LiftStepResult(obs, success.astype(np.float32), terminated, truncated & ~terminated, success, extra)

    def _run(self) -> None:
        control = np.ascontiguousarray(np.broadcast_to(self.control[:, None, :], (self.num_envs, self.config.substeps, self.ncontrol)))
        run = self._rollout.rollout if self._rollout is not None else rollout.rollout
        run(
            self.models, self._datas, self.state, control, control_spec=int(CONTROL_SPEC), skip_checks=True,
            nstep=self.config.substeps, state=self._buf_state, sensordata=self._buf_sensor,
        )
        self.state[:] = self._buf_state[:, -1]
        self.sensor[:] = self._buf_sensor[:, -1]

    # ------------------------------------------------------------- observation
    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        oq = self._qpos0 + self.lm.object_qpos
        return self.state[:, oq : oq + 3], self.state[:, oq + 3 : oq + 7]

    def object_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        """World linear velocity, and angular velocity in the object frame (free-joint qvel)."""
        ov = self._qvel0 + self.lm.object_qvel
        return self.state[:, ov : ov + 3], self.state[:, ov + 3 : ov + 6]

    def arm_angles(self) -> np.ndarray:
        return self.state[:, self._qpos0 + self.lm.arm_qpos]

    def palm(self) -> tuple[np.ndarray, np.ndarray]:
        return palm_pose(self.arm_angles())

    def zones(self) -> np.ndarray:
        palm_pos, palm_rot = self.palm()
        pos, quat = self.object_pose()
        return grasp_zones(palm_pos, palm_rot, pos, quat_to_mat(quat), self.radius, self.half_length, self.config.zones)

    def hand_observation(self, idx: np.ndarray) -> np.ndarray:
        """The hand stage's 38 values for slots `idx`, in each slot's palm frame."""
        palm_pos, palm_rot = self.palm()
        pos, quat = self.object_pose()
        vel, angvel = self.object_velocity()
        k = len(idx)
        half = np.stack([self.radius[idx], self.radius[idx], self.half_length[idx]], axis=1)
        return hand_observation(
            touch=self.sensor[idx][:, self.lm.touch_adr],
            joints=self.state[idx][:, self._qpos0 + self.lm.hand_qpos],
            forces=self.sensor[idx][:, self.lm.force_adr],
            joint_range=self.lm.hand_range,
            force_range=self.lm.force_range,
            palm_pos=palm_pos[idx],
            palm_rot=palm_rot[idx],
            palm_quat=(mat_to_quat(palm_rot[idx])),
            object_pos=pos[idx],
            object_quat=quat[idx],
            object_vel=vel[idx],
            object_angvel=angvel[idx],
            bbox_center=np.zeros((k, 3)),
            half_extents=half,
            type_index=np.full(k, CYLINDER_TYPE),
        )

    def observe(self) -> np.ndarray:
        """The paper's 36 values (section III-E.1), in the arm's base (world) frame."""
        n = self.num_envs
        c = self.config
        pos, quat = self.object_pose()
        vel, angvel = self.object_velocity()
        rot = quat_to_mat(quat)
        half = np.stack([self.radius, self.radius, self.half_length], axis=1)
        palm_pos, palm_rot = self.palm()
        palm_quat = (mat_to_quat(palm_rot))
        dq = quat_mul(palm_quat, quat_conj(self._palm_prev_quat))
        dq *= np.where(dq[:, :1] < 0, -1.0, 1.0)
        angle = 2 * np.arctan2(np.linalg.norm(dq[:, 1:], axis=1), dq[:, 0])
        axis = dq[:, 1:] / np.maximum(np.linalg.norm(dq[:, 1:], axis=1, keepdims=True), 1e-12)
        hand_angvel = axis * (angle / c.dt_fixed)[:, None]
        hand_vel = (palm_pos - self._palm_prev_pos) / c.dt_fixed
        pitch, yaw = pitch_yaw(palm_rot)
        obs = np.empty((n, LIFT_OBS_SIZE), np.float32)
        obs[:, 0:3] = np.clip((pos + np.einsum("nij,nj->ni", rot, half)) / WORLD_SCALE, -1, 1)
        obs[:, 3:6] = np.clip((pos - np.einsum("nij,nj->ni", rot, half)) / WORLD_SCALE, -1, 1)
        obs[:, 6:10] = canonical(quat)
        obs[:, 10:13] = np.clip(vel / VELOCITY_SCALE, -1, 1)
        obs[:, 13:16] = np.clip(np.einsum("nij,nj->ni", rot, angvel) / ANGULAR_SCALE, -1, 1)
        obs[:, 16] = yaw / np.pi
        obs[:, 17] = np.clip(pitch / (np.pi / 2), -1, 1)
        obs[:, 18:21] = np.clip(palm_pos / WORLD_SCALE, -1, 1)
        obs[:, 21:25] = palm_quat
        obs[:, 25:28] = np.clip(self.target / WORLD_SCALE, -1, 1)
        obs[:, 28:31] = np.clip(hand_vel / VELOCITY_SCALE, -1, 1)
        obs[:, 31:34] = np.clip(hand_angvel / ANGULAR_SCALE, -1, 1)
        obs[:, 34:36] = 0
        obs[np.arange(n), 34 + self.task_index] = 1
        return obs

    # --------------------------------------------------------------- rendering
    def load_into(self, index: int, data: mujoco.MjData) -> mujoco.MjModel:
        model = self.models[index]
        mujoco.mj_setState(model, data, self.state[index], STATE_SPEC)
        data.ctrl[:] = self.control[index, : model.nu]
        mujoco.mj_forward(model, data)
        return model

    def close(self) -> None:
        if self._rollout is not None:
            self._rollout.close()
            self._rollout = None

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

The arm is driven by CCD inverse kinematics (lift.geometry.solve_arm) towards
the IK target with the hand orientation given by pitch and yaw; its joints are
position servos, so the hand really moves through the scene and can collide.
The MuJoCo side (model copies, rollout, state save/restore) is batch.BatchSim's.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from vrdemo.config import ConfigError
from vrdemo.envs.actions import DIRECTION, apply_actions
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
from vrdemo.envs.hand.model import BARRETT_HAND
from vrdemo.envs.hand.sim import OBJECT_OBS_NAMES, hand_observation
from vrdemo.envs.lift.config import TASKS, LiftEnvConfig
from vrdemo.envs.lift.geometry import grasp_zones, palm_pose, pitch_yaw, solve_arm
from vrdemo.envs.lift.model import TABLE_TOP, LiftModel, build_lift_model
from vrdemo.envs.objects import PRIMITIVE_TYPES, size_cylinder
from vrdemo.envs.observation import group, index
from vrdemo.envs.scene_checks import check_scene_values
from vrdemo.envs.skill import GraspSkill, ScriptedGraspSkill

LIFT_OBS_SIZE = 36
LIFT_BRANCHES = (3, 3, 3, 3, 3, 2)
REACH, GRASP, LIFT, TEST, DONE = range(5)
PHASE_NAMES = ("reach", "grasp", "lift", "test", "done")
# Observation scales (value / scale, clipped to [-1, 1]); docs/envs.md lists them.
WORLD_SCALE = 1.0  # m, positions in the arm's base frame
VELOCITY_SCALE = 1.0  # m/s
ANGULAR_SCALE = 10.0  # rad/s
CONTROL_SPEC = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED
CYLINDER_TYPE = PRIMITIVE_TYPES.index("cylinder")

LIFT_OBS_NAMES = (
    OBJECT_OBS_NAMES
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
L_BBOX_P1 = group(LIFT_OBS_NAMES, "bbox.p1")
L_BBOX_P2 = group(LIFT_OBS_NAMES, "bbox.p2")
L_OBJECT_QUAT = group(LIFT_OBS_NAMES, "object.quat")
L_OBJECT_VEL = group(LIFT_OBS_NAMES, "object.vel")
L_OBJECT_ANGVEL = group(LIFT_OBS_NAMES, "object.angvel")
WRIST_YAW = index(LIFT_OBS_NAMES, "wrist.yaw")
WRIST_PITCH = index(LIFT_OBS_NAMES, "wrist.pitch")
EE_POS = group(LIFT_OBS_NAMES, "ee.pos")
EE_QUAT = group(LIFT_OBS_NAMES, "ee.quat")
IK_TARGET = group(LIFT_OBS_NAMES, "ik_target")
HAND_VEL = group(LIFT_OBS_NAMES, "hand.vel")
HAND_ANGVEL = group(LIFT_OBS_NAMES, "hand.angvel")
TASK = group(LIFT_OBS_NAMES, "task")


@dataclass
class LiftScene(SceneRecord):
    """One lift episode's initial scene: the task and the cylinder (world frame)."""

    task: str
    position: list[float]  # cylinder centre
    quat: list[float]  # (w, x, y, z); upright cylinders have a z-axis rotation only
    radius: float
    half_length: float
    mass: float
    friction: float
    seed: int | None = None

    def check(self) -> None:
        if self.task not in TASKS:
            raise ConfigError(f"scene: task must be one of {', '.join(TASKS)}, got {self.task!r}")
        check_scene_values(
            self.position,
            self.quat,
            {
                "radius": self.radius,
                "half_length": self.half_length,
                "mass": self.mass,
                "friction": self.friction,
            },
        )


class LiftBatch(BatchSim):
    """N grasp-and-lift scenes stepped together, with a grasp skill in the slot."""

    control_spec = CONTROL_SPEC
    scene_type = LiftScene
    state_fields = BatchSim.state_fields + (
        "target",
        "pitch",
        "yaw",
        "q_cmd",
        "hand_targets",
        "phase",
        "phase_step",
        "reach_steps",
        "task_index",
        "activated",
        "correct",
        "activation_zones",
        "lifted",
        "held",
        "radius",
        "half_length",
        "mass",
        "object_start",
        "test_pos",
        "test_quat",
        "_palm_prev_pos",
        "_palm_prev_quat",
    )

    def __init__(
        self,
        config: LiftEnvConfig | None = None,
        num_envs: int = 1,
        nthread: int | None = None,
        skill: GraspSkill | None = None,
    ):
        self.config = config or LiftEnvConfig()
        self.config.validate()
        c = self.config
        n = num_envs
        self.lm: LiftModel = build_lift_model(c)
        m = self.lm.model
        super().__init__(m, n, nthread, c.substeps)
        self._force_columns = m.nu + 6 * self.lm.object_body + np.arange(3)
        self.hand_step = c.joint_speed * c.dt_fixed
        self.hand_lo, self.hand_hi = self.lm.hand_range[:, 0], self.lm.hand_range[:, 1]
        self.skill: GraspSkill = skill or ScriptedGraspSkill(
            self.lm.hand_range, c.hand_initial_targets, self.hand_step, n
        )
        self.target_step = c.target_speed * c.dt_fixed
        self.wrist_step = c.wrist_speed * c.dt_fixed
        self.ws_lo, self.ws_hi = np.asarray(c.workspace_low), np.asarray(c.workspace_high)
        self.q_home = self._home_pose()

        self.target = np.zeros((n, 3))
        self.pitch = np.zeros(n)
        self.yaw = np.zeros(n)
        self.q_cmd = np.zeros((n, 7))
        self.hand_targets = np.zeros((n, BARRETT_HAND.num_joints))
        self.phase = np.full(n, DONE)
        self.phase_step = np.zeros(n, np.int64)
        self.reach_steps = np.zeros(n, np.int64)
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
        self._palm_prev_pos = np.zeros((n, 3))
        self._palm_prev_quat = np.tile([1.0, 0, 0, 0], (n, 1))

    def _home_pose(self) -> np.ndarray:
        """The arm's joint angles at reset: palm at initial_target, palm down, yaw 0."""
        seed = np.array([[0.0, 0.6, 0.0, 1.6, 0.0, 0.0, 0.0]])
        target = np.asarray(self.config.initial_target, float)[None]
        q = solve_arm(seed, target, np.zeros(1), np.zeros(1), 200, self.config.ik_elbow_weight)
        error = np.linalg.norm(palm_pose(q)[0][0] - target[0])
        if error > 0.005:
            raise ConfigError(
                f"initial_target {self.config.initial_target} is out of the arm's reach (IK error {error * 100:.1f} cm)"
            )
        return q[0]

    # ------------------------------------------------------------------ scenes
    def sample_scene(
        self, rng: np.random.Generator, seed: int | None = None, task: str | None = None
    ) -> LiftScene:
        sp = self.config.spawn
        task = task or self.config.tasks[int(rng.integers(len(self.config.tasks)))]
        radius, half = rng.uniform(*sp.radius), rng.uniform(*sp.half_length)
        pos = [rng.uniform(*sp.x), rng.uniform(*sp.y), TABLE_TOP + half]
        quat = canonical(axis_angle_quat([0, 0, 1], rng.uniform(0, 2 * np.pi)))
        return LiftScene(
            task,
            [float(v) for v in pos],
            quat.tolist(),
            float(radius),
            float(half),
            float(rng.uniform(*sp.mass)),
            self.config.friction,
            seed,
        )

    def reset(self, index: int, scene: LiftScene) -> None:
        scene.check()
        model = self.models[index]
        g, b = self.lm.object_geom, self.lm.object_body
        r, h, mass = scene.radius, scene.half_length, scene.mass
        size_cylinder(model, g, b, r, h, mass)
        model.geom_friction[g, 0] = scene.friction
        model.body_mass[b] = mass

        d = self._slot_data(index)
        d.qpos[self.lm.arm_qpos] = self.q_home
        hand = np.clip(np.asarray(self.config.hand_initial_targets, float), self.hand_lo, self.hand_hi)
        d.qpos[self.lm.hand_qpos] = hand
        self._place_free_body(d, self.lm.object_qpos, scene.position, scene.quat)
        d.ctrl[self.lm.arm_ctrl] = self.q_home
        d.ctrl[self.lm.hand_ctrl] = hand
        self._start_slot(index, d, scene)
        self.target[index] = self.config.initial_target
        self.pitch[index] = self.yaw[index] = 0.0
        self.q_cmd[index] = self.q_home
        self.hand_targets[index] = hand
        self.phase[index] = REACH
        self.phase_step[index] = self.reach_steps[index] = 0
        self.task_index[index] = TASKS.index(scene.task)
        self.activated[index] = self.correct[index] = self.lifted[index] = False
        self.activation_zones[index] = False
        self.held[index] = False
        self.radius[index], self.half_length[index], self.mass[index] = r, h, mass
        self.object_start[index] = scene.position
        pos, rot = palm_pose(self.q_home[None])
        self._palm_prev_pos[index] = pos[0]
        self._palm_prev_quat[index] = mat_to_quat(rot)[0]

    # ------------------------------------------------------------------- steps
    def step(self, actions: np.ndarray) -> StepResult:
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
            self.target[mv] = np.clip(
                self.target[mv] + DIRECTION[actions[mv, :3]] * self.target_step, self.ws_lo, self.ws_hi
            )
            self.pitch[mv] = np.clip(
                self.pitch[mv] + DIRECTION[actions[mv, 3]] * self.wrist_step, *c.pitch_range
            )
            self.yaw[mv] = np.clip(self.yaw[mv] + DIRECTION[actions[mv, 4]] * self.wrist_step, -np.pi, np.pi)
        grasp = np.flatnonzero(self.phase == GRASP)
        if len(grasp):
            hand_actions = np.asarray(
                self.skill.act(self.hand_observation(grasp), grasp, self.phase_step[grasp] == 0)
            )
            self.hand_targets[grasp] = apply_actions(
                self.hand_targets[grasp], hand_actions, self.hand_step, self.hand_lo, self.hand_hi
            )
        lift = self.phase == LIFT
        self.target[lift, 2] += c.lift_height / c.lift_steps
        self.q_cmd = solve_arm(self.q_cmd, self.target, self.pitch, self.yaw, c.ik_sweeps, c.ik_elbow_weight)
        self.control[:, self.lm.arm_ctrl] = self.q_cmd
        self.control[:, self.lm.hand_ctrl] = self.hand_targets
        self.control[:, self._force_columns] = 0.0
        test = np.flatnonzero(self.phase == TEST)
        if len(test):
            direction = self.phase_step[test] // c.force_test_decisions
            forces = pushing_forces(self.mass[test], direction)
            self.control[test[:, None], self._force_columns[None, :]] = forces

        palm_pos, palm_rot = self.palm()
        self._palm_prev_pos, self._palm_prev_quat = palm_pos, (mat_to_quat(palm_rot))
        self._simulate_decision()
        return self._advance(reach & ~activate)

    def _activate(self, idx: np.ndarray) -> None:
        zones = self.zones()[idx]
        self.activated[idx] = True
        self.activation_zones[idx] = zones
        self.correct[idx] = zones[np.arange(len(idx)), self.task_index[idx]]
        self.phase[idx] = GRASP
        self.phase_step[idx] = 0

    def _advance(self, reached: np.ndarray) -> StepResult:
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
            kept = stays(
                pos[ends],
                quat[ends],
                self.test_pos[ends],
                self.test_quat[ends],
                c.force_test,
            )
            kept &= np.where(
                direction > 0, self.held[ends, np.maximum(direction - 1, 0)], True
            )  # held through all so far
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
        return StepResult(
            obs,
            success.astype(np.float32),
            terminated,
            truncated & ~terminated,
            success,
            self.held.copy(),
            extra,
        )

    # ------------------------------------------------------------- observation
    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.free_body_pose(self.lm.object_qpos)

    def object_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        """World linear velocity, and angular velocity in the object frame (free-joint qvel)."""
        return self.free_body_velocity(self.lm.object_qvel)

    def arm_angles(self) -> np.ndarray:
        return self.state[:, self._qpos0 + self.lm.arm_qpos]

    def palm(self) -> tuple[np.ndarray, np.ndarray]:
        return palm_pose(self.arm_angles())

    def zones(self) -> np.ndarray:
        palm_pos, palm_rot = self.palm()
        pos, quat = self.object_pose()
        return grasp_zones(
            palm_pos, palm_rot, pos, quat_to_mat(quat), self.radius, self.half_length, self.config.zones
        )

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
        palm_quat = mat_to_quat(palm_rot)
        dq = quat_mul(palm_quat, quat_conj(self._palm_prev_quat))
        dq *= np.where(dq[:, :1] < 0, -1.0, 1.0)
        angle = 2 * np.arctan2(np.linalg.norm(dq[:, 1:], axis=1), dq[:, 0])
        axis = dq[:, 1:] / np.maximum(np.linalg.norm(dq[:, 1:], axis=1, keepdims=True), 1e-12)
        hand_angvel = axis * (angle / c.dt_fixed)[:, None]
        hand_vel = (palm_pos - self._palm_prev_pos) / c.dt_fixed
        pitch, yaw = pitch_yaw(palm_rot)
        obs = np.empty((n, LIFT_OBS_SIZE), np.float32)
        obs[:, L_BBOX_P1] = np.clip((pos + np.einsum("nij,nj->ni", rot, half)) / WORLD_SCALE, -1, 1)
        obs[:, L_BBOX_P2] = np.clip((pos - np.einsum("nij,nj->ni", rot, half)) / WORLD_SCALE, -1, 1)
        obs[:, L_OBJECT_QUAT] = canonical(quat)
        obs[:, L_OBJECT_VEL] = np.clip(vel / VELOCITY_SCALE, -1, 1)
        obs[:, L_OBJECT_ANGVEL] = np.clip(np.einsum("nij,nj->ni", rot, angvel) / ANGULAR_SCALE, -1, 1)
        obs[:, WRIST_YAW] = yaw / np.pi
        obs[:, WRIST_PITCH] = np.clip(pitch / (np.pi / 2), -1, 1)
        obs[:, EE_POS] = np.clip(palm_pos / WORLD_SCALE, -1, 1)
        obs[:, EE_QUAT] = palm_quat
        obs[:, IK_TARGET] = np.clip(self.target / WORLD_SCALE, -1, 1)
        obs[:, HAND_VEL] = np.clip(hand_vel / VELOCITY_SCALE, -1, 1)
        obs[:, HAND_ANGVEL] = np.clip(hand_angvel / ANGULAR_SCALE, -1, 1)
        obs[:, TASK] = 0
        obs[np.arange(n), TASK.start + self.task_index] = 1
        return obs

    # ------------------------------------------------------------------ resume
    def get_state(self) -> dict:
        """BatchSim's, and the grasp skill's memory where it keeps one (a trained hand policy's LSTM and generator)."""
        state = super().get_state()
        state["skill"] = self.skill.get_state() if hasattr(self.skill, "get_state") else {}
        return state

    def set_state(self, saved: dict) -> None:
        super().set_state(saved)
        if hasattr(self.skill, "set_state") and saved.get("skill"):
            self.skill.set_state(saved["skill"])

"""The scripted operator, lift stage: controller logs of the scripted reach expert.

As for the hand stage (hand.py): the reach expert (with the scripted grasp skill
in the slot) runs closed loop through what the Quest logs. Each decision the
operator holds the controller a step and a half ahead of the IK target along
the axes the expert wants to move (inside the dead band where it wants to
stay), pushes the thumbstick for pitch and yaw, and presses A to grasp; the
robot follows the logged frames through ingest's resampling and controller
mapping. Frames come at 72 Hz with jitter, sub-millimetre tracking noise and
dropouts. Both the vrdemo JSON Lines format and oculus_reader's logcat stream
(with its sidecar header) can be written.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from vrdemo.envs.actions import DIRECTION, discretize
from vrdemo.envs.commands import stick_actions, stick_for
from vrdemo.envs.lift.config import LiftEnvConfig
from vrdemo.envs.lift.expert import LiftExpert
from vrdemo.envs.lift.sim import REACH, LiftBatch
from vrdemo.envs.stages import LIFT
from vrdemo.ingest.controller import ControllerConfig, controller_targets, tracking_from_robot
from vrdemo.readers import write_jsonl
from vrdemo.readers.logcat import TAG
from vrdemo.synth.hand import DEVICE, OPERATOR
from vrdemo.synth.timing import frame_clock

LEAD = 1.5  # steps the controller is held ahead of the target on a moving axis
NOISE = 0.0003  # m
ORIGIN = np.array(
    [0.12, 1.05, -0.32]
)  # where the operator holds the controller at the start (tracking frame)
TAIL_AFTER_GRASP = 0.4  # s of frames logged after the grasp button goes down


class ControllerOperator:
    def __init__(
        self,
        rng: np.random.Generator,
        start_target: np.ndarray,
        config: ControllerConfig,
        max_decisions: int,
        dt: float,
    ):
        self.rng = rng
        self.start_target = start_target
        self.config = config
        self.clock = frame_clock(rng, max_decisions, dt, tail=0.0)
        n = len(self.clock.times)
        self.position = np.full((n, 3), np.nan)
        self.stick = np.zeros((n, 2))
        self.grasp = np.zeros(n, bool)
        self.step = 0.0  # the IK target's step (m), set by the caller

    def log_frames(self, decision: int, target: np.ndarray, actions: np.ndarray) -> None:
        idx = np.flatnonzero(self.clock.decision == decision)
        if len(idx) == 0:
            return
        wanted = target + LEAD * DIRECTION[actions[:3]] * self.step
        tracking = tracking_from_robot(wanted[None], ORIGIN, self.start_target, self.config)[0]
        noisy = tracking + self.rng.normal(0, NOISE, (len(idx), 3))
        if decision == 0:
            noisy[0] = ORIGIN  # the first frame defines where the controller starts
        self.position[idx] = np.round(noisy, 5)
        self.stick[idx] = np.round(
            stick_for(np.array([actions[3]]), np.array([actions[4]]))
            + self.rng.normal(0, 0.02, (len(idx), 2)),
            4,
        )
        self.grasp[idx] = actions[5] == 1

    def decision_command(self, decision: int, dt: float) -> tuple[np.ndarray, int, int, bool]:
        t_k = self.clock.times[0] + decision * dt
        usable = np.flatnonzero(
            self.clock.tracked & (self.clock.times <= t_k + 1e-9) & ~np.isnan(self.position[:, 0])
        )
        i = usable[-1]
        origin = self.position[np.flatnonzero(self.clock.tracked & ~np.isnan(self.position[:, 0]))[0]]
        target = controller_targets(self.position[i][None], origin, self.start_target, self.config)[0]
        pitch, yaw = stick_actions(self.stick[i][None], self.config.stick_dead_zone)
        return target, int(pitch[0]), int(yaw[0]), bool(self.grasp[i])

    def logged(self) -> np.ndarray:
        """Indices of the frames logged (up to the tail after the grasp)."""
        written = ~np.isnan(self.position[:, 0])
        return np.flatnonzero(written)


def _quat_wobble(rng, t):
    angle = 0.05 * np.sin(0.9 * t)
    return (
        np.stack([np.sin(angle / 2) * 0.3, np.sin(angle / 2), np.zeros_like(t), np.cos(angle / 2)], axis=1)
        / np.sqrt((np.sin(angle / 2) * 0.3) ** 2 + np.sin(angle / 2) ** 2 + np.cos(angle / 2) ** 2)[:, None]
    )


def synth_lift_logs(
    out: Path, per_task: int = 15, seed: int = 0, batch_size: int = 16, logcat_every: int = 5, progress=None
) -> list[Path]:
    """Write `per_task` successful lift recordings per task into `out`; every
    `logcat_every`-th one as an oculus_reader logcat stream, the rest as JSON Lines."""
    config = LiftEnvConfig()
    controller = ControllerConfig()
    start_target = np.asarray(config.initial_target, float)
    rng = np.random.default_rng(seed)
    batch = LiftBatch(config, num_envs=batch_size)
    written = {"top": 0, "side": 0}
    paths: list[Path] = []
    attempt = 0
    dt = config.dt_fixed
    try:
        while min(written.values()) < per_task:
            scenes = [
                batch.sample_scene(rng, seed=int(rng.integers(2**31)), task=("top", "side")[i % 2])
                for i in range(batch_size)
            ]
            for i, scene in enumerate(scenes):
                batch.reset(i, scene)
            operators = [
                ControllerOperator(
                    np.random.default_rng([seed, attempt, i]), start_target, controller, config.n_pos, dt
                )
                for i in range(batch_size)
            ]
            for op in operators:
                op.step = batch.target_step
            attempt += 1
            expert = LiftExpert(batch_size)
            grasped_at = np.full(batch_size, -1)
            over = np.zeros(batch_size, bool)
            success = np.zeros(batch_size, bool)
            for k in range(config.max_decisions):
                intended = expert.act(batch)
                if k == 0:
                    intended[:] = 0  # the operator starts still
                actions = np.zeros((batch_size, 6), np.int64)
                for i, op in enumerate(operators):
                    if batch.phase[i] != REACH or grasped_at[i] >= 0:
                        if grasped_at[i] >= 0:
                            op.log_frames(k, batch.target[i], np.array([0, 0, 0, 0, 0, 1]))
                        continue
                    op.log_frames(k, batch.target[i], intended[i])
                    target, pitch, yaw, grasp = op.decision_command(k, dt)
                    actions[i, :3] = discretize(target, batch.target[i], batch.target_step)
                    actions[i, 3:5] = pitch, yaw
                    actions[i, 5] = int(grasp)
                    if grasp:
                        grasped_at[i] = k
                result = batch.step(actions)
                ended = (result.terminated | result.truncated) & ~over
                success[ended] = result.success[ended]
                over |= ended
                if over.all():
                    break
            for i, op in enumerate(operators):
                task = scenes[i].task
                if not success[i] or written[task] >= per_task:
                    continue
                name = f"lift_{task}_{written[task]:02d}"
                keep = op.logged()
                keep = keep[op.clock.times[keep] <= op.clock.times[0] + grasped_at[i] * dt + TAIL_AFTER_GRASP]
                header = {
                    "stage": LIFT.name,
                    "input": LIFT.operator_input,
                    "device": DEVICE,
                    "operator": OPERATOR,
                    "hand": "right",
                    "controller_frame": "tracking_origin",
                    "episode": name,
                    "recorded_at": "2026-12-12T00:00:00Z",
                    "scene": scenes[i].to_dict(),
                }
                index = written["top"] + written["side"]
                if logcat_every and index % logcat_every == logcat_every - 1:
                    paths.append(_write_logcat(out / f"{name}.logcat", header, op, keep))
                else:
                    paths.append(_write_jsonl(out / f"{name}.jsonl", header, op, keep))
                written[task] += 1
                if progress is not None:
                    progress(1)
    finally:
        batch.close()
    return paths


def _write_jsonl(path: Path, header: dict, op: ControllerOperator, keep: np.ndarray) -> Path:
    quats = _quat_wobble(op.rng, op.clock.times[keep])
    frames = []
    for j, i in enumerate(keep):
        frames.append(
            {
                "t": round(float(op.clock.times[i]), 6),
                "pose": [*op.position[i].tolist(), *np.round(quats[j], 6).tolist()],
                "tracked": bool(op.clock.tracked[i]),
                "buttons": {
                    "primary": bool(op.grasp[i]),
                    "secondary": False,
                    "trigger": False,
                    "grip": False,
                    "stick": False,
                },
                "trigger": 0.0,
                "grip": 0.0,
                "thumbstick": op.stick[i].tolist(),
            }
        )
    return write_jsonl(path, header, frames)


def logcat_clock(t: float) -> str:
    """HH:MM:SS.mmm of logcat's threadtime prefix; rounded to whole milliseconds first, so 59.9996 s
    becomes the next minute rather than second 60."""
    ms = int(round(t * 1000))
    return f"{ms // 3_600_000 % 24:02d}:{ms // 60_000 % 60:02d}:{ms // 1000 % 60:02d}.{ms % 1000:03d}"


def _write_logcat(path: Path, header: dict, op: ControllerOperator, keep: np.ndarray) -> Path:
    """oculus_reader's stream (newer build: with a device-time field), untracked frames left out."""
    from vrdemo.envs.geometry import quat_to_mat

    path.parent.mkdir(parents=True, exist_ok=True)
    quats = _quat_wobble(op.rng, op.clock.times[keep])
    lines = ["--------- beginning of main"]
    for j, i in enumerate(keep):
        if not op.clock.tracked[i]:
            continue
        x, y, z, w = quats[j]
        matrix = np.eye(4)
        matrix[:3, :3] = quat_to_mat(np.array([w, x, y, z]))
        matrix[:3, 3] = op.position[i]
        left = np.eye(4)
        left[:3, 3] = [-0.2, 1.0, -0.3]
        buttons = ["A"] if op.grasp[i] else []
        sx, sy = op.stick[i]
        fields = ",".join(
            [
                "R",
                *buttons,
                f"rightJS {sx:.4f} {sy:.4f}",
                "rightTrig 0.0",
                "rightGrip 0.0",
                "L",
                "leftJS 0.0 0.0",
                "leftTrig 0.0",
                "leftGrip 0.0",
            ]
        )
        t = op.clock.times[i]
        stamp = f"12-12 {logcat_clock(t)}"
        r = " ".join(f"{v:.5f}" for v in matrix.ravel())
        lw = " ".join(f"{v:.5f}" for v in left.ravel())
        lines.append(f"{stamp}  4321  4390 I {TAG}: r:{r} |l:{lw} &{fields}&ts:{int(round(t * 1e9))}")
    tmp = path.with_name("." + path.name + ".part")
    tmp.write_text("\n".join(lines) + "\n")
    side = path.with_name(path.stem + ".header.json")
    side.write_text(json.dumps(header, indent=1) + "\n")
    tmp.replace(path)
    return path

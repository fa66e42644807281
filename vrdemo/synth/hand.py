"""The scripted operator, hand stage: hand-tracking logs of the scripted grasp expert.

It runs the hand stage's expert closed loop, as a person in the headset would
demonstrate: each decision the expert picks the joint angles it wants, the
operator's hand takes a pose that retargets to them (the inverse of the
retargeting: features -> a human hand, human_hand.py), the Quest logs that hand
at 72 Hz with jitter, tracking noise and dropouts, and the robot follows the
logged frames through ingest's own resampling, retargeting and discretization.
So what ingest later replays is exactly what the operator saw; only episodes
the operator completed are kept (the paper's demonstrations all succeeded).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from dataclasses import asdict
from pathlib import Path

import numpy as np

from vrdemo.envs.actions import discretize
from vrdemo.envs.geometry import axis_angle_quat, quat_to_mat
from vrdemo.envs.hand.config import HandEnvConfig
from vrdemo.envs.hand.expert import HandExpert
from vrdemo.envs.hand.model import BARRETT_HAND
from vrdemo.envs.hand.sim import HandBatch
from vrdemo.envs.stages import HAND
from vrdemo.ingest.human_hand import joint_orientations, joints_in_hand_frame, place
from vrdemo.ingest.pipeline import IngestConfig, demonstrations
from vrdemo.ingest.replay import replay_hand
from vrdemo.ingest.retarget import HandRetargeter, RetargetConfig, hand_features, smooth
from vrdemo.readers import read_log, write_jsonl
from vrdemo.readers.skeletons import canonical_positions, from_canonical
from vrdemo.synth.human import GraspPlan, HandAnatomy
from vrdemo.synth.timing import frame_clock

OPERATOR = "scripted"
DEVICE = "Meta Quest 3 (scripted operator, vrdemo synth)"
# The scripted operator's own calibration (ranges it moves through), logged in its headers.
CALIBRATION = {"index_mcp": [0.05, 1.35], "middle_mcp": [0.05, 1.35], "thumb_mcp": [0.0, 0.85]}
# Right hand, palm down, fingers forward (-Z), in OpenXR's frame: hand x -> -Z, y -> +Y, z -> +X.
HAND_BASE = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
WRIST = np.array([0.15, 1.0, -0.35])
RIGID_NOISE = 0.0015  # m, whole-hand tracking jitter
JOINT_NOISE = 0.0004  # m, per joint
DECIMALS = 5  # 10 micrometres


class HandOperator:
    """Turns wanted robot joint angles into logged human hands for one recording.

    Without a retargeter it logs only hands given in their own frame (`log_hand`)."""

    def __init__(
        self,
        rng: np.random.Generator,
        skeleton: str,
        retargeter: HandRetargeter | None,
        decisions: int,
        dt: float,
    ):
        self.rng = rng
        self.skeleton = skeleton
        self.coordinates = "unity" if skeleton == "ovr24" else "openxr"
        self.retargeter = retargeter
        self.clock = frame_clock(rng, decisions, dt)
        self.positions: list[np.ndarray | None] = [None] * len(self.clock.times)
        self.wobble_axis = rng.normal(size=3)
        self.smoothed: np.ndarray | None = None
        self.phase = rng.uniform(0, 2 * np.pi)

    def _pose(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        angle = 0.08 * np.sin(1.3 * (times - times[0]) + self.phase)
        wobble = quat_to_mat(axis_angle_quat(self.wobble_axis, angle))
        rotation = wobble @ HAND_BASE
        wrist = WRIST + 0.02 * np.stack(
            [np.sin(0.7 * times), np.sin(0.5 * times + 1), np.cos(0.6 * times)], axis=1
        )
        return rotation, wrist

    def log_frames(self, decision: int, theta: np.ndarray, and_later: bool = False) -> None:
        """Log the frames whose content is for `decision` (and, with and_later, every later one) with a hand wanting `theta`."""
        idx = np.flatnonzero(
            (self.clock.decision >= decision) if and_later else (self.clock.decision == decision)
        )
        if len(idx) == 0:
            return
        assert self.retargeter is not None, "wanted joint angles need a retargeter to invert"
        features = np.repeat(self.retargeter.features(theta[None]), len(idx), axis=0)
        self.log_hand(idx, joints_in_hand_frame(features, "right"))

    def log_hand(self, idx: np.ndarray, hand_frame_joints: dict[str, np.ndarray]) -> None:
        """Log frames `idx` of a right hand given in its own frame: placed by the wrist's motion, tracked with noise."""
        rotation, wrist = self._pose(self.clock.times[idx])
        joints = place(hand_frame_joints, rotation, wrist)
        rigid = self.rng.normal(0, RIGID_NOISE, (len(idx), 1, 3))
        layout = from_canonical(joints, self.skeleton, "openxr")
        layout = layout + rigid + self.rng.normal(0, JOINT_NOISE, layout.shape)
        if self.coordinates == "unity":
            layout = layout * np.array([1.0, 1.0, -1.0])
        layout = np.round(layout, DECIMALS)
        for j, i in enumerate(idx):
            self.positions[i] = layout[j]

    def decision_theta(self, decision: int, dt: float) -> np.ndarray:
        """What ingest will retarget for `decision`: the latest tracked logged frame at or before it."""
        t_k = self.clock.times[0] + decision * dt
        usable = np.flatnonzero(
            self.clock.tracked
            & (self.clock.times <= t_k + 1e-9)
            & np.array([p is not None for p in self.positions])
        )
        frame = self.positions[usable[-1]][None]
        joints = canonical_positions(frame, self.skeleton, self.coordinates)
        assert self.retargeter is not None, "what ingest reads needs a retargeter"
        theta = self.retargeter.theta(hand_features(joints, "right"))[0]
        self.smoothed = smooth(self.smoothed, theta, self.retargeter.config.smoothing)
        return self.smoothed

    def frames(self) -> list[dict]:
        return self.records(np.arange(len(self.clock.times)))

    def records(self, idx: np.ndarray) -> list[dict]:
        """The raw-log frame records of frames `idx` (those logged so far), in order."""
        out = []
        for i in idx:
            t, tracked, pos = self.clock.times[i], self.clock.tracked[i], self.positions[i]
            if pos is None:
                continue
            openxr = pos * np.array([1.0, 1.0, -1.0]) if self.coordinates == "unity" else pos
            rotation, _ = self._pose(np.array([t]))
            back = rotation[0][:, 1]
            quats = joint_orientations(openxr[None], back[None])[0]
            if self.coordinates == "unity":
                quats = quats * np.array([-1.0, -1.0, 1.0, 1.0])
            joints = np.concatenate([pos, quats], axis=1)
            joints[:, 3:] /= np.linalg.norm(joints[:, 3:], axis=1, keepdims=True)
            joints[:, 3:] = np.round(joints[:, 3:], 5)
            out.append({"t": round(float(t), 6), "joints": joints.tolist(), "tracked": bool(tracked)})
        return out


def synth_hand_logs(
    out: Path,
    per_object: int = 5,
    seed: int = 0,
    batch_size: int = 12,
    progress=None,
    config: HandEnvConfig | None = None,
    kinds: list[str] | None = None,
    attempts: dict[str, int] | None = None,
) -> list[Path]:
    """Write `per_object` successful hand-stage recordings per object type into `out`: of every
    kind of `config` (the default env), or of `kinds` only. `attempts`, if given, is filled with the
    recordings made per kind, the failed ones included (what the operator's time paid for)."""
    config = config or HandEnvConfig()
    retargeter = HandRetargeter(RetargetConfig(), calibration=CALIBRATION)
    skeletons = ("openxr26", "webxr25", "ovr24")
    rng = np.random.default_rng(seed)
    batch = HandBatch(config, num_envs=batch_size)
    kinds = kinds or [k.name for k in batch.hm.kinds]
    chosen = kinds if len(kinds) < len(batch.hm.kinds) else None
    written: dict[str, int] = {k: 0 for k in kinds}
    paths: list[Path] = []
    attempt = 0
    try:
        while min(written.values()) < per_object:
            scenes = []
            for i in range(batch_size):
                kind = None if chosen is None else chosen[int(rng.integers(len(chosen)))]
                scene = batch.sample_scene(rng, seed=int(rng.integers(2**31)), kind=kind)
                scenes.append(scene)
                batch.reset(i, scene)
            operators = [
                HandOperator(
                    np.random.default_rng([seed, attempt, i]),
                    skeletons[(attempt * batch_size + i) % 3],
                    retargeter,
                    config.n_grasp,
                    config.dt_fixed,
                )
                for i in range(batch_size)
            ]
            attempt += 1
            expert = HandExpert.for_batch(batch)
            obs = batch.observe()
            for k in range(config.n_grasp):
                wanted = expert.desired(obs)
                theta = np.zeros((batch_size, BARRETT_HAND.num_joints))
                for i, op in enumerate(operators):
                    op.log_frames(k, wanted[i])
                    theta[i] = op.decision_theta(k, config.dt_fixed)
                result = batch.step(discretize(theta, batch.targets, batch.step_size))
                obs = result.obs
            for i, op in enumerate(operators):
                op.log_frames(
                    config.n_grasp, wanted[i], and_later=True
                )  # the hand holds its last pose in the tail
            for i, op in enumerate(operators):
                kind = scenes[i].kind
                if written[kind] >= per_object:
                    continue
                if attempts is not None:
                    attempts[kind] = attempts.get(kind, 0) + 1
                if not result.success[i]:
                    continue
                name = f"hand_{kind}_{written[kind]:02d}"
                header = {
                    "stage": HAND.name,
                    "input": HAND.operator_input,
                    "device": DEVICE,
                    "operator": OPERATOR,
                    "hand": "right",
                    "skeleton": op.skeleton,
                    "coordinates": op.coordinates,
                    "episode": name,
                    "recorded_at": "2026-12-12T00:00:00Z",
                    "scene": scenes[i].to_dict(),
                    "calibration": CALIBRATION,
                }
                paths.append(write_jsonl(out / f"{name}.jsonl", header, op.frames()))
                written[kind] += 1
                if progress is not None:
                    progress(1)
    finally:
        batch.close()
    return paths


HUMAN_DEVICE = "Meta Quest 3 (human-like operator, vrdemo synth)"


def synth_human_hand_logs(
    out: Path,
    per_object: int = 5,
    seed: int = 0,
    batch_size: int = 12,
    operators: int = 4,
    progress=None,
    config: HandEnvConfig | None = None,
    kinds: list[str] | None = None,
) -> tuple[list[Path], dict[str, list[int]]]:
    """Write `per_object` recordings per object type of the human-like operator (human.py) whose replay holds the object.

    `operators` people, each with a hand of their own, take turns. Their logs name
    the anatomical retargeting (`retarget_method`), which ingest then applies to a
    hand that was never shaped by it; success is ingest's own replay. Every kind of
    `config` (the default env), or `kinds` only. Returns the paths and, per object
    type, [recordings made, whose replay held the object].
    """
    config = config or HandEnvConfig()
    ingest_config = IngestConfig(hand_env=config)
    skeletons = ("openxr26", "webxr25", "ovr24")
    rng = np.random.default_rng(seed)
    people = [HandAnatomy.draw(np.random.default_rng([seed, 1000 + k])) for k in range(operators)]
    batch = HandBatch(config, num_envs=batch_size)
    kinds = kinds or [k.name for k in batch.hm.kinds]
    chosen = kinds if len(kinds) < len(batch.hm.kinds) else None
    written: dict[str, int] = {k: 0 for k in kinds}
    paths: list[Path] = []
    made = 0
    held: dict[str, list[int]] = {k: [0, 0] for k in kinds}
    out.mkdir(parents=True, exist_ok=True)
    aside = Path(tempfile.mkdtemp(dir=out, prefix=".human-"))
    try:
        while min(written.values()) < per_object:
            drafts = []
            for i in range(batch_size):
                kind = None if chosen is None else chosen[int(rng.integers(len(chosen)))]
                scene = batch.sample_scene(rng, seed=int(rng.integers(2**31)), kind=kind)
                batch.reset(i, scene)
                wanted_spread, _ = HandExpert.preshape(batch.observe()[i : i + 1])
                person = made % operators
                op_rng = np.random.default_rng([seed, made])
                plan = GraspPlan.draw(op_rng, float(wanted_spread[0]), scene.kind)
                op = HandOperator(op_rng, skeletons[made % 3], None, config.n_grasp, config.dt_fixed)
                t = op.clock.times - op.clock.times[0]
                anatomy = people[person]
                op.log_hand(np.arange(len(t)), plan.joints(anatomy, t))
                header = {
                    "stage": HAND.name,
                    "input": HAND.operator_input,
                    "device": HUMAN_DEVICE,
                    "operator": f"human{person + 1:02d}",
                    "hand": "right",
                    "skeleton": op.skeleton,
                    "coordinates": op.coordinates,
                    "episode": f"draft{made:05d}",
                    "recorded_at": "2026-12-16T00:00:00Z",
                    "scene": scene.to_dict(),
                    "retarget_method": "anatomical",
                    "operator_anatomy": asdict(anatomy),
                    "grasp_plan": asdict(plan),
                }
                drafts.append(write_jsonl(aside / f"draft{made:05d}.jsonl", header, op.frames()))
                made += 1
            logs = [read_log(p) for p in drafts]
            episodes = replay_hand(demonstrations(logs, HAND.name, ingest_config), ingest_config.hand_env)
            for path, log, ep in zip(drafts, logs, episodes):
                kind = log.header.scene["kind"]
                held[kind][0] += 1
                held[kind][1] += int(ep.success)
                if not ep.success or written[kind] >= per_object:
                    continue
                name = f"hand_human_{kind}_{written[kind]:02d}"
                lines = path.read_text().split("\n", 1)
                header = json.loads(lines[0])
                header["episode"] = name
                (aside / f"{name}.jsonl").write_text(
                    json.dumps(header, separators=(",", ":")) + "\n" + lines[1]
                )
                os.replace(aside / f"{name}.jsonl", out / f"{name}.jsonl")
                paths.append(out / f"{name}.jsonl")
                written[kind] += 1
                if progress is not None:
                    progress(1)
    finally:
        batch.close()
        shutil.rmtree(aside, ignore_errors=True)
    return paths, held

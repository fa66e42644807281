"""Raw logs of the anatomical hand model (vrdemo/synth/human.py): model poses, never real hands.

Tests that need a hand a person could make, but not the corpus of real hands
(tests/corpus.py, deselected by default), use these: the human-like operator's
hand (`HandAnatomy`, an adult hand's defaults) in the calibration poses or closing
on an object, laid out for a tracker's skeleton and placed palm down as the
scripted operator places its hands. Every log says in its header that it is the
model's (`device`, `source`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from vrdemo.ingest.human_hand import joint_orientations, place
from vrdemo.readers import write_jsonl
from vrdemo.readers.skeletons import from_canonical
from vrdemo.synth.hand import HAND_BASE, WRIST
from vrdemo.synth.human import HandAnatomy, hand_joints, minimum_jerk

MODEL_DEVICE = "anatomical hand model (vrdemo.synth.human.HandAnatomy, tests/model_hands.py): model poses, not a real hand"
MODEL_OPERATOR = "model_hand"
MODEL_SOURCE = {"model": "vrdemo.synth.human.HandAnatomy()", "real": False}
PLACEHOLDER_SCENE = {
    "kind": "cube",
    "position": [0.0, 0.0, 0.0],
    "quat": [1.0, 0.0, 0.0, 0.0],
    "size": [0.03, 0.0, 0.0],
    "mass": 0.1,
    "friction": 1.0,
    "seed": None,
}
# Each calibration pose as the model's controls (grip, fan, thumb opposition; 0..1 each):
# the pinch closes the fingers a third of the way onto an opposed thumb, the thumb across
# the palm opposes fully with the fingers open.
CALIBRATION_CONTROLS = {
    "flat": (0.0, 0.0, None),
    "fist": (1.0, 0.0, 1.0),
    "spread": (0.0, 1.0, None),
    "pinch": (0.35, 0.0, 1.0),
    "thumb_across": (0.0, 0.0, 1.0),
}


def model_frames(
    grip: np.ndarray,
    fan: np.ndarray,
    opposition: np.ndarray,
    times: np.ndarray,
    skeleton: str,
    hand: str = "right",
    anatomy: HandAnatomy | None = None,
) -> list[dict]:
    """Raw-log frames (OpenXR axes) of the model hand under (T,) controls at `times`."""
    anatomy = anatomy or HandAnatomy()
    local = hand_joints(anatomy, grip, fan, opposition, hand)
    rotation = np.repeat(HAND_BASE[None], len(times), axis=0)
    positions = from_canonical(place(local, rotation, np.tile(WRIST, (len(times), 1))), skeleton, "openxr")
    quats = joint_orientations(
        positions, rotation[:, :, 1]
    )  # the hand frame's y: out of the back of the hand
    joints = np.concatenate([np.round(positions, 5), np.round(quats, 5)], axis=-1)
    return [{"t": round(float(t), 6), "joints": j.tolist(), "tracked": True} for t, j in zip(times, joints)]


def model_header(episode: str, hand: str, skeleton: str, scene: dict | None = None, **extra) -> dict:
    return {
        "stage": "hand",
        "input": "hand_tracking",
        "device": MODEL_DEVICE,
        "operator": MODEL_OPERATOR,
        "hand": hand,
        "skeleton": skeleton,
        "coordinates": "openxr",
        "episode": episode,
        "scene": scene or PLACEHOLDER_SCENE,
        "source": MODEL_SOURCE,
        **extra,
    }


def calibration_pose_logs(
    folder: Path, hand: str = "right", swap: dict[str, str] | None = None
) -> list[Path]:
    """One webxr25 log per calibration pose (two frames of the model hand holding it); `swap` {pose: held pose}."""
    anatomy = HandAnatomy()
    paths = []
    for pose in CALIBRATION_CONTROLS:
        held = (swap or {}).get(pose, pose)
        grip, fan, opposition = CALIBRATION_CONTROLS[held]
        controls = [np.full(2, anatomy.thumb_open if c is None else c) for c in (grip, fan, opposition)]
        frames = model_frames(*controls, np.array([0.0, 0.014]), "webxr25", hand, anatomy)
        header = model_header(f"calibration_{pose}", hand, "webxr25", calibration_pose=pose, model_pose=held)
        paths.append(write_jsonl(folder / f"{hand}_{pose}.jsonl", header, frames))
    return paths


def model_grasp_log(path: Path, scene: dict, skeleton: str = "openxr26") -> Path:
    """A right model hand closing into a fist over 0.6 s from 0.2 s and holding it, 1.5 s at 72 Hz."""
    anatomy = HandAnatomy()
    times = np.arange(0.0, 1.5, 1 / 72)
    grip = minimum_jerk((times - 0.2) / 0.6)
    opposition = anatomy.thumb_open + (1.0 - anatomy.thumb_open) * grip
    frames = model_frames(grip, np.zeros_like(times), opposition, times, skeleton, "right", anatomy)
    return write_jsonl(path, model_header(path.stem, "right", skeleton, scene), frames)


def scene_of(log_path: Path) -> dict:
    """The scene in a raw log's header (to give a model log a scene the env builds)."""
    with open(log_path) as f:
        return json.loads(f.readline())["scene"]

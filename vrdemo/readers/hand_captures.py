"""Readers of other programs' hand captures, turned into vrdemo's canonical WebXR joints.

Three public formats of real human hands (tools/make_real_hands.py converts them
into raw logs, tests/data/real_hands/):

- Leap Motion recordings of LeapJS Playback (`.json`, or `.json.lz`: LZString's
  base64 form, which needs the optional `lzstring` package): frames of hands and
  pointables (fingers), positions in millimetres in the device's frame (x right,
  y up, z towards the user). Format 0.1 stores whole frames; format 2 packs each
  frame as a list under the key list of its first entry.
- Handy.js pose libraries (`Handy-poses-right.js`): one JSON object a line,
  25 WebXR joint positions in whole millimetres relative to the wrist.
- handy-work `.handpose` files: float32, the joint count, then 25 column-major
  4x4 joint matrices of the left hand, the same of the right, then weights;
  metres, relative to the wrist.

Each reader gives positions (and orientations where the capture has them) in the
WebXR-25 joint order (skeletons.WEBXR25) in metres. What a format lacks is
filled in and said so by the caller; nothing here invents motion.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vrdemo import jsonsafe
from vrdemo.readers.skeletons import FINGERS, WEBXR25

MM = 0.001
LEAP_FINGERS = ("thumb", *FINGERS)  # Leap's pointable type 0..4
# Leap's finger joints, base to tip, and the WebXR joints they are. Leap gives the
# thumb a zero-length metacarpal, so its "mcp" is the thumb's base (CMC joint),
# OpenXR's THUMB_METACARPAL; its "pip" is the thumb's MCP joint, and so on.
LEAP_FINGER_JOINTS = {
    "carpPosition": "metacarpal",
    "mcpPosition": "proximal",
    "pipPosition": "intermediate",
    "dipPosition": "distal",
    "btipPosition": "tip",
}
LEAP_THUMB_JOINTS = {
    "mcpPosition": "metacarpal",
    "pipPosition": "proximal",
    "dipPosition": "distal",
    "btipPosition": "tip",
}


class CaptureError(ValueError):
    """A capture file cannot be read; the message names the file and the problem."""

    def __init__(self, path: str | Path, message: str):
        super().__init__(f"{path}: {message}")


@dataclass
class LeapTrack:
    """One hand of a Leap recording, frame by frame."""

    t: np.ndarray  # (T,) seconds (the recording's microsecond clock)
    joints: dict[
        str, np.ndarray
    ]  # WebXR-25 names (wrist, thumb_metacarpal, ...) -> (T, 3) m; NaN where missing
    palm: np.ndarray  # (T, 3) m, Leap's palm position
    grab: np.ndarray  # (T,) Leap's grabStrength 0..1
    pinch: np.ndarray  # (T,) Leap's pinchStrength 0..1
    hand: str
    filled: list[str]  # what was filled in, for the corpus' SOURCES


def leap_frames(path: str | Path) -> tuple[dict, list[dict]]:
    """(metadata, frames as dicts) of a LeapJS Playback recording."""
    path = Path(path)
    text = path.read_text()
    if path.suffix == ".lz":
        try:
            import lzstring
        except ImportError:
            raise CaptureError(
                path, "a .json.lz recording needs the lzstring package (pip install lzstring)"
            ) from None
        text = lzstring.LZString().decompressFromBase64(text.strip())
        if not text:
            raise CaptureError(path, "not LZString base64 data")
    try:
        data = jsonsafe.loads(text)
    except jsonsafe.JSONInputError as exc:
        raise CaptureError(
            path,
            f"not a LeapJS Playback recording (invalid JSON at line {exc.line}, column {exc.column}: {exc})",
        ) from None
    if not isinstance(data, dict) or "frames" not in data:
        raise CaptureError(path, "not a LeapJS Playback recording (no frames)")
    frames = data["frames"]
    meta = data.get("metadata", {})
    if frames and isinstance(frames[0], list):
        frames = _unpack(frames)
    return meta, [f for f in frames if isinstance(f, dict)]


def _unpack(frames: list) -> list[dict]:
    keys = frames[0]
    hand_keys = next(k["hands"][0] for k in keys if isinstance(k, dict) and "hands" in k)
    finger_keys = next(k["pointables"][0] for k in keys if isinstance(k, dict) and "pointables" in k)
    out = []
    for packed in frames[1:]:
        out.append(
            {
                "id": packed[0],
                "timestamp": packed[1],
                "hands": [dict(zip(hand_keys, h)) for h in packed[2]],
                "pointables": [dict(zip(finger_keys, p)) for p in packed[3]],
            }
        )
    return out


def leap_track(frames: list[dict], hand: str = "right", wrist_back: float = 0.055) -> LeapTrack:
    """The `hand` of a recording's frames where it is seen, in WebXR joint names.

    Older recordings carry neither the wrist nor the metacarpal bases: the wrist
    is then put `wrist_back` m behind the palm centre along Leap's hand direction
    (the recordings that have both put it 55-60 mm behind), the metacarpal bases a
    third of the way from the wrist to each knuckle. Tips: `btipPosition` (the
    bone tip) where recorded, else `tipPosition`.
    """
    rows = []
    for f in frames:
        h = next((x for x in f.get("hands", []) if x.get("type") == hand), None)
        if h is None:
            continue
        # Packed recordings leave out a finger's type; Leap numbers fingers hand id * 10 + type.
        fingers = {
            p.get("type", p["id"] % 10): p
            for p in f.get("pointables", [])
            if p.get("handId") == h["id"] and "mcpPosition" in p
        }
        if len(fingers) < 5:
            continue
        rows.append((f["timestamp"] * 1e-6, h, fingers))
    if not rows:
        raise ValueError(f"no frame shows the {hand} hand with its five fingers' joints")
    filled: set[str] = set()
    t = np.array([r[0] for r in rows])
    joints = {name.replace("-", "_"): np.full((len(rows), 3), np.nan) for name in WEBXR25}
    palm = np.array([r[1]["palmPosition"] for r in rows]) * MM
    for i, (_, h, fingers) in enumerate(rows):
        for kind, name in enumerate(LEAP_FINGERS):
            p = fingers[kind]
            table = LEAP_THUMB_JOINTS if name == "thumb" else LEAP_FINGER_JOINTS
            for key, joint in table.items():
                value = p.get(key)
                if value is None and key == "btipPosition":
                    value = p.get("tipPosition")
                    filled.add("tips from tipPosition (no btipPosition)")
                if value is not None:
                    joints[f"{name}_{joint}"][i] = np.asarray(value) * MM
        if h.get("wrist") is not None:
            joints["wrist"][i] = np.asarray(h["wrist"]) * MM
        else:
            joints["wrist"][i] = palm[i] - wrist_back * np.asarray(h["direction"])
            filled.add(
                f"wrist {wrist_back * 1000:.0f} mm behind the palm centre along the hand direction (not recorded)"
            )
    for finger in FINGERS:
        missing = np.isnan(joints[f"{finger}_metacarpal"][:, 0])
        if missing.any():
            joints[f"{finger}_metacarpal"][missing] = (
                joints["wrist"][missing]
                + (joints[f"{finger}_proximal"][missing] - joints["wrist"][missing]) / 3
            )
            filled.add(
                "finger metacarpal bases a third of the way from the wrist to the knuckle (not recorded)"
            )
    return LeapTrack(
        t,
        joints,
        palm,
        np.array([r[1].get("grabStrength", 0.0) for r in rows]),
        np.array([r[1].get("pinchStrength", 0.0) for r in rows]),
        hand,
        sorted(filled),
    )


@dataclass
class CapturedPose:
    names: list[str]  # what the capture calls the pose ("fist", "asl s", ...)
    hand: str
    positions: np.ndarray  # (25, 3) m, WebXR order, wrist at the origin
    rotations: np.ndarray | None = None  # (25, 3, 3) world-from-joint, where the capture has orientations


_HANDY_POSE = re.compile(r"^\s*(\{\s*\"names\".*\})\s*,?\s*$")


def handy_poses(path: str | Path) -> list[CapturedPose]:
    """The poses of a Handy.js pose library (Handy-poses-left.js / -right.js)."""
    out = []
    for number, line in enumerate(Path(path).read_text().splitlines(), start=1):
        match = _HANDY_POSE.match(line)
        if not match:
            continue
        try:
            pose = jsonsafe.loads(match.group(1))
        except jsonsafe.JSONInputError as exc:
            raise CaptureError(path, f"line {number}: not a Handy pose ({exc})") from None
        joints = pose.get("jointPositions")
        if not (
            isinstance(joints, list)
            and len(joints) == 25
            and all(isinstance(j, list) and len(j) == 3 and all(map(jsonsafe.number, j)) for j in joints)
        ):
            raise CaptureError(path, f"line {number}: jointPositions must be 25 [x, y, z] of finite numbers")
        names, hand = pose.get("names"), pose.get("handedness")
        if not isinstance(names, list) or hand not in ("left", "right"):
            raise CaptureError(
                path, f"line {number}: a Handy pose needs its names and handedness (left or right)"
            )
        out.append(CapturedPose([str(n) for n in names], hand, np.asarray(joints, float) * MM))
    if not out:
        raise CaptureError(path, "no Handy.js poses in this file")
    return out


def handy_work_pose(path: str | Path, names: list[str] | None = None) -> list[CapturedPose]:
    """Both hands of a handy-work `.handpose` file (positions and orientations)."""
    data = np.fromfile(path, dtype="<f4")
    if len(data) < 1 or data[0] != 25 or len(data) < 1 + 2 * 25 * 16:
        raise CaptureError(path, "not a handy-work .handpose file (25 joints, two hands of 4x4 matrices)")
    out = []
    for k, hand in enumerate(("left", "right")):
        matrices = data[1 + k * 400 : 1 + (k + 1) * 400].reshape(25, 4, 4).transpose(0, 2, 1)  # column-major
        out.append(
            CapturedPose(
                names or [Path(path).stem],
                hand,
                matrices[:, :3, 3].astype(float),
                matrices[:, :3, :3].astype(float),
            )
        )
    return out

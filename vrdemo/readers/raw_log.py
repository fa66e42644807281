"""What a raw log holds once read: its header and one time-stamped input stream.

The readers (jsonl.py for vrdemo's own format, logcat.py for oculus_reader's
stream) turn files into these; ingest and record never see a file format.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vrdemo import jsonsafe
from vrdemo.readers.skeletons import COORDINATES, SKELETONS

# What a log's frames hold; which stage takes which is the stage's (envs.stages.StageSpec.operator_input),
# checked by ingest. The built-in stages' logs may leave `input` out (logs written before it existed).
INPUT_KINDS = ("hand_tracking", "controller")
DEFAULT_INPUTS = {"hand": "hand_tracking", "lift": "controller"}
HANDS = ("left", "right")
CONTROLLER_FRAMES = ("tracking_origin", "headset")
SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")


class LogError(ValueError):
    """A raw log is malformed; the message names the file, the line and the problem."""

    def __init__(self, path: str | Path, line: int | None, message: str):
        self.path, self.line, self.problem = str(path), line, message
        where = f"{path}:{line}" if line is not None else str(path)
        super().__init__(f"{where}: {message}")


@dataclass
class LogHeader:
    """The first record of a raw log (docs/raw-log-format.md)."""

    version: int
    stage: str
    input: str  # hand_tracking | controller
    device: str
    operator: str
    hand: str  # which hand, or which controller
    scene: dict  # the stage env's scene (HandScene / LiftScene fields)
    skeleton: str | None = None  # hand_tracking: openxr26 | webxr25 | ovr24
    coordinates: str = "openxr"  # openxr | unity
    controller_frame: str | None = None  # controller: tracking_origin | headset
    episode: str | None = None
    recorded_at: str | None = None
    calibration: dict = field(default_factory=dict)  # per-operator feature ranges (retarget.py)
    extra: dict = field(default_factory=dict)  # unknown header keys, kept for the lineage


@dataclass
class HandStream:
    t: np.ndarray  # (T,) seconds, device clock
    positions: np.ndarray  # (T, J, 3) as logged (the header's coordinates)
    quats: np.ndarray  # (T, J, 4) x, y, z, w as logged
    tracked: np.ndarray  # (T,) bool: every joint tracked in this frame
    lines: np.ndarray  # (T,) line number of each frame in its file


@dataclass
class ControllerStream:
    t: np.ndarray  # (T,)
    position: np.ndarray  # (T, 3) OpenXR frame (readers convert)
    quat: np.ndarray  # (T, 4) x, y, z, w
    tracked: np.ndarray  # (T,) bool
    buttons: dict[str, np.ndarray]  # name -> (T,) bool
    trigger: np.ndarray  # (T,) 0..1
    grip: np.ndarray  # (T,) 0..1
    thumbstick: np.ndarray  # (T, 2) x right, y up, -1..1
    lines: np.ndarray


@dataclass
class RawLog:
    path: Path
    sha256: str
    format: str  # "vrdemo-jsonl" | "oculus-reader-logcat"
    header: LogHeader
    stream: HandStream | ControllerStream
    warnings: list[str] = field(default_factory=list)
    counts: dict = field(default_factory=dict)  # duplicates, reordered, clock jumps, ...
    # a session log's episodes, split at its markers; None for a one-episode log
    episodes: list["RawLog"] | None = None


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def parse_header(data: dict, path: Path, line: int, version: int) -> LogHeader:
    """Check and build a header; every problem names the file, line and key."""

    def need(key: str):
        if key not in data:
            raise LogError(path, line, f"header: missing field {key!r}")
        return data[key]

    stage = need("stage")
    if not isinstance(stage, str) or not SAFE_NAME.match(stage):
        raise LogError(path, line, f"header: stage {stage!r} is not a stage name (letters, digits, . _ -)")
    kind = data.get("input", DEFAULT_INPUTS.get(stage))
    if kind is None:
        raise LogError(path, line, f"header: missing field 'input' ({' or '.join(INPUT_KINDS)})")
    if kind not in INPUT_KINDS:
        raise LogError(path, line, f"header: input must be one of {', '.join(INPUT_KINDS)}, got {kind!r}")
    operator = str(need("operator"))
    if not SAFE_NAME.match(operator):
        raise LogError(
            path,
            line,
            f"header: operator {operator!r} is not a safe name (letters, digits, . _ -; at most 64)",
        )
    episode = data.get("episode")
    if episode is not None and not SAFE_NAME.match(str(episode)):
        raise LogError(
            path, line, f"header: episode {episode!r} is not a safe name (letters, digits, . _ -; at most 64)"
        )
    hand = need("hand")
    if hand not in HANDS:
        raise LogError(path, line, f"header: hand must be left or right, got {hand!r}")
    coordinates = data.get("coordinates", "openxr")
    if coordinates not in COORDINATES:
        raise LogError(
            path, line, f"header: coordinates must be one of {', '.join(COORDINATES)}, got {coordinates!r}"
        )
    skeleton = data.get("skeleton")
    if kind == "hand_tracking":
        skeleton = need("skeleton")
        if skeleton not in SKELETONS:
            raise LogError(
                path, line, f"header: skeleton must be one of {', '.join(SKELETONS)}, got {skeleton!r}"
            )
        if skeleton == "ovr24" and coordinates != "unity":
            raise LogError(
                path, line, "header: an ovr24 skeleton is logged in Unity coordinates; say coordinates: unity"
            )
    controller_frame = data.get("controller_frame")
    if kind == "controller":
        controller_frame = need("controller_frame")
        if controller_frame not in CONTROLLER_FRAMES:
            raise LogError(
                path,
                line,
                f"header: controller_frame must be one of {', '.join(CONTROLLER_FRAMES)}, got {controller_frame!r}",
            )
    scene = need("scene")
    if not isinstance(scene, dict):
        raise LogError(path, line, "header: scene must be an object")
    calibration = data.get("calibration") or {}
    if not isinstance(calibration, dict):
        raise LogError(path, line, "header: calibration must be an object of feature: [low, high]")
    for name, bounds in calibration.items():
        if not (isinstance(bounds, list) and len(bounds) == 2 and all(map(jsonsafe.number, bounds))):
            raise LogError(
                path,
                line,
                f"header: calibration: {name}: expected [low, high], two finite numbers, got {bounds!r}",
            )
    known = {
        "format",
        "version",
        "stage",
        "input",
        "device",
        "operator",
        "hand",
        "scene",
        "skeleton",
        "coordinates",
        "controller_frame",
        "episode",
        "recorded_at",
        "calibration",
    }
    return LogHeader(
        version=version,
        stage=stage,
        input=kind,
        device=str(need("device")),
        operator=operator,
        hand=hand,
        scene=scene,
        skeleton=skeleton,
        coordinates=coordinates,
        controller_frame=controller_frame,
        episode=None if episode is None else str(episode),
        recorded_at=data.get("recorded_at"),
        calibration=calibration,
        extra={k: v for k, v in data.items() if k not in known},
    )

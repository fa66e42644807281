"""oculus_reader's controller stream, as `adb logcat` captures it, plus a sidecar header.

The oculus_reader APK logs one line per frame under the tag `wE9ryARX`:

    r:<16 floats, row-major 4x4> |l:<16 floats> &R,A,B,RTr,RG,RThU,RJ,rightJS x y,rightTrig v,rightGrip v,L,X,...

The transforms are each controller's pose in the headset's tracking space
(right-handed, +Y up, -Z forward, as OpenXR); a button's token is present while
it is pressed; `rightJS`/`leftJS` carry the thumbstick, `rightTrig`/`rightGrip`
the analog values. Newer builds append more `&` fields; one of them may be the
frame's device time in nanoseconds (`&ts:<ns>`, `&t:<ns>` or a bare integer),
which vrdemo then prefers to the logcat prefix's millisecond clock.

Accepted line prefixes: `adb logcat`'s default threadtime (`MM-DD HH:MM:SS.mmm
pid tid I tag: ...`), `-v epoch` (`seconds.mmm pid tid I tag: ...`) and a bare
payload. The scene and the other header fields come from a sidecar JSON file
next to the log, `<log name>.header.json` (the same fields as a vrdemo raw
log's header); docs/raw-log-format.md describes both.
"""

from __future__ import annotations

import math
import re
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from vrdemo import jsonsafe
from vrdemo.readers.jsonl import order_frames
from vrdemo.readers.raw_log import ControllerStream, LogError, RawLog, file_sha256, parse_header

TAG = "wE9ryARX"
THREADTIME = re.compile(r"^(\d\d)-(\d\d)\s+(\d\d):(\d\d):(\d\d)\.(\d{3})\s")
EPOCH = re.compile(r"^\s*(\d{9,}\.\d+)\s")
DEVICE_TIME = re.compile(r"(?:ts|t|timestamp)?[:= ]?(\d{6,19})")  # nanoseconds: at most int64's 19 digits
# oculus_reader's button tokens -> vrdemo's names (primary = A/X, secondary = B/Y).
BUTTONS = {
    "right": {
        "A": "primary",
        "B": "secondary",
        "RTr": "trigger",
        "RG": "grip",
        "RThU": "thumb_up",
        "RJ": "stick",
    },
    "left": {
        "X": "primary",
        "Y": "secondary",
        "LTr": "trigger",
        "LG": "grip",
        "LThU": "thumb_up",
        "LJ": "stick",
    },
}
ANALOG = {"right": ("rightJS", "rightTrig", "rightGrip"), "left": ("leftJS", "leftTrig", "leftGrip")}


def is_logcat(first_lines: list[str]) -> bool:
    return any(TAG in line for line in first_lines)


def sidecar_path(path: Path) -> Path:
    return path.with_name(path.stem + ".header.json")


def read_logcat(path: str | Path) -> RawLog:
    path = Path(path)
    side = sidecar_path(path)
    if not side.exists():
        raise LogError(
            path,
            None,
            f"an oculus_reader logcat stream needs its sidecar header {side.name} (docs/raw-log-format.md)",
        )
    try:
        header_data = jsonsafe.loads(side.read_bytes())
    except jsonsafe.JSONInputError as exc:
        raise LogError(
            side, exc.line, f"invalid JSON in the sidecar header: {exc} at column {exc.column}"
        ) from None
    if not isinstance(header_data, dict):
        raise LogError(side, None, "the sidecar header must be a JSON object")
    version = header_data.get("version", 1)
    if not jsonsafe.integer(version) or version != 1:
        raise LogError(side, 1, f"unknown format version {version!r}; this vrdemo reads version 1")
    header = parse_header(dict(header_data, input="controller"), side, 1, 1)
    side_name = header.hand
    text = path.read_text(errors="replace")
    lines = text.split("\n")
    complete = text.endswith("\n")
    t: list[float] = []
    pose: list[list[float]] = []
    lines_used: list[int] = []
    stick, trig, grip = [], [], []
    pressed: dict[str, list[bool]] = {name: [] for name in BUTTONS[side_name].values()}
    warnings: list[str] = []
    year = datetime.now().year
    for number, line in enumerate(lines, start=1):
        if TAG not in line:
            continue
        try:
            stamp, payload = _split_prefix(line, year)
            frame = _parse_payload(payload, side_name)
        except ValueError as exc:
            if number == len(lines) and not complete and t:
                warnings.append(f"{path}:{number}: truncated last line ignored")
                continue
            _first_non_rotation(pose, lines_used, side_name, path)
            raise LogError(path, number, str(exc)) from None
        device_ns = frame.pop("device_ns")
        time_s = device_ns * 1e-9 if device_ns is not None else stamp
        if time_s is None or not math.isfinite(time_s):
            _first_non_rotation(pose, lines_used, side_name, path)  # an earlier line's problem comes first
            if time_s is not None:
                raise LogError(path, number, "the logcat time prefix is not a finite number of seconds")
            raise LogError(path, number, "no timestamp: neither a logcat time prefix nor a device time field")
        t.append(time_s)
        pose.append(frame["matrix"])
        stick.append(frame["thumbstick"])
        trig.append(frame["trigger"])
        grip.append(frame["grip"])
        for name in pressed:
            pressed[name].append(name in frame["buttons"])
        lines_used.append(number)
    if not t:
        raise LogError(
            path, None, f"no {TAG} lines for the {side_name} controller: not an oculus_reader stream"
        )
    matrices: np.ndarray = np.array(pose).reshape(-1, 4, 4)
    bad = _non_rotations(matrices)
    if len(bad) and lines_used[bad[0]] == len(lines) and not complete and len(t) > 1:
        warnings.append(
            f"{path}:{lines_used[-1]}: truncated last line ignored"
        )  # what a crash mid-line leaves
        keep = slice(0, -1)
        t, matrices, stick, trig, grip, lines_used = (
            t[keep],
            matrices[keep],
            stick[keep],
            trig[keep],
            grip[keep],
            lines_used[keep],
        )
        pressed = {k: v[keep] for k, v in pressed.items()}
    else:
        _first_non_rotation(pose, lines_used, side_name, path)
    stream = ControllerStream(
        np.array(t),
        matrices[:, :3, 3],
        _quats_xyzw(matrices[:, :3, :3]),
        np.ones(len(t), bool),
        {k: np.array(v, bool) for k, v in pressed.items()},
        np.array(trig),
        np.array(grip),
        np.array(stick),
        np.array(lines_used),
    )
    stream, counts = order_frames(stream, path)
    digest = file_sha256(path)
    return RawLog(path, digest, "oculus-reader-logcat", header, stream, warnings, counts)


def _split_prefix(line: str, year: int) -> tuple[float | None, str]:
    head, _, payload = line.partition(f"{TAG}:")
    if not payload:
        raise ValueError(f"no payload after the {TAG} tag")
    m = THREADTIME.match(line)
    if m:
        month, day, hour, minute, second, ms = map(int, m.groups())
        stamp = datetime(year, month, day, hour, minute, second).timestamp() + ms / 1000
        return stamp, payload.strip()
    m = EPOCH.match(line)
    if m:
        return float(m.group(1)), payload.strip()
    return None, payload.strip()


def _parse_payload(payload: str, side: str) -> dict:
    fields = payload.split("&")
    if len(fields) < 2:
        raise ValueError("expected transforms and buttons separated by '&'")
    poses = {}
    for part in fields[0].split("|"):
        key, _, values = part.partition(":")
        key = key.strip()
        if key not in ("r", "l"):
            continue
        numbers = [v for v in values.split() if v]
        if len(numbers) != 16:
            raise ValueError(
                f"controller {key!r}: expected 16 numbers of a 4x4 transform, got {len(numbers)}"
            )
        try:
            matrix = [float(v) for v in numbers]
        except ValueError:
            raise ValueError(
                f"controller {key!r}: the transform holds something that is not a number"
            ) from None
        if not all(map(math.isfinite, matrix)):
            raise ValueError(f"controller {key!r}: the transform is not finite")
        poses[key] = matrix
    key = side[0]
    if key not in poses:
        raise ValueError(f"no pose for the {side} controller ('{key}:')")
    tokens = [tok.strip() for tok in fields[1].split(",") if tok.strip()]
    js_name, trig_name, grip_name = ANALOG[side]
    # The matrix (row-major 4x4) is checked for a rotation and turned into a pose for all frames at once.
    frame: dict[str, Any] = {
        "matrix": poses[key],
        "thumbstick": [0.0, 0.0],
        "trigger": 0.0,
        "grip": 0.0,
        "buttons": set(),
        "device_ns": None,
    }
    for tok in tokens:
        name, *args = tok.split()
        if name in BUTTONS[side] and not args:
            frame["buttons"].add(BUTTONS[side][name])
        elif name == js_name:
            frame["thumbstick"] = _floats(args, 2, tok)
        elif name == trig_name:
            frame["trigger"] = _floats(args, 1, tok)[0]
        elif name == grip_name:
            frame["grip"] = _floats(args, 1, tok)[0]
    for extra in fields[2:]:
        extra = extra.strip()
        m = DEVICE_TIME.fullmatch(extra)
        if m:
            frame["device_ns"] = int(m.group(1))
    return frame


def _floats(values: list[str], count: int, token: str) -> list[float]:
    try:
        out = [float(v) for v in values]
    except ValueError:
        raise ValueError(f"{token!r}: not numbers") from None
    if len(out) != count or not all(np.isfinite(out)):
        raise ValueError(f"{token!r}: expected {count} finite numbers")
    return out


def _non_rotations(matrices: np.ndarray) -> np.ndarray:
    """Indices of the (T, 4, 4) transforms whose 3x3 part is not a rotation."""
    rotation = matrices[:, :3, :3]
    error = np.abs(rotation @ np.swapaxes(rotation, 1, 2) - np.eye(3)).max(axis=(1, 2))
    return np.flatnonzero(error > 0.02)


def _first_non_rotation(pose: list, lines_used: list[int], side: str, path: Path) -> None:
    """Raise for the first frame read so far whose transform is not a rotation (the frames are checked together)."""
    if not pose:
        return
    bad = _non_rotations(np.array(pose).reshape(-1, 4, 4))
    if len(bad):
        raise LogError(path, lines_used[bad[0]], f"the {side} controller's transform is not a rotation")


def _quats_xyzw(rotations: np.ndarray) -> np.ndarray:
    import mujoco

    out = np.empty((len(rotations), 4))
    q = np.zeros(4)
    for i, rotation in enumerate(rotations):
        mujoco.mju_mat2Quat(q, np.ascontiguousarray(rotation).reshape(9))
        out[i] = q[1], q[2], q[3], q[0]
    return out

"""vrdemo's own raw log: JSON Lines, one header then one record per tracking frame.

The format is specified in docs/raw-log-format.md (version 1). The reader
checks every line and names file, line and problem on the first error; it
recovers from what a crash or a full disk leaves (a truncated last line) with a
warning. Every line is decoded by vrdemo.jsonsafe (strict JSON: finite numbers,
bounded nesting), with no more lenient fallback. Speed (a session log holds
100,000 frames): orjson parses each line with the cyclic garbage collector paused,
and hand frames are checked in arrays; a log that fails any array check is
checked again frame by frame, so its message names the first bad line. A session log's episode_start / episode_end markers split it into episodes
(`RawLog.episodes`). The writer is what `vrdemo record` and the scripted operator use: it
writes aside and renames, so a log appears whole or not at all.
"""

from __future__ import annotations

import dataclasses
import gc
import hashlib
import json
import math
import os
import tempfile
from collections.abc import Sequence
from itertools import chain
from pathlib import Path

import numpy as np

from vrdemo import jsonsafe
from vrdemo.readers.raw_log import SAFE_NAME, ControllerStream, HandStream, LogError, RawLog, parse_header
from vrdemo.readers.skeletons import SKELETONS, unity_to_openxr_positions, unity_to_openxr_quats

FORMAT = "vrdemo.raw_log"
VERSIONS = (1,)
REORDER_WINDOW = 0.05  # s: frames this much out of order are sorted (network jitter); more is an error
QUAT_TOLERANCE = 0.01  # | |q| - 1 | above this is not a rotation
MARKER = "marker"  # a session log's episode_start / episode_end lines (docs/raw-log-format.md)
MARKERS = ("episode_start", "episode_end")


def is_vrdemo_log(first_line: str) -> bool:
    try:
        data = jsonsafe.loads(first_line)
    except jsonsafe.JSONInputError:
        return False
    return isinstance(data, dict) and data.get("format") == FORMAT


def read_jsonl(path: str | Path) -> RawLog:
    # A long log is millions of small lists and floats on their way into arrays: the cyclic
    # collector would walk them again and again (most of the time it took), so it waits.
    collecting = gc.isenabled()
    gc.disable()
    try:
        return _read_jsonl(Path(path))
    finally:
        if collecting:
            gc.enable()


def _read_jsonl(path: Path) -> RawLog:
    raw = path.read_bytes()
    if not raw.strip():
        raise LogError(path, None, "empty file")
    try:
        if not raw.isascii():  # the usual log is ASCII: nothing to decode
            raw.decode("utf-8")
    except UnicodeDecodeError:
        raise LogError(path, None, "not a text file (not UTF-8): not a vrdemo raw log") from None
    warnings: list[str] = []
    records = _parse_lines(raw.split(b"\n"), raw.endswith(b"\n"), path, warnings)
    first_line, first = records[0]
    if first.get("format") != FORMAT:
        raise LogError(
            path,
            first_line,
            f"not a vrdemo raw log (the header's format is {first.get('format')!r}, expected {FORMAT!r})",
        )
    version = first.get("version")
    if not jsonsafe.integer(version) or version not in VERSIONS:  # `true == 1`: a boolean is no version
        raise LogError(
            path,
            first_line,
            f"unknown format version {version!r}; this vrdemo reads version {', '.join(map(str, VERSIONS))}",
        )
    header = parse_header(first, path, first_line, version)
    frames = [(n, r) for n, r in records[1:] if MARKER not in r]
    markers = [(n, r) for n, r in records[1:] if MARKER in r]
    if not frames:
        raise LogError(path, None, "the log has a header but no frames")
    # Every `true` / `false` in the file that is not the header's, a marker's or a frame's
    # tracking flag could be a boolean where a number belongs: the array checks count them.
    words = raw.count(b"true") + raw.count(b"false")
    spare = words - sum(_booleans(r) for _, r in [records[0], *markers])
    unordered = (
        _hand_stream(frames, header, path, spare)
        if header.input == "hand_tracking"
        else _controller_stream(frames, path)
    )
    stream, counts = order_frames(unordered, path)
    log = RawLog(path, hashlib.sha256(raw).hexdigest(), "vrdemo-jsonl", header, stream, warnings, counts)
    if markers:
        log.episodes = session_episodes(log, unordered, _pair_markers(markers, path, warnings))
    return log


def _parse_lines(
    lines: list[bytes], complete: bool, path: Path, warnings: list[str]
) -> list[tuple[int, dict]]:
    """(line number, record) of every non-blank line, each decoded strictly (vrdemo.jsonsafe)."""
    records: list[tuple[int, dict]] = []
    for number, line in enumerate(lines, start=1):
        try:
            record = jsonsafe.loads(line)
        except jsonsafe.JSONInputError as exc:
            if not line.strip():
                continue
            if number == len(lines) and not complete and records:
                warnings.append(f"{path}:{number}: truncated last line ignored")
                continue
            if number == 1 and FORMAT.encode() not in line:
                raise LogError(path, 1, f"not a vrdemo raw log (the first line is not JSON: {exc})") from None
            raise LogError(path, number, f"invalid JSON: {exc} at column {exc.column}") from None
        if not isinstance(record, dict):
            raise LogError(path, number, "each line must be a JSON object")
        records.append((number, record))
    return records


def _booleans(value) -> int:
    """How many booleans a decoded document holds (its nesting is bounded by jsonsafe)."""
    if type(value) is bool:
        return 1
    if isinstance(value, dict):
        return sum(_booleans(v) for v in value.values())
    if isinstance(value, list):
        return sum(_booleans(v) for v in value)
    return 0


def _pair_markers(
    markers: list[tuple[int, dict]], path: Path, warnings: list[str]
) -> list[tuple[int, dict, int, dict]]:
    """(start line, start marker, end line, end marker) of each episode of a session log."""
    pairs = []
    open_at: tuple[int, dict] | None = None
    for line, m in markers:
        kind = m[MARKER]
        if kind not in MARKERS:
            raise LogError(path, line, f"marker must be one of {', '.join(MARKERS)}, got {kind!r}")
        episode = m.get("episode")
        if episode is not None and not SAFE_NAME.match(str(episode)):
            raise LogError(
                path,
                line,
                f"{kind}: episode {episode!r} is not a safe name (letters, digits, . _ -; at most 64)",
            )
        for key in ("scene", "live_outcome", "policy_control"):
            if key in m and not isinstance(m[key], dict):
                raise LogError(path, line, f"{kind}: {key} must be an object")
        if kind == "episode_start":
            if open_at is not None:
                raise LogError(
                    path,
                    line,
                    f"episode_start while the episode started at line {open_at[0]} is still open (end it with episode_end first)",
                )
            open_at = (line, m)
        else:
            if open_at is None:
                raise LogError(path, line, "episode_end without an episode_start before it")
            pairs.append((*open_at, line, m))
            open_at = None
    if open_at is not None:
        warnings.append(
            f"{path}:{open_at[0]}: the episode started here has no episode_end (the recording stopped); left out"
        )
    return pairs


def session_episodes(log: RawLog, unordered, pairs: list[tuple[int, dict, int, dict]]) -> list[RawLog]:
    """A session log's episodes: the frames written between each episode_start and its episode_end
    (`unordered`: the log's stream in line order), each with the session's header, the marker's
    scene and episode name, and the end marker's live outcome (and policy_control, where a policy drove)."""
    out = []
    for i, (first, start, last, end) in enumerate(pairs):
        chosen = np.flatnonzero((unordered.lines > first) & (unordered.lines < last))
        if len(chosen) == 0:
            raise LogError(log.path, first, "this episode (up to its episode_end) holds no frames")
        extra = dict(log.header.extra, session={"file": str(log.path), "episode": i, "lines": [first, last]})
        for key in ("live_outcome", "policy_control"):  # the episode's own, in its end marker
            if key in end:
                extra[key] = end[key]
        name = str(start.get("episode") or f"{log.header.episode or log.path.stem}-{i:03d}")
        header = dataclasses.replace(
            log.header, scene=start.get("scene", log.header.scene), episode=name, extra=extra
        )
        stream, counts = order_frames(take(unordered, chosen), log.path)
        out.append(RawLog(log.path, log.sha256, log.format, header, stream, [], counts))
    return out


def _number(value, path: Path, line: int, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise LogError(path, line, f"{what} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise LogError(path, line, f"{what} is not finite")
    return float(value)


def _vector(value, size: int, path: Path, line: int, what: str) -> list[float]:
    if not isinstance(value, list) or len(value) != size:
        raise LogError(path, line, f"{what} must be a list of {size} numbers")
    return [_number(v, path, line, what) for v in value]


def _unit_quat(q: list[float], path: Path, line: int, what: str) -> None:
    norm = math.sqrt(sum(v * v for v in q))
    if abs(norm - 1) > QUAT_TOLERANCE:
        raise LogError(path, line, f"{what}: quaternion is not unit length (norm {norm:.4f})")


def parse_hand_frame(rec: dict, skeleton: str, path: Path, line: int) -> tuple[float, np.ndarray, bool]:
    """One hand-tracking record -> (t, (J, 7) joint poses, all tracked); `vrdemo record` checks live frames with it."""
    joint_count = len(SKELETONS[skeleton])
    if "t" not in rec:
        raise LogError(path, line, "frame: missing field 't'")
    joints = rec.get("joints")
    if not isinstance(joints, list):
        raise LogError(path, line, "frame: missing field 'joints' (a list of [x, y, z, qx, qy, qz, qw])")
    if len(joints) != joint_count:
        raise LogError(
            path,
            line,
            f"frame has {len(joints)} joints; the {skeleton} skeleton the header declares has {joint_count}",
        )
    try:
        arr = np.asarray(joints, dtype=float)  # reads `true` as 1.0: the types are looked at below
    except (TypeError, ValueError):
        arr = None
    if (
        arr is None
        or arr.shape != (joint_count, 7)
        or not np.all(np.isfinite(arr))
        or bool in set(map(type, chain.from_iterable(joints)))
    ):
        arr = np.array([_vector(j, 7, path, line, f"joint {i}") for i, j in enumerate(joints)])
    norms = np.linalg.norm(arr[:, 3:], axis=1)
    if np.any(np.abs(norms - 1) > QUAT_TOLERANCE):
        i = int(np.argmax(np.abs(norms - 1) > QUAT_TOLERANCE))
        raise LogError(path, line, f"joint {i}: quaternion is not unit length (norm {norms[i]:.4f})")
    flag = rec.get("tracked", True)
    if isinstance(flag, list):
        if len(flag) != joint_count or not all(isinstance(f, bool) for f in flag):
            raise LogError(
                path, line, f"frame: tracked must be true/false or a list of {joint_count} booleans"
            )
        flag = all(flag)
    elif not isinstance(flag, bool):
        raise LogError(path, line, "frame: tracked must be true or false")
    return _number(rec["t"], path, line, "t"), arr, flag


def _hand_stream(frames: list[tuple[int, dict]], header, path: Path, spare_booleans: int) -> HandStream:
    """Checked in arrays; a log that fails any check is read again frame by frame
    (parse_hand_frame), so its message names the first bad line exactly as before.
    `spare_booleans`: the file's `true`/`false` words that are not the header's or a marker's."""
    stream = _hand_arrays(frames, len(SKELETONS[header.skeleton]), spare_booleans)
    if stream is not None:
        return stream
    parsed = [parse_hand_frame(rec, header.skeleton, path, line) for line, rec in frames]
    return hand_stream(parsed, [line for line, _ in frames])


def _hand_arrays(frames: list[tuple[int, dict]], joint_count: int, spare_booleans: int) -> HandStream | None:
    """The hand stream of well-formed frames, checked in arrays; None at the first doubt."""
    records = [r for _, r in frames]
    times = [r.get("t") for r in records]
    joints: list = [r.get("joints") for r in records]
    if (
        not set(map(type, times)) <= {float, int}
        or set(map(type, joints)) != {list}
        or set(map(len, joints)) != {joint_count}
    ):
        return None
    rows = list(chain.from_iterable(joints))
    if set(map(type, rows)) != {list} or set(map(len, rows)) != {7}:
        return None
    try:
        values = np.fromiter(chain.from_iterable(rows), float, count=7 * len(rows))
    except (TypeError, ValueError):
        return None
    poses = values.reshape(len(records), joint_count, 7)
    t = np.array(times, float)
    if not (np.all(np.isfinite(poses)) and np.all(np.isfinite(t))):
        return None
    if np.any(np.abs(np.linalg.norm(poses[:, :, 3:], axis=2) - 1) > QUAT_TOLERANCE):
        return None
    flags = [r.get("tracked", True) for r in records]
    if not all(type(f) is bool for f in flags):
        if not all(
            type(f) is bool or (type(f) is list and len(f) == joint_count and all(type(x) is bool for x in f))
            for f in flags
        ):
            return None
        flags = [f if type(f) is bool else all(f) for f in flags]
    # np.fromiter reads `true` as 1.0. A boolean among the joints would be a `true`/`false` word
    # the tracking flags do not account for; only then are the values' types looked at one by one.
    flag_words = sum(_booleans(r["tracked"]) for r in records if "tracked" in r)
    if spare_booleans != flag_words and bool in set(map(type, chain.from_iterable(rows))):
        return None
    return HandStream(
        t, poses[:, :, :3], poses[:, :, 3:], np.array(flags, bool), np.array([n for n, _ in frames])
    )


def hand_stream(parsed: list[tuple[float, np.ndarray, bool]], lines: list[int]) -> HandStream:
    """The stream of parsed hand frames (parse_hand_frame), in the order given."""
    poses = np.array([arr for _, arr, _ in parsed])
    return HandStream(
        np.array([t for t, _, _ in parsed]),
        poses[:, :, :3],
        poses[:, :, 3:],
        np.array([flag for _, _, flag in parsed], bool),
        np.asarray(lines),
    )


def parse_controller_frame(rec: dict, path: Path, line: int) -> dict:
    """One controller record -> its checked values (t, pose, tracked, buttons, trigger, grip, thumbstick)."""
    for key in ("t", "pose"):
        if key not in rec:
            raise LogError(path, line, f"frame: missing field {key!r}")
    pose = _vector(rec["pose"], 7, path, line, "pose")
    _unit_quat(pose[3:], path, line, "pose")
    flag = rec.get("tracked", True)
    if not isinstance(flag, bool):
        raise LogError(path, line, "frame: tracked must be true or false")
    pressed = rec.get("buttons", {})
    if not isinstance(pressed, dict) or not all(isinstance(v, bool) for v in pressed.values()):
        raise LogError(path, line, "frame: buttons must be an object of name: true/false")
    return {
        "t": _number(rec["t"], path, line, "t"),
        "pose": pose,
        "tracked": flag,
        "buttons": pressed,
        "trigger": _number(rec.get("trigger", 0.0), path, line, "trigger"),
        "grip": _number(rec.get("grip", 0.0), path, line, "grip"),
        "thumbstick": _vector(rec.get("thumbstick", [0.0, 0.0]), 2, path, line, "thumbstick"),
    }


def _controller_stream(frames: list[tuple[int, dict]], path: Path) -> ControllerStream:
    parsed = [parse_controller_frame(rec, path, line) for line, rec in frames]
    return controller_stream(parsed, [line for line, _ in frames])


def controller_stream(parsed: list[dict], lines: list[int]) -> ControllerStream:
    """The stream of parsed controller frames (parse_controller_frame); a button never named is never pressed."""
    names = sorted({name for p in parsed for name in p["buttons"]})
    return ControllerStream(
        np.array([p["t"] for p in parsed]),
        np.array([p["pose"][:3] for p in parsed]),
        np.array([p["pose"][3:] for p in parsed]),
        np.array([p["tracked"] for p in parsed], bool),
        {name: np.array([bool(p["buttons"].get(name, False)) for p in parsed], bool) for name in names},
        np.array([p["trigger"] for p in parsed]),
        np.array([p["grip"] for p in parsed]),
        np.array([p["thumbstick"] for p in parsed]),
        np.asarray(lines),
    )


def order_frames(stream, path: Path):
    """Sort slightly out-of-order frames, drop duplicates; refuse time running backwards.

    Returns the cleaned stream and counts {"reordered": n, "duplicates": n}.
    """
    t = stream.t
    running_max = np.maximum.accumulate(t)
    back = running_max - t
    if np.any(back > REORDER_WINDOW):
        i = int(np.argmax(back > REORDER_WINDOW))
        raise LogError(
            path,
            int(stream.lines[i]),
            f"timestamps go backwards by {back[i]:.3f} s (from {running_max[i]:.3f} to {t[i]:.3f}); a clock reset splits a recording into two logs",
        )
    if len(t) < 2 or np.all(t[1:] > t[:-1]):
        return stream, {"reordered": 0, "duplicates": 0}  # the usual log: in order, nothing to copy
    reordered = int(np.sum(back > 0))
    order = np.argsort(t, kind="stable")
    t_sorted = t[order]
    # Of frames with equal timestamps keep the last one written.
    keep = np.append(t_sorted[1:] != t_sorted[:-1], True)
    duplicates = int(np.sum(~keep))
    return take(stream, order[keep]), {"reordered": reordered, "duplicates": duplicates}


def take(stream, index: np.ndarray):
    """The frames `index` of a stream (a HandStream or ControllerStream), as a stream of the same kind."""
    return type(stream)(
        **{
            name: ({k: v[index] for k, v in value.items()} if isinstance(value, dict) else value[index])
            for name, value in stream.__dict__.items()
        }
    )


def openxr_hand(log: RawLog) -> tuple[np.ndarray, np.ndarray]:
    """The hand stream's positions and quaternions in OpenXR's right-handed frame."""
    stream = log.stream
    assert isinstance(stream, HandStream), f"{log.path}: not a hand log"
    if log.header.coordinates == "unity":
        return unity_to_openxr_positions(stream.positions), unity_to_openxr_quats(stream.quats)
    return stream.positions, stream.quats


def write_jsonl(path: str | Path, header: dict, frames: Sequence[dict | bytes]) -> Path:
    """Write a raw log atomically (aside, then renamed into place); a frame given as bytes is its
    line's JSON, already encoded."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    header = dict(header, format=FORMAT, version=VERSIONS[-1])
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(json.dumps(header, separators=(",", ":"), allow_nan=False) + "\n")
            for frame in frames:
                line = (
                    frame.decode("utf-8")
                    if isinstance(frame, bytes)
                    else json.dumps(frame, separators=(",", ":"), allow_nan=False)
                )
                f.write(line + "\n")
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path

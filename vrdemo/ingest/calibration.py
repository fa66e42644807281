"""Operator calibration: one person's feature ranges, from logs of a few poses.

`vrdemo calibrate LOGS --operator NAME` reads one hand-tracking log per pose (the
pose named by the header's `calibration_pose`, else by the file name containing it):

  flat          flat open hand, fingers together: every closure's low end
  fist          the closures' and curls' high end
  spread        fingers fanned wide: the spread's high end
  pinch         thumb tip on index tip
  thumb_across  thumb laid across the palm: with the pinch, the opposition's high end

and writes `<out>/<operator>.yaml` with the anatomical mapping's ranges (median of
each log's tracked frames). Ingest applies it by name: a log header's
`operator_calibration` or the config's `retarget.operator_calibration`, looked up in
`retarget.calibration_dir`. A calibration that cannot be a person's (a fist that is
not closed, a range that is empty or inverted, a pose of the other hand) is refused
with what is wrong.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
import yaml

from vrdemo import jsonsafe
from vrdemo.config import ConfigError
from vrdemo.ingest.retarget import ANATOMICAL_FEATURES, SPREAD_REST, log_features
from vrdemo.readers import LogError, RawLog
from vrdemo.readers.raw_log import SAFE_NAME

POSES = ("flat", "fist", "spread", "pinch", "thumb_across")
CALIBRATION_FORMAT = "vrdemo.operator_calibration"
MIN_CLOSING = 1.0  # rad of closure a fist must add to the flat hand (a real one adds about 3)
MIN_SPAN = {
    "spread": 0.15,
    "index_closure": 1.0,
    "middle_closure": 1.0,
    "index_curl": 0.5,
    "middle_curl": 0.5,
    "thumb_opposition": 0.1,
    "thumb_curl": 0.2,
}


def pose_of(log: RawLog) -> str | None:
    named = log.header.extra.get("calibration_pose")
    if named is not None:
        return named
    stem = log.path.name.lower().replace("-", "_")
    found = [p for p in POSES if p in stem]
    return max(found, key=len) if found else None


def pose_features(logs: list[RawLog]) -> tuple[dict[str, np.ndarray], str]:
    """{pose: median features of its tracked frames}, and the hand; checks one log per pose, one hand."""
    by_pose: dict[str, RawLog] = {}
    for log in logs:
        if log.header.input != "hand_tracking":
            raise LogError(log.path, 1, "calibration needs hand-tracking logs")
        pose = pose_of(log)
        if pose not in POSES:
            raise LogError(
                log.path,
                1,
                f"which pose is this? name it in the header (calibration_pose: one of {', '.join(POSES)}) or the file name",
            )
        if pose in by_pose:
            raise LogError(log.path, 1, f"a second {pose} log (the first: {by_pose[pose].path})")
        by_pose[pose] = log
    missing = [p for p in POSES if p not in by_pose]
    if missing:
        raise ConfigError(f"calibration needs one log of each pose; missing: {', '.join(missing)}")
    hands = {log.header.hand for log in by_pose.values()}
    if len(hands) > 1:
        detail = ", ".join(f"{p}: {log.header.hand} ({log.path.name})" for p, log in by_pose.items())
        raise ConfigError(f"the poses are of different hands ({detail}); calibrate one hand at a time")
    out = {}
    for pose, log in by_pose.items():
        tracked = log.stream.tracked
        if not tracked.any():
            raise LogError(log.path, None, "no tracked frame")
        out[pose] = np.median(log_features(log, "anatomical")[tracked], axis=0)
    return out, hands.pop()


def ranges_from_poses(poses: dict[str, np.ndarray]) -> dict[str, list[float]]:
    """The anatomical features' [low, high] from the poses' median features; refuses what no hand does."""
    f = {pose: dict(zip(ANATOMICAL_FEATURES, values)) for pose, values in poses.items()}
    closing = min(
        f["fist"]["index_closure"] - f["flat"]["index_closure"],
        f["fist"]["middle_closure"] - f["flat"]["middle_closure"],
    )
    if closing < MIN_CLOSING:
        raise ConfigError(
            f"the fist is not closed: its fingers close {closing:.2f} rad more than the flat hand's "
            f"(index {f['fist']['index_closure']:.2f} vs {f['flat']['index_closure']:.2f}; a fist adds about 3); record the fist again"
        )
    ranges = {
        "spread": [f["flat"]["spread"] + SPREAD_REST * 0.5, f["spread"]["spread"]],
        "index_closure": [f["flat"]["index_closure"], f["fist"]["index_closure"]],
        "middle_closure": [f["flat"]["middle_closure"], f["fist"]["middle_closure"]],
        "index_curl": [f["flat"]["index_curl"], f["fist"]["index_curl"]],
        "middle_curl": [f["flat"]["middle_curl"], f["fist"]["middle_curl"]],
        "thumb_opposition": [
            f["flat"]["thumb_opposition"],
            max(f["pinch"]["thumb_opposition"], f["thumb_across"]["thumb_opposition"]),
        ],
        "thumb_curl": [f["flat"]["thumb_curl"], f["fist"]["thumb_curl"]],
    }
    for name, (low, high) in ranges.items():
        if not high - low >= MIN_SPAN[name]:
            raise ConfigError(
                f"calibration: {name} spans [{low:.2f}, {high:.2f}], "
                f"{'inverted' if high < low else 'too little'} (at least {MIN_SPAN[name]} expected); record its poses again"
            )
    return {name: [round(float(lo), 4), round(float(hi), 4)] for name, (lo, hi) in ranges.items()}


def calibrate(logs: list[RawLog], operator: str) -> dict:
    """The operator's calibration (the file's content) from one log per pose."""
    if not SAFE_NAME.match(operator):
        raise ConfigError(f"operator {operator!r} is not a safe name (letters, digits, . _ -; at most 64)")
    poses, hand = pose_features(logs)
    return {
        "format": CALIBRATION_FORMAT,
        "version": 1,
        "operator": operator,
        "hand": hand,
        "method": "anatomical",
        "ranges": ranges_from_poses(poses),
        "poses": {pose_of(log): {"file": log.path.name, "sha256": log.sha256} for log in logs},
    }


def calibration_path(folder: str | Path, operator: str) -> Path:
    if not SAFE_NAME.match(operator):
        raise ConfigError(f"operator calibration {operator!r} is not a safe name")
    return Path(folder) / f"{operator}.yaml"


def write_calibration(folder: str | Path, calibration: dict) -> Path:
    """Write aside, then rename into place."""
    path = calibration_path(folder, calibration["operator"])
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    with os.fdopen(fd, "w") as f:
        yaml.safe_dump(calibration, f, sort_keys=False)
    os.replace(tmp, path)
    return path


def load_calibration(
    folder: str | Path, operator: str, hand: str | None = None
) -> dict[str, tuple[float, float]]:
    """An operator's ranges {feature: (low, high)}; checks the file and, given one, the hand."""
    path = calibration_path(folder, operator)
    if not path.is_file():
        raise ConfigError(
            f"{path}: no calibration for operator {operator!r} (make one with vrdemo calibrate)"
        )
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not YAML ({_first_line(exc)})") from None
    if (
        not isinstance(data, dict)
        or data.get("format") != CALIBRATION_FORMAT
        or not isinstance(data.get("ranges"), dict)
    ):
        raise ConfigError(f"{path}: not a vrdemo operator calibration")
    if hand is not None and data.get("hand") != hand:
        raise ConfigError(
            f"{path}: calibrated on the {data.get('hand')} hand, the log tracks the {hand} hand"
        )
    out = {}
    for name, value in data["ranges"].items():
        if name not in ANATOMICAL_FEATURES or not isinstance(value, list) or len(value) != 2:
            raise ConfigError(
                f"{path}: ranges: {name}: expected one of {', '.join(ANATOMICAL_FEATURES)} with [low, high]"
            )
        if not all(map(jsonsafe.number, value)):  # YAML's .inf / .nan, or true where a number belongs
            raise ConfigError(f"{path}: ranges: {name}: low and high must be finite numbers, got {value}")
        if not float(value[1]) > float(value[0]):
            raise ConfigError(f"{path}: ranges: {name}: empty or inverted range {value}")
        out[name] = (float(value[0]), float(value[1]))
    return out


def read_feature_ranges(path: str | Path) -> dict[str, tuple[float, ...]]:
    """A YAML of an operator's hand feature ranges {feature: [low, high]} (`vrdemo record --calibration`)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such calibration file")
    try:
        ranges = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not YAML ({_first_line(exc)})") from None
    if not isinstance(ranges, dict):
        raise ConfigError(f"{path}: expected a mapping of feature: [low, high]")
    for name, value in ranges.items():
        if not (isinstance(value, list) and len(value) == 2 and all(map(jsonsafe.number, value))):
            raise ConfigError(f"{path}: {name}: expected [low, high], two finite numbers, got {value!r}")
    return {str(k): (float(v[0]), float(v[1])) for k, v in ranges.items()}


def _first_line(exc: Exception) -> str:
    return " ".join(str(exc).split())

"""Retargeting a human hand to the BarrettHand's 8 joint targets theta.

Step 1, features: from tracked joint positions (any skeleton, via
readers.skeletons) compute seven angles in the hand's own frame, so that where
the hand is and how it is turned do not matter:

  spread        fan angle between index and little finger in the palm plane
  index_mcp     index knuckle flexion (proximal bone below the palm plane)
  middle_mcp    middle knuckle flexion
  index_curl    index PIP + DIP flexion (angles between consecutive bones)
  middle_curl   middle PIP + DIP flexion
  thumb_mcp     thumb MCP flexion
  thumb_ip      thumb IP flexion

The hand frame: x from the wrist to the middle knuckle, y out of the back of
the hand (from the index and little knuckles, sign by handedness), z = x cross y.

Step 2, the mapping table (RetargetConfig.mapping, one row per robot joint):
theta = robot_low + (f - human_low) / (human_high - human_low) * (robot_high -
robot_low), clipped to the robot range. One feature may drive several robot
joints (the spread drives both F1 and F2 spread, as the paper's Fig. 4 maps one
human joint onto two). The human ranges are per-operator calibration: a log's
header may carry its own (`calibration`), a config file may override them.

The inverse (theta -> features) serves the scripted operator, which must produce
human motion that retargets to what the expert wanted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vrdemo.config import ConfigError, field

FEATURES = ("spread", "index_mcp", "middle_mcp", "index_curl", "middle_curl", "thumb_mcp", "thumb_ip")
ROBOT_JOINTS = ("f1_spread", "f2_spread", "f1_prox", "f2_prox", "f3_prox", "f1_dist", "f2_dist", "f3_dist")
ROBOT_RANGES = {"f1_spread": (0.0, 3.1416), "f2_spread": (0.0, 3.1416), "f1_prox": (0.0, 2.44), "f2_prox": (0.0, 2.44),
                "f3_prox": (0.0, 2.44), "f1_dist": (0.0, 0.84), "f2_dist": (0.0, 0.84), "f3_dist": (0.0, 0.84)}


@dataclass
class MappingRow:
    """One robot joint driven by one human feature, linearly between two ranges."""

    robot: str = field("f1_prox", doc="BarrettHand joint (branch name).")
    feature: str = field("index_mcp", doc="Human feature that drives it (retarget.FEATURES).")
    human: tuple[float, float] = field((0.0, 1.4), doc="Feature range (rad) of a typical operator: low maps to robot low, high to robot high. Per-operator calibration replaces it.")
    robot_range: tuple[float, float] | None = field(None, doc="Robot range (rad) it maps onto; the joint's limits when null.")


def default_mapping() -> list[MappingRow]:
    return [
        MappingRow("f1_spread", "spread", (0.0, 0.9)),
        MappingRow("f2_spread", "spread", (0.0, 0.9)),
        MappingRow("f1_prox", "index_mcp", (0.0, 1.4)),
        MappingRow("f2_prox", "middle_mcp", (0.0, 1.4)),
        MappingRow("f3_prox", "thumb_mcp", (0.0, 0.9)),
        MappingRow("f1_dist", "index_curl", (0.0, 2.0)),
        MappingRow("f2_dist", "middle_curl", (0.0, 2.0)),
        MappingRow("f3_dist", "thumb_ip", (0.0, 1.1)),
    ]


@dataclass
class RetargetConfig:
    """Human hand -> BarrettHand mapping (docs/ingest.md)."""

    mapping: list[MappingRow] = field(factory=default_mapping, doc="One row per BarrettHand joint: which human feature drives it and over which ranges. The spread drives both F1 and F2 spread; the thumb drives F3 (the hand's opposing finger).")
    calibration: dict[str, tuple[float, float]] = field(factory=dict, doc="Per-operator feature ranges {feature: [low, high]} that replace the table's human ranges (a log header's own calibration is applied first, this on top).")
    smoothing: float = field(0.7, doc="Exponential smoothing of theta at the decision rate: theta_k = s * theta_(k-1) + (1 - s) * retargeted_k. Hand tracking jitters by a few millimetres, which a 4 cm finger bone turns into a few hundredths of a radian, about the dead band of one action step; 0.7 cuts that jitter to about 40% for a lag of about 3 decisions (60 ms). 0 turns it off.")

    def validate(self) -> None:
        if not 0 <= self.smoothing < 1:
            raise ConfigError(f"smoothing must lie in [0, 1), got {self.smoothing}")
        robots = [row.robot for row in self.mapping]
        if sorted(robots) != sorted(ROBOT_JOINTS):
            raise ConfigError(f"mapping: needs exactly one row per BarrettHand joint ({', '.join(ROBOT_JOINTS)}), got {', '.join(robots)}")
        for row in self.mapping:
            if row.feature not in FEATURES:
                raise ConfigError(f"mapping: {row.robot}: unknown feature {row.feature!r}; features: {', '.join(FEATURES)}")
            if row.human[1] <= row.human[0]:
                raise ConfigError(f"mapping: {row.robot}: human range must rise, got {list(row.human)}")
        for name, (lo, hi) in self.calibration.items():
            if name not in FEATURES:
                raise ConfigError(f"calibration: unknown feature {name!r}; features: {', '.join(FEATURES)}")
            if hi <= lo:
                raise ConfigError(f"calibration: {name}: range must rise, got {[lo, hi]}")


class HandRetargeter:
    """Features <-> theta with one operator's calibration applied."""

    def __init__(self, config: RetargetConfig | None = None, calibration: dict | None = None):
        self.config = config or RetargetConfig()
        self.config.validate()
        ranges = {**{k: tuple(v) for k, v in (calibration or {}).items()}, **self.config.calibration}
        for name, value in ranges.items():
            if name not in FEATURES or len(value) != 2 or not value[1] > value[0]:
                raise ConfigError(f"calibration: bad range for {name!r}: {value!r}")
        order = {name: i for i, name in enumerate(ROBOT_JOINTS)}
        rows = sorted(self.config.mapping, key=lambda r: order[r.robot])
        self.feature_index = np.array([FEATURES.index(r.feature) for r in rows])
        self.human_lo = np.array([ranges.get(r.feature, r.human)[0] for r in rows])
        self.human_hi = np.array([ranges.get(r.feature, r.human)[1] for r in rows])
        robot = [r.robot_range or ROBOT_RANGES[r.robot] for r in rows]
        self.robot_lo = np.array([lo for lo, _ in robot])
        self.robot_hi = np.array([hi for _, hi in robot])

    def theta(self, features: np.ndarray) -> np.ndarray:
        """(T, 7) features -> (T, 8) robot joint targets, clipped to the robot ranges."""
        f = features[:, self.feature_index]
        u = (f - self.human_lo) / (self.human_hi - self.human_lo)
        return np.clip(self.robot_lo + u * (self.robot_hi - self.robot_lo), self.robot_lo, self.robot_hi)

    def features(self, theta: np.ndarray) -> np.ndarray:
        """(T, 8) theta -> (T, 7) features that map back onto it (the first row of each feature)."""
        theta = np.atleast_2d(theta)
        out = np.zeros((len(theta), len(FEATURES)))
        done = set()
        for j, fi in enumerate(self.feature_index):
            if fi in done:
                continue
            done.add(fi)
            u = (theta[:, j] - self.robot_lo[j]) / (self.robot_hi[j] - self.robot_lo[j])
            out[:, fi] = self.human_lo[j] + u * (self.human_hi[j] - self.human_lo[j])
        return out


def smooth(previous: np.ndarray | None, current: np.ndarray, weight: float) -> np.ndarray:
    """One step of the decision-rate smoothing (RetargetConfig.smoothing); previous None starts it."""
    if previous is None or weight == 0:
        return current
    return weight * previous + (1 - weight) * current


def smooth_sequence(theta: np.ndarray, weight: float) -> np.ndarray:
    """smooth() over (K, 8) decisions in order, as live recording applies it tick by tick."""
    out = np.empty_like(theta)
    previous = None
    for k in range(len(theta)):
        previous = out[k] = smooth(previous, theta[k], weight)
    return out


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.arccos(np.clip(np.sum(_unit(a) * _unit(b), axis=-1), -1.0, 1.0))


def hand_frame(joints: dict[str, np.ndarray], hand: str) -> np.ndarray:
    """(T, 3, 3) world-from-hand rotation, columns x (forward), y (back of hand), z."""
    wrist = joints["wrist"]
    x = _unit(joints["middle_proximal"] - wrist)
    a = joints["index_proximal"] - wrist
    little = joints["little_proximal"] - wrist
    back = np.cross(little, a) if hand == "right" else np.cross(a, little)
    y = _unit(back - np.sum(back * x, axis=-1, keepdims=True) * x)
    z = np.cross(x, y)
    return np.stack([x, y, z], axis=-1)


def hand_features(joints: dict[str, np.ndarray], hand: str) -> np.ndarray:
    """(T, 7) features (FEATURES order) from canonical joint positions (T, 3) each."""
    frame = hand_frame(joints, hand)
    side = 1.0 if hand == "right" else -1.0

    def local(v):
        return np.einsum("tji,tj->ti", frame, v)

    def flex_and_abduction(finger):
        d = local(joints[f"{finger}_intermediate"] - joints[f"{finger}_proximal"])
        flex = np.arctan2(-d[:, 1], np.hypot(d[:, 0], d[:, 2]))
        abduction = np.arctan2(d[:, 2], d[:, 0])
        return flex, abduction

    def curl(finger):
        p, i, d, t = (joints[f"{finger}_{j}"] for j in ("proximal", "intermediate", "distal", "tip"))
        return _angle(i - p, d - i) + _angle(d - i, t - d)

    index_flex, index_abd = flex_and_abduction("index")
    middle_flex, _ = flex_and_abduction("middle")
    _, little_abd = flex_and_abduction("little")
    m, p, d, t = (joints[f"thumb_{j}"] for j in ("metacarpal", "proximal", "distal", "tip"))
    return np.stack([
        side * (little_abd - index_abd),
        index_flex,
        middle_flex,
        curl("index"),
        curl("middle"),
        _angle(p - m, d - p),
        _angle(d - p, t - d),
    ], axis=1)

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

Three methods (RetargetConfig.method; docs/ingest.md compares them on real hands):

  joint_angles     the seven features above (mapping 1). Every shipped sample was
                   written by inverting it, so logs of vrdemo synth's scripted
                   operator are read with it.
  anatomical       features built for people (mapping 2, the default for every
                   other log): finger closure = MCP + PIP + DIP (a hook grip
                   closes the finger), thumb opposition from where the thumb tip
                   lies against the index knuckle (the thumb's base joints sit in
                   different places in every skeleton, its tip does not), spread
                   above a relaxed hand's natural fan.
  joint_rotations  the paper's reading (its Fig. 4): joint rotation angles, each
                   joint's orientation relative to its parent's, from the logged
                   quaternions (OpenXR joint axes: openxr26 and webxr25 logs).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vrdemo.config import ConfigError, field
from vrdemo.envs.geometry import quat_to_mat
from vrdemo.envs.hand.model import BARRETT_HAND
from vrdemo.readers import LogError, RawLog
from vrdemo.readers.jsonl import openxr_hand
from vrdemo.readers.skeletons import canonical_positions, joint_index

FEATURES = ("spread", "index_mcp", "middle_mcp", "index_curl", "middle_curl", "thumb_mcp", "thumb_ip")
ANATOMICAL_FEATURES = (
    "spread",
    "index_closure",
    "middle_closure",
    "index_curl",
    "middle_curl",
    "thumb_opposition",
    "thumb_curl",
)
ROTATION_FEATURES = (
    "spread_rot",
    "index_mcp_rot",
    "middle_mcp_rot",
    "index_curl_rot",
    "middle_curl_rot",
    "thumb_mcp_rot",
    "thumb_ip_rot",
)
METHOD_FEATURES = {
    "joint_angles": FEATURES,
    "anatomical": ANATOMICAL_FEATURES,
    "joint_rotations": ROTATION_FEATURES,
}
METHODS = tuple(METHOD_FEATURES)
ALL_FEATURES = tuple(dict.fromkeys(FEATURES + ANATOMICAL_FEATURES + ROTATION_FEATURES))
# Logs that name no method: the scripted operator's were written by inverting mapping 1.
SYNTH_DEVICE_MARK = "vrdemo synth"
ROBOT_HAND = BARRETT_HAND  # the hand the mappings below were written for (envs/robot_hand.py)
ROBOT_JOINTS = ROBOT_HAND.joints
RELAXED_FEATURES = ("index_closure", "middle_closure")  # what a relaxed hand curls without intent
ROBOT_RANGES = ROBOT_HAND.joint_ranges()  # the MJCF's joint ranges (rad)


@dataclass
class MappingRow:
    """One robot joint driven by one human feature, linearly between two ranges."""

    robot: str = field("f1_prox", doc="BarrettHand joint (branch name).")
    feature: str = field("index_mcp", doc="Human feature that drives it (retarget.FEATURES).")
    human: tuple[float, float] = field(
        (0.0, 1.4),
        doc="Feature range (rad) of a typical operator: low maps to robot low, high to robot high. Per-operator calibration replaces it.",
    )
    robot_range: tuple[float, float] | None = field(
        None, doc="Robot range (rad) it maps onto; the joint's limits when null."
    )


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


def default_anatomical_mapping() -> list[MappingRow]:
    return [
        MappingRow("f1_spread", "spread", (0.3, 0.9)),
        MappingRow("f2_spread", "spread", (0.3, 0.9)),
        MappingRow("f1_prox", "index_closure", (0.6, 3.4)),
        MappingRow("f2_prox", "middle_closure", (0.6, 3.4)),
        MappingRow("f3_prox", "thumb_opposition", (0.0, 0.35)),
        MappingRow("f1_dist", "index_curl", (0.2, 2.0)),
        MappingRow("f2_dist", "middle_curl", (0.2, 2.0)),
        MappingRow("f3_dist", "thumb_curl", (0.3, 1.6)),
    ]


def default_rotation_mapping() -> list[MappingRow]:
    return [
        MappingRow(row.robot, ROTATION_FEATURES[FEATURES.index(row.feature)], row.human)
        for row in default_mapping()
    ]


@dataclass
class RetargetConfig:
    """Human hand -> BarrettHand mapping (docs/ingest.md)."""

    method: str = field(
        "auto",
        doc="joint_angles (mapping 1, the shipped samples'), anatomical (mapping 2, built for people), joint_rotations (the paper's joint rotation angles, from the logged orientations) or auto: a log header's retarget_method, else joint_angles for logs of vrdemo synth's scripted operator (written by inverting mapping 1) and anatomical for every other log.",
    )
    mapping: list[MappingRow] = field(
        factory=default_mapping,
        doc="joint_angles: one row per BarrettHand joint, which human feature drives it and over which ranges. The spread drives both F1 and F2 spread; the thumb drives F3 (the hand's opposing finger).",
    )
    anatomical: list[MappingRow] = field(
        factory=default_anatomical_mapping,
        doc="anatomical: the same table over ANATOMICAL_FEATURES. Closures and curls in rad, thumb_opposition in palm lengths, spread rises from a relaxed hand's natural fan (0.3 rad).",
    )
    joint_rotations: list[MappingRow] = field(
        factory=default_rotation_mapping,
        doc="joint_rotations: the same table over ROTATION_FEATURES (joint rotation angles, rad).",
    )
    calibration: dict[str, tuple[float, float]] = field(
        factory=dict,
        doc="Per-operator feature ranges {feature: [low, high]} that replace the table's human ranges (a log header's own calibration is applied first, this on top).",
    )
    operator_calibration: str | None = field(
        None,
        doc="Apply this operator's calibration file (vrdemo calibrate) to every log; a log header's operator_calibration names one for its own log. Its ranges replace the header's calibration; `calibration` above still applies on top.",
    )
    calibration_dir: str = field(
        "calibrations",
        doc="Folder of operator calibration files (<operator>.yaml), relative to where ingest runs.",
    )
    relaxed_closure: float = field(
        0.5,
        doc="anatomical: closure (rad) that a relaxed hand's curled fingers show without intent to grasp. While the thumb is not opposed, index_closure and middle_closure start closing F1 and F2 only this far above their ranges' low ends; the band fades as thumb_opposition rises through grasp_intent, so a grasp or pinch closes as without it. 0.5 leaves the corpus's relaxed hands at 14-16% (docs/ingest.md); 0 turns it off.",
    )
    grasp_intent: tuple[float, float] = field(
        (0.15, 0.4),
        doc="anatomical: thumb_opposition (palm lengths) over which relaxed_closure's band fades: at or below the first the hand shows no grasp, at or above the second it grasps.",
    )
    relaxed_opposition: float = field(
        0.12,
        doc="anatomical: thumb_opposition (palm lengths) that a relaxed thumb shows without intent to grasp: while the fingers are not closing, F3 starts closing only this far above its range's low end; the band fades as the larger finger closure rises through closure_intent. 0.12 leaves the corpus's relaxed thumbs at 9% (docs/ingest.md); 0 turns it off.",
    )
    closure_intent: tuple[float, float] = field(
        (1.5, 2.0),
        doc="anatomical: finger closure (rad, the larger of index_closure and middle_closure) over which relaxed_opposition's band fades.",
    )
    smoothing: float = field(
        0.7,
        doc="Exponential smoothing of theta at the decision rate: theta_k = s * theta_(k-1) + (1 - s) * retargeted_k. Hand tracking jitters by a few millimetres, which a 4 cm finger bone turns into a few hundredths of a radian, about the dead band of one action step; 0.7 cuts that jitter to about 40% for a lag of about 3 decisions (60 ms). 0 turns it off.",
    )

    def validate(self) -> None:
        if not 0 <= self.smoothing < 1:
            raise ConfigError(f"smoothing must lie in [0, 1), got {self.smoothing}")
        if self.relaxed_closure < 0:
            raise ConfigError(f"relaxed_closure must not be negative, got {self.relaxed_closure}")
        if self.relaxed_opposition < 0:
            raise ConfigError(f"relaxed_opposition must not be negative, got {self.relaxed_opposition}")
        for name in ("grasp_intent", "closure_intent"):
            lo, hi = getattr(self, name)
            if not lo < hi:
                raise ConfigError(f"{name} must rise, got {[lo, hi]}")
        if self.method not in ("auto", *METHODS):
            raise ConfigError(f"method must be auto or one of {', '.join(METHODS)}, got {self.method!r}")
        for method in METHODS:
            key = self.table_key(method)
            rows = self.table(method)
            robots = [row.robot for row in rows]
            if sorted(robots) != sorted(ROBOT_JOINTS):
                raise ConfigError(
                    f"{key}: needs exactly one row per BarrettHand joint ({', '.join(ROBOT_JOINTS)}), got {', '.join(robots)}"
                )
            for row in rows:
                if row.feature not in METHOD_FEATURES[method]:
                    raise ConfigError(
                        f"{key}: {row.robot}: unknown feature {row.feature!r}; features: {', '.join(METHOD_FEATURES[method])}"
                    )
                if row.human[1] <= row.human[0]:
                    raise ConfigError(f"{key}: {row.robot}: human range must rise, got {list(row.human)}")
        for name, (lo, hi) in self.calibration.items():
            if name not in ALL_FEATURES:
                raise ConfigError(
                    f"calibration: unknown feature {name!r}; features: {', '.join(ALL_FEATURES)}"
                )
            if hi <= lo:
                raise ConfigError(f"calibration: {name}: range must rise, got {[lo, hi]}")

    @staticmethod
    def table_key(method: str) -> str:
        return "mapping" if method == "joint_angles" else method

    def table(self, method: str) -> list[MappingRow]:
        return getattr(self, self.table_key(method))

    def method_for(self, header) -> str:
        """The method that reads a log with this header (LogHeader): see `method`."""
        if self.method != "auto":
            return self.method
        named = header.extra.get("retarget_method")
        if named is not None:
            if named not in METHODS:
                raise ConfigError(
                    f"header: retarget_method must be one of {', '.join(METHODS)}, got {named!r}"
                )
            return named
        return "joint_angles" if SYNTH_DEVICE_MARK in header.device else "anatomical"


class HandRetargeter:
    """Features <-> theta with one operator's calibration applied."""

    def __init__(
        self,
        config: RetargetConfig | None = None,
        calibration: dict | None = None,
        method: str = "joint_angles",
    ):
        self.config = config or RetargetConfig()
        self.config.validate()
        if method not in METHODS:
            raise ConfigError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
        self.method = method
        features = METHOD_FEATURES[method]
        ranges = {**{k: tuple(v) for k, v in (calibration or {}).items()}, **self.config.calibration}
        for name, value in ranges.items():
            if name not in ALL_FEATURES or len(value) != 2 or not value[1] > value[0]:
                raise ConfigError(f"calibration: bad range for {name!r}: {value!r}")
        order = {name: i for i, name in enumerate(ROBOT_JOINTS)}
        rows = sorted(self.config.table(method), key=lambda r: order[r.robot])
        self.feature_index = np.array([features.index(r.feature) for r in rows])
        self.n_features = len(features)
        self.human_lo = np.array([ranges.get(r.feature, r.human)[0] for r in rows])
        self.human_hi = np.array([ranges.get(r.feature, r.human)[1] for r in rows])
        robot = [r.robot_range or ROBOT_RANGES[r.robot] for r in rows]
        self.robot_lo = np.array([lo for lo, _ in robot])
        self.robot_hi = np.array([hi for _, hi in robot])
        # The relaxed hand's band: on the rows the finger closures drive, gated by the thumb's opposition.
        anatomical = method == "anatomical"
        fingers = [anatomical and r.feature in RELAXED_FEATURES for r in rows]
        thumb = [anatomical and r.feature == "thumb_opposition" for r in rows]
        self.finger_band = np.where(fingers, self.config.relaxed_closure, 0.0)
        self.thumb_band = np.where(thumb, self.config.relaxed_opposition, 0.0)
        self.closures = [features.index(f) for f in RELAXED_FEATURES] if anatomical else []
        self.opposition = features.index("thumb_opposition") if anatomical else None

    def theta(self, features: np.ndarray) -> np.ndarray:
        """(T, 7) features -> (T, 8) robot joint targets, clipped to the robot ranges."""
        f = features[:, self.feature_index]
        lo = self.human_lo
        if self.opposition is not None:  # a relaxed hand's bands, each faded by the other side's intent
            thumb_intent = _rise(features[:, self.opposition], self.config.grasp_intent)
            finger_intent = _rise(features[:, self.closures].max(axis=1), self.config.closure_intent)
            lo = (
                lo
                + self.finger_band * (1 - thumb_intent)[:, None]
                + self.thumb_band * (1 - finger_intent)[:, None]
            )
        u = np.clip((f - lo) / (self.human_hi - lo), 0.0, None)
        return np.clip(self.robot_lo + u * (self.robot_hi - self.robot_lo), self.robot_lo, self.robot_hi)

    def features(self, theta: np.ndarray) -> np.ndarray:
        """(T, 8) theta -> (T, 7) features that map back onto it (the first row of each feature)."""
        theta = np.atleast_2d(theta)
        out = np.zeros((len(theta), self.n_features))
        done = set()
        for j, fi in enumerate(self.feature_index):
            if fi in done:
                continue
            done.add(fi)
            u = (theta[:, j] - self.robot_lo[j]) / (self.robot_hi[j] - self.robot_lo[j])
            out[:, fi] = self.human_lo[j] + u * (self.human_hi[j] - self.human_lo[j])
        return out


def _rise(value: np.ndarray, span: tuple[float, float]) -> np.ndarray:
    """0 at or below span's low end, 1 at or above its high end, linear between."""
    return np.clip((value - span[0]) / (span[1] - span[0]), 0.0, 1.0)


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


def knuckle_angles(
    joints: dict[str, np.ndarray], frame: np.ndarray, finger: str
) -> tuple[np.ndarray, np.ndarray]:
    """(T,) flexion below the palm plane and abduction (in it) of a finger's proximal bone."""
    d = np.einsum("tji,tj->ti", frame, joints[f"{finger}_intermediate"] - joints[f"{finger}_proximal"])
    flex = np.arctan2(-d[:, 1], np.hypot(d[:, 0], d[:, 2]))
    abduction = np.arctan2(d[:, 2], d[:, 0])
    return flex, abduction


def hand_features(joints: dict[str, np.ndarray], hand: str) -> np.ndarray:
    """(T, 7) features (FEATURES order) from canonical joint positions (T, 3) each."""
    frame = hand_frame(joints, hand)
    side = 1.0 if hand == "right" else -1.0

    def local(v):
        return np.einsum("tji,tj->ti", frame, v)

    def flex_and_abduction(finger):
        return knuckle_angles(joints, frame, finger)

    def curl(finger):
        p, i, d, t = (joints[f"{finger}_{j}"] for j in ("proximal", "intermediate", "distal", "tip"))
        return _angle(i - p, d - i) + _angle(d - i, t - d)

    index_flex, index_abd = flex_and_abduction("index")
    middle_flex, _ = flex_and_abduction("middle")
    _, little_abd = flex_and_abduction("little")
    m, p, d, t = (joints[f"thumb_{j}"] for j in ("metacarpal", "proximal", "distal", "tip"))
    return np.stack(
        [
            side * (little_abd - index_abd),
            index_flex,
            middle_flex,
            curl("index"),
            curl("middle"),
            _angle(p - m, d - p),
            _angle(d - p, t - d),
        ],
        axis=1,
    )


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    s = np.clip(np.sum((p - a) * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), 1e-12), 0.0, 1.0)
    return np.linalg.norm(p - (a + s[:, None] * ab), axis=-1)


def thumb_tip_in_palm_lengths(joints: dict[str, np.ndarray], hand: str) -> np.ndarray:
    """(T, 3) the thumb tip relative to the index knuckle, in the hand frame, in palm lengths
    (wrist to middle knuckle), the lateral axis turned so +z points to the little finger on either hand."""
    frame = hand_frame(joints, hand)
    side = 1.0 if hand == "right" else -1.0
    palm = np.linalg.norm(joints["middle_proximal"] - joints["wrist"], axis=-1, keepdims=True)
    tip = np.einsum("tji,tj->ti", frame, joints["thumb_tip"] - joints["index_proximal"]) / palm
    return tip * np.array([1.0, 1.0, side])


SPREAD_REST = 0.3  # rad: a relaxed hand's natural fan of index and little finger
# thumb_opposition: the tip's swing past the index knuckle towards the little finger, plus half
# of its depth below the palm beyond this many palm lengths (a relaxed thumb hangs that low),
# plus its touch of the index or middle fingertip.
THUMB_REST_DEPTH = 0.35
# palm lengths: a thumb tip this far from the index and middle fingertips touches nothing
THUMB_TOUCH_REACH = 0.3
THUMB_TOUCH_WEIGHT = 0.35  # a touch adds as much opposition as the table's whole range


def thumb_touch(joints: dict[str, np.ndarray]) -> np.ndarray:
    """(T,) 0..1: how close the thumb tip is to the index or middle finger's last bone (1: touching),
    the approach of a pinch, which a thumb that meets the index below its knuckle (as Leap's do)
    shows better than where the tip lies."""
    palm = np.linalg.norm(joints["middle_proximal"] - joints["wrist"], axis=-1)
    gap = np.min(
        [
            _segment_distance(joints["thumb_tip"], joints[f"{f}_distal"], joints[f"{f}_tip"])
            for f in ("index", "middle")
        ],
        axis=0,
    )
    return np.clip(1.0 - gap / (THUMB_TOUCH_REACH * palm), 0.0, 1.0)


def anatomical_features(joints: dict[str, np.ndarray], hand: str) -> np.ndarray:
    """(T, 7) ANATOMICAL_FEATURES from canonical joint positions (T, 3) each.

    Closure sums the knuckle's flexion below the palm plane and the PIP and DIP
    bends, so a hook grip (knuckles straight, fingers curled) closes as much as a
    fist's knuckles do. The thumb's opposition uses only its tip, the knuckles and
    the wrist: skeletons disagree on where the thumb's base joints sit (Leap's
    thumb has a zero-length metacarpal, OVR adds a trapezium), never on the tip.
    """
    v1 = hand_features(joints, hand)
    spread, index_mcp, middle_mcp, index_curl, middle_curl, thumb_mcp, thumb_ip = v1.T
    # A finger bent down at its knuckle shows the palm plane only a short shadow of its
    # proximal bone, whose fan angle is then noise: weigh the spread by that shadow.
    little_mcp, _ = knuckle_angles(joints, hand_frame(joints, hand), "little")
    shadow = np.clip(np.cos(index_mcp) * np.cos(little_mcp), 0.0, 1.0) ** 2
    spread = SPREAD_REST + (spread - SPREAD_REST) * shadow
    tip = thumb_tip_in_palm_lengths(joints, hand)
    opposition = (
        tip[:, 2]
        + 0.5 * np.maximum(0.0, -tip[:, 1] - THUMB_REST_DEPTH)
        + THUMB_TOUCH_WEIGHT * thumb_touch(joints)
    )
    return np.stack(
        [
            spread,
            index_mcp + index_curl,
            middle_mcp + middle_curl,
            index_curl,
            middle_curl,
            opposition,
            thumb_mcp + thumb_ip,
        ],
        axis=1,
    )


def _xyzw_to_matrix(q: np.ndarray) -> np.ndarray:
    return quat_to_mat(np.concatenate([q[..., 3:], q[..., :3]], axis=-1))  # it takes w, x, y, z


def rotation_features(quats: dict[str, np.ndarray], hand: str) -> np.ndarray:
    """(T, 7) ROTATION_FEATURES: the paper's reading, joint rotation angles from orientations.

    `quats` maps canonical joints (metacarpals included) to (T, 4) x, y, z, w in
    OpenXR's joint axes (+Z along the bone away from the tip, +Y out of the back of
    the hand, +X = Y x Z). Each joint's rotation relative to its parent joint is
    read about two axes: flexion (the bone turning palmwards about X) and
    abduction (about Y, towards the little finger positive on either hand).
    """
    side = 1.0 if hand == "right" else -1.0
    rot = {name: _xyzw_to_matrix(q) for name, q in quats.items()}

    def relative(parent, child):
        r = np.einsum("tji,tjk->tik", rot[parent], rot[child])
        towards_tip = -r[:, :, 2]
        flexion = np.arctan2(-towards_tip[:, 1], -towards_tip[:, 2])
        abduction = side * np.arctan2(towards_tip[:, 0], -towards_tip[:, 2])
        return flexion, abduction

    index_mcp, index_abd = relative("index_metacarpal", "index_proximal")
    middle_mcp, _ = relative("middle_metacarpal", "middle_proximal")
    _, little_abd = relative("little_metacarpal", "little_proximal")

    def curl(finger):
        return (
            relative(f"{finger}_proximal", f"{finger}_intermediate")[0]
            + relative(f"{finger}_intermediate", f"{finger}_distal")[0]
        )

    return np.stack(
        [
            little_abd - index_abd,
            index_mcp,
            middle_mcp,
            curl("index"),
            curl("middle"),
            relative("thumb_metacarpal", "thumb_proximal")[0],
            relative("thumb_proximal", "thumb_distal")[0],
        ],
        axis=1,
    )


ROTATION_JOINTS = (
    "thumb_metacarpal",
    "thumb_proximal",
    "thumb_distal",
    *[f"{f}_{j}" for f in ("index", "middle", "little") for j in ("metacarpal", "proximal")],
    *[f"{f}_{j}" for f in ("index", "middle") for j in ("intermediate", "distal")],
)


def method_features(
    method: str, joints: dict[str, np.ndarray], quats: dict[str, np.ndarray] | None, hand: str
) -> np.ndarray:
    """(T, 7) the features `method` maps (METHOD_FEATURES[method] order)."""
    if method == "joint_angles":
        return hand_features(joints, hand)
    if method == "anatomical":
        return anatomical_features(joints, hand)
    if quats is None:
        raise ConfigError(
            "the joint_rotations method reads joint orientations in OpenXR's joint axes (openxr26 or webxr25 logs)"
        )
    return rotation_features(quats, hand)


def log_features(log: RawLog, method: str) -> np.ndarray:
    """(T, 7) the features `method` maps, of every frame of a hand-tracking log."""
    positions, quats = openxr_hand(log)
    skeleton = log.header.skeleton
    assert skeleton is not None  # a hand-tracking header names its skeleton
    joints = canonical_positions(positions, skeleton, "openxr")
    rotations = None
    if method == "joint_rotations":
        if skeleton not in ("openxr26", "webxr25"):
            raise LogError(
                log.path,
                None,
                f"the joint_rotations method reads OpenXR joint axes; a {skeleton} log has its runtime's own",
            )
        index = joint_index(skeleton)
        rotations = {name: quats[:, index[name]] for name in ROTATION_JOINTS}
    return method_features(method, joints, rotations, log.header.hand)

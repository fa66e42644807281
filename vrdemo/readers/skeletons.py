"""Hand-tracking skeletons of Meta Quest logs and the canonical joint set vrdemo reads.

Three layouts reach us (DESIGN.md):

- `openxr26`: XR_EXT_hand_tracking, 26 joints (PALM, WRIST, then thumb
  metacarpal/proximal/distal/tip, then index, middle, ring, little each
  metacarpal/proximal/intermediate/distal/tip); right-handed, +Y up, -Z forward.
- `webxr25`: WebXR hand input, 25 joints, the OpenXR list without PALM; same axes.
- `ovr24`: Meta's OVRSkeleton legacy hand, 24 bones (WristRoot, ForearmStub,
  Thumb0-3, Index1-3, Middle1-3, Ring1-3, Pinky0-3, then the five tips), in
  Unity's left-handed frame: OpenXR <-> Unity is p = (x, y, -z), q = (-x, -y, z, w).

Retargeting works on joint *positions* in the right-handed OpenXR frame, under
canonical names, so it does not depend on each runtime's bone-axis conventions.
The 24- and 26-joint Meta layouts share ids, so a log must say which it holds;
vrdemo never guesses between them (readers check the count against the header).
"""

from __future__ import annotations

import numpy as np

FINGERS = ("index", "middle", "ring", "little")
OPENXR26 = ["palm", "wrist", "thumb_metacarpal", "thumb_proximal", "thumb_distal", "thumb_tip"] + [
    f"{f}_{j}" for f in FINGERS for j in ("metacarpal", "proximal", "intermediate", "distal", "tip")
]
WEBXR25 = OPENXR26[1:]
# OVR bone -> canonical joint: each OVR bone's position is the joint where it starts.
OVR24 = (
    "wrist",
    "forearm_stub",
    "thumb_trapezium",
    "thumb_metacarpal",
    "thumb_proximal",
    "thumb_distal",
    "index_proximal",
    "index_intermediate",
    "index_distal",
    "middle_proximal",
    "middle_intermediate",
    "middle_distal",
    "ring_proximal",
    "ring_intermediate",
    "ring_distal",
    "little_metacarpal",
    "little_proximal",
    "little_intermediate",
    "little_distal",
    "thumb_tip",
    "index_tip",
    "middle_tip",
    "ring_tip",
    "little_tip",
)
SKELETONS: dict[str, tuple[str, ...]] = {
    "openxr26": tuple(OPENXR26),
    "webxr25": tuple(WEBXR25),
    "ovr24": OVR24,
}
COORDINATES = ("openxr", "unity")
# WebXR's own joint names, for readers of WebXR logs that name their joints.
WEBXR_NAMES = ["wrist", "thumb-metacarpal", "thumb-phalanx-proximal", "thumb-phalanx-distal", "thumb-tip"] + [
    f"{f}-{j}"
    for f in ("index-finger", "middle-finger", "ring-finger", "pinky-finger")
    for j in ("metacarpal", "phalanx-proximal", "phalanx-intermediate", "phalanx-distal", "tip")
]
# The joints retargeting needs; every skeleton has them.
REQUIRED = (
    "wrist",
    "thumb_metacarpal",
    "thumb_proximal",
    "thumb_distal",
    "thumb_tip",
    *[f"{f}_{j}" for f in FINGERS for j in ("proximal", "intermediate", "distal", "tip")],
)


def joint_index(skeleton: str) -> dict[str, int]:
    return {name: i for i, name in enumerate(SKELETONS[skeleton])}


def unity_to_openxr_positions(p: np.ndarray) -> np.ndarray:
    return p * np.array([1.0, 1.0, -1.0])


def unity_to_openxr_quats(q_xyzw: np.ndarray) -> np.ndarray:
    return q_xyzw * np.array([-1.0, -1.0, 1.0, 1.0])


def canonical_positions(positions: np.ndarray, skeleton: str, coordinates: str) -> dict[str, np.ndarray]:
    """{canonical joint: (T, 3) positions in OpenXR's right-handed frame} for the REQUIRED joints."""
    if coordinates == "unity":
        positions = unity_to_openxr_positions(positions)
    index = joint_index(skeleton)
    return {name: positions[:, index[name]] for name in REQUIRED}


def from_canonical(joints: dict[str, np.ndarray], skeleton: str, coordinates: str) -> np.ndarray:
    """(T, J, 3) positions laid out for `skeleton` (the inverse, for the scripted operator).

    Joints the canonical set lacks are placed where they sit anatomically: the
    palm between wrist and middle knuckle, metacarpals a third of the way from the
    wrist to their knuckle, the forearm stub and trapezium behind the wrist/thumb.
    """
    wrist = joints["wrist"]
    extra = {
        "palm": (wrist + joints["middle_proximal"]) / 2,
        "forearm_stub": wrist - (joints["middle_proximal"] - wrist) * 0.5,
        "thumb_trapezium": wrist + (joints["thumb_metacarpal"] - wrist) * 0.5,
    }
    for f in FINGERS:
        extra[f"{f}_metacarpal"] = wrist + (joints[f"{f}_proximal"] - wrist) / 3
    names = SKELETONS[skeleton]
    out = np.stack([joints[n] if n in joints else extra[n] for n in names], axis=1)
    return unity_to_openxr_positions(out) if coordinates == "unity" else out

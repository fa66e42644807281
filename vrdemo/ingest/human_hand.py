"""A synthetic human hand: joint positions and orientations from the retargeting features.

The inverse of `retarget.hand_features`, for the scripted operator (and tests):
an adult hand's knuckles and bone lengths, each finger a planar chain bent by the
features, placed in the world by a wrist pose. `hand_features` of the result
gives back the features it was built from (to rounding).

Hand frame as in retarget.py: x forward (wrist to middle knuckle), y out of the
back of the hand, z = x cross y; for a right hand the index side is -z.
"""

from __future__ import annotations

import numpy as np

from vrdemo.readers.skeletons import FINGERS

# Knuckles (MCP) of a right hand in its hand frame (m); the middle one on the x axis.
KNUCKLES = {
    "index": (0.094, 0.0, -0.021),
    "middle": (0.098, 0.0, 0.0),
    "ring": (0.092, 0.0, 0.018),
    "little": (0.082, 0.0, 0.035),
}
BONES = {
    "index": (0.040, 0.024, 0.020),
    "middle": (0.045, 0.028, 0.022),
    "ring": (0.042, 0.026, 0.021),
    "little": (0.033, 0.020, 0.018),
}
ABDUCTION_SHARE = {"index": -0.5, "middle": 0.0, "ring": 0.25, "little": 0.5}  # of the spread
THUMB_BASE = np.array([0.025, -0.015, -0.025])
THUMB_BONES = (0.040, 0.032, 0.025)
_u = np.array([0.6, -0.3, -0.75])
THUMB_U = _u / np.linalg.norm(_u)
_v = np.array([0.3, -0.8, 0.4]) - np.dot([0.3, -0.8, 0.4], THUMB_U) * THUMB_U
THUMB_V = _v / np.linalg.norm(_v)


def joints_in_hand_frame(features: np.ndarray, hand: str = "right") -> dict[str, np.ndarray]:
    """{canonical joint: (T, 3)} in the hand frame for (T, 7) features."""
    spread, index_mcp, middle_mcp, index_curl, middle_curl, thumb_mcp, thumb_ip = features.T
    t = len(features)
    joints: dict[str, np.ndarray] = {"wrist": np.zeros((t, 3))}
    flex = {"index": index_mcp, "middle": middle_mcp, "ring": middle_mcp, "little": middle_mcp}
    curls = {"index": index_curl, "middle": middle_curl, "ring": middle_curl, "little": middle_curl}
    for finger in FINGERS:
        a = ABDUCTION_SHARE[finger] * spread
        phi = flex[finger].copy()
        point = np.tile(KNUCKLES[finger], (t, 1)).astype(float)
        joints[f"{finger}_proximal"] = point.copy()
        for name, length, bend in zip(("intermediate", "distal", "tip"), BONES[finger], (0.0, 0.5, 0.5)):
            phi = phi + bend * curls[finger]
            direction = np.stack([np.cos(phi) * np.cos(a), -np.sin(phi), np.cos(phi) * np.sin(a)], axis=1)
            point = point + length * direction
            joints[f"{finger}_{name}"] = point.copy()
    angles = (np.zeros(t), thumb_mcp, thumb_mcp + thumb_ip)
    point = np.tile(THUMB_BASE, (t, 1))
    joints["thumb_metacarpal"] = point.copy()
    for name, length, angle in zip(("proximal", "distal", "tip"), THUMB_BONES, angles):
        direction = np.cos(angle)[:, None] * THUMB_U + np.sin(angle)[:, None] * THUMB_V
        point = point + length * direction
        joints[f"thumb_{name}"] = point.copy()
    if hand == "left":
        joints = {k: v * np.array([1.0, 1.0, -1.0]) for k, v in joints.items()}
    return joints


def place(joints: dict[str, np.ndarray], rotation: np.ndarray, wrist: np.ndarray) -> dict[str, np.ndarray]:
    """Hand frame -> world: rotation (T, 3, 3) world-from-hand, wrist (T, 3)."""
    return {k: np.einsum("tij,tj->ti", rotation, v) + wrist for k, v in joints.items()}


def joint_orientations(positions: np.ndarray, back: np.ndarray) -> np.ndarray:
    """(T, J, 4) x, y, z, w joint orientations in OpenXR's convention, from positions.

    +Z along the bone away from the tip (so from the joint back towards its
    parent), +Y as close as possible to the back of the hand. `positions` is a
    skeleton's (T, J, 3) layout; each joint's bone is approximated by the
    direction to the next joint (the previous one for tips), which is what a
    replay needs (orientations are logged, not used by retargeting).
    """
    t, j, _ = positions.shape
    forward = np.zeros_like(positions)
    forward[:, :-1] = positions[:, 1:] - positions[:, :-1]
    forward[:, -1] = positions[:, -1] - positions[:, -2]
    z = -forward / np.maximum(np.linalg.norm(forward, axis=-1, keepdims=True), 1e-9)
    y = back[:, None, :] - np.sum(back[:, None, :] * z, axis=-1, keepdims=True) * z
    y /= np.maximum(np.linalg.norm(y, axis=-1, keepdims=True), 1e-9)
    x = np.cross(y, z)
    rot = np.stack([x, y, z], axis=-1)  # (t, j, 3, 3) columns
    return _rotation_to_xyzw(rot.reshape(-1, 3, 3)).reshape(t, j, 4)


def _rotation_to_xyzw(m: np.ndarray) -> np.ndarray:
    from vrdemo.envs.geometry import mat_to_quat  # w, x, y, z

    q = mat_to_quat(m)
    return np.concatenate([q[:, 1:], q[:, :1]], axis=1)

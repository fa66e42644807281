"""The lift stage's geometry: the hand's orientation, the arm's IK and the grasp zones.

The arm's inverse kinematics (`solve_arm`) composes lift/wam_kinematics.py's CCD for J1-J4
(placing the wrist centre, the elbow steered by a hint) with its closed-form
spherical wrist for J5-J7 (the orientation); `grasp_zones` is the test of an
activation against the task's zone (docs/envs.md). All batched over slots.
"""

from __future__ import annotations

import numpy as np

from vrdemo.envs.lift.model import ARM_BASE, TOOL_IN_FLANGE
from vrdemo.envs.lift.wam_kinematics import SHOULDER_HEIGHT, forward_frames, solve_ccd, solve_wrist

WRIST_TO_PALM = 0.06 + TOOL_IN_FLANGE[2]  # wrist centre -> flange -> palm centre
FOREARM = 0.3  # elbow to wrist centre (DH d5)
UPPER_ARM = 0.55  # shoulder to elbow (DH d3)


def hand_rotation(pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(N, 3, 3) world-from-palm rotation for hand pitch and yaw.

    The palm normal (hand z) is (sin p cos y, sin p sin y, -cos p): straight down
    at pitch 0, horizontal towards azimuth `yaw` at pitch pi/2. The fingers'
    closing axis (hand x, from F3 to F1/F2) stays horizontal, (-sin y, cos y, 0),
    so a side grasp wraps the fingers round an upright cylinder.
    """
    sp, cp, sy, cy = np.sin(pitch), np.cos(pitch), np.sin(yaw), np.cos(yaw)
    z = np.stack([sp * cy, sp * sy, -cp], axis=-1)
    x = np.stack([-sy, cy, np.zeros_like(sy)], axis=-1)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def pitch_yaw(rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The inverse of hand_rotation for the hand's actual orientation."""
    pitch = np.arccos(np.clip(-rotation[:, 2, 2], -1, 1))
    yaw = np.arctan2(-rotation[:, 0, 0], rotation[:, 1, 0])
    return pitch, yaw


def solve_arm(
    q: np.ndarray, target: np.ndarray, pitch: np.ndarray, yaw: np.ndarray, sweeps: int, elbow_weight: float
):
    """Joint angles putting the palm centre at `target` with the hand turned by pitch/yaw.

    CCD over J1-J4 places the wrist centre (the palm is WRIST_TO_PALM along the
    palm normal from it), with a hint keeping the forearm along the approach
    direction; the spherical wrist J5-J7 then takes the orientation exactly.
    """
    rot = hand_rotation(pitch, yaw)
    normal = rot[:, :, 2]
    wrist = target - WRIST_TO_PALM * normal
    forearm, _ = best_forearm(wrist, normal)
    q = np.asarray(q, float)
    if elbow_weight > 0:
        # One hinted sweep, then plain sweeps: the hint steers the redundant
        # elbow without leaving the wrist centre off its target.
        q = solve_ccd(
            q,
            wrist,
            np.zeros(3),
            joints=(0, 1, 2, 3),
            iterations=1,
            tolerance=0.0,
            tool_frame=5,
            base=ARM_BASE,
            hint_frame=4,
            hint_target=wrist - FOREARM * forearm,
            hint_weight=elbow_weight,
        ).q
        sweeps -= 1
    ccd = solve_ccd(
        q,
        wrist,
        np.zeros(3),
        joints=(0, 1, 2, 3),
        iterations=max(sweeps, 1),
        tolerance=0.0,
        tool_frame=5,
        base=ARM_BASE,
    )
    return solve_wrist(ccd.q, rot, base=ARM_BASE)


def best_forearm(wrist: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The forearm direction (N, 3) that needs the least wrist bend, and that bend (N,).

    With the wrist centre fixed, the elbow can only swivel: the forearm lies on
    a cone about the shoulder-to-wrist line whose half-angle the link lengths
    fix (law of cosines). The direction on that cone nearest the palm normal is
    the one to steer the redundant elbow towards.
    """
    shoulder_to_wrist = wrist - ARM_BASE[:3, 3] - np.array([0.0, 0.0, SHOULDER_HEIGHT])
    d = np.linalg.norm(shoulder_to_wrist, axis=1)
    s = shoulder_to_wrist / d[:, None]
    cos_cone = (FOREARM**2 + d**2 - UPPER_ARM**2) / (2 * FOREARM * d)
    cone = np.arccos(np.clip(cos_cone, -1, 1))
    across = normal - np.sum(normal * s, axis=1, keepdims=True) * s
    norm = np.linalg.norm(across, axis=1, keepdims=True)
    across = np.where(norm > 1e-9, across / np.maximum(norm, 1e-9), np.array([0.0, 0.0, 1.0]))
    forearm = np.cos(cone)[:, None] * s + np.sin(cone)[:, None] * across
    bend = np.abs(np.arccos(np.clip(np.sum(normal * s, axis=1), -1, 1)) - cone)
    return forearm, bend


def palm_pose(q_arm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World position (N, 3) and rotation (N, 3, 3) of the palm centre."""
    flange = forward_frames(q_arm, ARM_BASE)[:, 7]
    return flange[:, :3, :3] @ TOOL_IN_FLANGE + flange[:, :3, 3], flange[:, :3, :3]


def zone_excess(along, dist, radius, half_length, zones) -> np.ndarray:
    """(N, 2, 2) metres by which palm centres `along` the object's upward axis and `dist` from it lie outside
    each task's zone, position only: [top: radial, height; side: gap, height] (docs/envs.md). All 0 inside;
    a NaN position is NaN here, so never inside."""
    band = np.maximum(half_length - zones.side_height_margin, 0.01)
    top = (np.maximum(dist - zones.top_radius, 0.0), _outside(along - half_length, *zones.top_gap))
    side = (_outside(dist - radius, *zones.side_gap), np.maximum(np.abs(along) - band, 0.0))
    return np.stack([np.stack(top, -1), np.stack(side, -1)], -2)


def _outside(value, low: float, high: float):
    return np.maximum(np.maximum(low - value, 0.0), value - high)


def grasp_zones(palm_pos, palm_rot, object_pos, object_rot, radius, half_length, zones) -> np.ndarray:
    """(N, 2) bool: is the hand in the top zone, in the side zone (docs/envs.md): its position (zone_excess)
    and its palm's facing."""
    axis = object_rot[:, :, 2]
    axis = axis * np.where(axis[:, 2:3] < 0, -1.0, 1.0)  # the face pointing up is "top"
    normal, closing = palm_rot[:, :, 2], palm_rot[:, :, 0]
    rel = palm_pos - object_pos
    along = np.sum(rel * axis, axis=1)
    radial = rel - along[:, None] * axis
    dist = np.linalg.norm(radial, axis=1)
    placed = (zone_excess(along, dist, radius, half_length, zones) == 0).all(-1)
    cos_max = np.cos(zones.max_angle)
    top = (np.sum(normal * -axis, axis=1) >= cos_max) & placed[:, 0]
    inward = -radial / np.maximum(dist, 1e-9)[:, None]
    side = (
        (np.sum(normal * inward, axis=1) >= cos_max)
        & (np.abs(np.sum(closing * axis, axis=1)) <= np.sin(zones.max_angle))
        & placed[:, 1]
    )
    return np.stack([top, side], axis=1)


def zone_distance(palm, centre, axis, radius: float, half_length: float, task: str, zones) -> float:
    """Metres from one palm centre to the task's grasp zone (position only; 0 inside)."""
    axis = axis if axis[2] >= 0 else -axis  # the face pointing up is "top"
    rel = palm - centre
    along = float(rel @ axis)
    dist = float(np.linalg.norm(rel - along * axis))
    excess = zone_excess(np.array([along]), np.array([dist]), radius, half_length, zones)
    return float(np.hypot(*excess[0, 0 if task == "top" else 1]))

"""Barrett WAM kinematics from its DH parameters, batched, and CCD inverse kinematics.

Cyclic Coordinate Descent (the paper's IK, its reference [20]) turns one joint at
a time, last to first, by the angle that best swings the end effector towards
the target about that joint's axis, clamped to the joint's limits. It needs no
Jacobian, respects limits by construction and degrades gracefully: for an
unreachable target it stops at the nearest point it finds. Everything here is
vectorised over a batch of arms, so one call serves all envs of a batch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Standard DH (a, alpha, d) per joint; joint i turns about z of frame i-1.
WAM_DH = np.array(
    [
        (0.0, -np.pi / 2, 0.0),
        (0.0, np.pi / 2, 0.0),
        (0.045, -np.pi / 2, 0.55),
        (-0.045, np.pi / 2, 0.0),
        (0.0, -np.pi / 2, 0.3),
        (0.0, np.pi / 2, 0.0),
        (0.0, 0.0, 0.06),
    ]
)
SHOULDER_HEIGHT = 0.346
WAM_LIMITS = np.array(
    [(-2.6, 2.6), (-2.0, 2.0), (-2.8, 2.8), (-0.9, 3.1), (-4.76, 1.24), (-1.6, 1.6), (-3.0, 3.0)]
)


def _link_transforms(q: np.ndarray) -> np.ndarray:
    """(N, 7, 4, 4): Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i) for each joint."""
    a, alpha, d = WAM_DH.T
    ct, st = np.cos(q), np.sin(q)
    ca, sa = np.cos(alpha), np.sin(alpha)
    T = np.zeros(q.shape + (4, 4))
    T[..., 0, 0] = ct
    T[..., 0, 1] = -st * ca
    T[..., 0, 2] = st * sa
    T[..., 0, 3] = a * ct
    T[..., 1, 0] = st
    T[..., 1, 1] = ct * ca
    T[..., 1, 2] = -ct * sa
    T[..., 1, 3] = a * st
    T[..., 2, 1] = sa
    T[..., 2, 2] = ca
    T[..., 2, 3] = d
    T[..., 3, 3] = 1.0
    return T


def forward_frames(q: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
    """(N, 8, 4, 4) frames 0..7 in the world; frame 0 is the shoulder, frame 7 the flange."""
    q = np.atleast_2d(q)
    n = q.shape[0]
    frame = (
        np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
        if base is None
        else np.broadcast_to(base, (n, 4, 4)).copy()
    )
    shoulder = np.eye(4)
    shoulder[2, 3] = SHOULDER_HEIGHT
    frame = frame @ shoulder
    links = _link_transforms(q)
    frames = np.empty((n, 8, 4, 4))
    frames[:, 0] = frame
    for i in range(7):
        frame = frame @ links[:, i]
        frames[:, i + 1] = frame
    return frames


def end_effector(q: np.ndarray, tool: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
    """(N, 3) world position of the tool point (given in the flange frame)."""
    flange = forward_frames(q, base)[:, 7]
    return flange[:, :3, :3] @ tool + flange[:, :3, 3]


@dataclass
class CCDResult:
    q: np.ndarray  # (N, 7) joint angles after the solve
    error: np.ndarray  # (N,) distance from the tool point to the target, m
    converged: np.ndarray  # (N,) error <= tolerance
    iterations: int


def _rotate_about(points: np.ndarray, anchor: np.ndarray, axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues: rotate (N, 3) points about the lines (anchor, unit axis) by angle (N,)."""
    v = points - anchor
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    dot = np.sum(axis * v, axis=1, keepdims=True)
    return anchor + v * c + np.cross(axis, v) * s + axis * dot * (1 - c)


def solve_ccd(
    q0: np.ndarray,
    target: np.ndarray,
    tool: np.ndarray,
    joints: tuple[int, ...] = (0, 1, 2, 3, 4),
    iterations: int = 10,
    tolerance: float = 0.002,
    base: np.ndarray | None = None,
    limits: np.ndarray = WAM_LIMITS,
    tool_frame: int = 7,
    hint_frame: int | None = None,
    hint_target: np.ndarray | None = None,
    hint_weight: float = 0.0,
) -> CCDResult:
    """CCD over `joints` (0-based; joints not listed keep their angles).

    The tool point is `tool` in frame `tool_frame` (7 = flange). An optional
    hint pulls the origin of frame `hint_frame` towards `hint_target` with
    weight `hint_weight` (CCD with several end points: each joint turns by the
    angle that minimises the weighted sum of squared distances); the lift env
    uses it to keep the elbow where the wrist can reach the wanted orientation.

    One forward pass per sweep: when joint j turns, frames 0..j do not move, so
    the moved end points are rotated about joint j's axis instead of recomputed.
    """
    q = np.array(np.atleast_2d(q0), dtype=float)
    n = q.shape[0]
    target = np.broadcast_to(np.atleast_2d(target), (n, 3))
    use_hint = hint_frame is not None and hint_weight > 0
    # The joints that move the hint point (those below its frame); none without a hint.
    hint_below = hint_frame if hint_frame is not None and hint_weight > 0 else 0
    if use_hint:
        assert hint_target is not None, "a hint_frame needs its hint_target"
        hint_target = np.broadcast_to(np.atleast_2d(hint_target), (n, 3))
    done = 0
    for done in range(1, iterations + 1):
        frames = forward_frames(q, base)
        end = frames[:, tool_frame]
        effector = end[:, :3, :3] @ tool + end[:, :3, 3]
        hint = frames[:, hint_frame, :3, 3] if use_hint else None
        for j in reversed(joints):
            anchor = frames[:, j, :3, 3]
            axis = frames[:, j, :3, 2]
            sin, cos = _swing_terms(effector, target, anchor, axis, 1.0)
            if j < hint_below:
                hs, hc = _swing_terms(hint, hint_target, anchor, axis, hint_weight)
                sin, cos = sin + hs, cos + hc
            new = np.clip(q[:, j] + np.arctan2(sin, cos), limits[j, 0], limits[j, 1])
            turn = new - q[:, j]
            q[:, j] = new
            if j < tool_frame:
                effector = _rotate_about(effector, anchor, axis, turn)
            if j < hint_below:
                assert hint is not None
                hint = _rotate_about(hint, anchor, axis, turn)
        if tolerance > 0 and np.all(np.linalg.norm(effector - target, axis=1) <= tolerance):
            break
    frames = forward_frames(q, base)
    end = frames[:, tool_frame]
    error = np.linalg.norm(end[:, :3, :3] @ tool + end[:, :3, 3] - target, axis=1)
    return CCDResult(q, error, error <= tolerance, done)


def _swing_terms(point, target, anchor, axis, weight):
    """sin and cos sums of the best turn about `axis` taking `point` towards `target`."""
    e = point - anchor
    t = target - anchor
    e = e - np.sum(e * axis, axis=1, keepdims=True) * axis
    t = t - np.sum(t * axis, axis=1, keepdims=True) * axis
    return weight * np.sum(axis * np.cross(e, t), axis=1), weight * np.sum(e * t, axis=1)


def solve_wrist(
    q: np.ndarray, rotation: np.ndarray, base: np.ndarray | None = None, limits: np.ndarray = WAM_LIMITS
) -> np.ndarray:
    """Set J5-J7 so the flange takes `rotation` (N, 3, 3), given J1-J4 of `q`.

    The WAM wrist is spherical: its three axes meet at the origin of frame 5, and
    frame 4 to frame 7 is Rz(q5) Ry(q6) Rz(q7) (the DH twists of +-pi/2 turn the
    middle z into a y), i.e. ZYZ Euler angles, solved in closed form. Of the two
    solutions the one inside the limits and nearest the current wrist is kept;
    angles are clamped to the limits (the orientation is then the nearest the
    wrist allows about each axis).
    """
    q = np.array(q, dtype=float)
    r4 = forward_frames(q, base)[:, 4, :3, :3]
    rel = np.swapaxes(r4, 1, 2) @ rotation
    q6 = np.arctan2(np.hypot(rel[:, 0, 2], rel[:, 1, 2]), rel[:, 2, 2])
    q5 = np.arctan2(rel[:, 1, 2], rel[:, 0, 2])
    q7 = np.arctan2(rel[:, 2, 1], -rel[:, 2, 0])
    # Near q6 = 0 only q5 + q7 is defined: keep q5 where it was.
    degenerate = np.abs(np.sin(q6)) < 1e-6
    total = np.arctan2(rel[:, 1, 0], rel[:, 0, 0])
    q5 = np.where(degenerate, q[:, 4], q5)
    q7 = np.where(degenerate, total - q5, q7)
    candidates = []
    for sign in (1.0, -1.0):
        c5 = q5 if sign > 0 else q5 + np.pi
        c6 = q6 * sign
        c7 = q7 if sign > 0 else q7 + np.pi
        c = np.stack([_wrap_into(c5, limits[4], q[:, 4]), c6, _wrap_into(c7, limits[6], q[:, 6])], axis=1)
        candidates.append(c)
    best = []
    for c in candidates:
        outside = np.sum(np.maximum(limits[4:, 0] - c, 0) + np.maximum(c - limits[4:, 1], 0), axis=1)
        best.append(outside * 100 + np.sum(np.abs(c - q[:, 4:]), axis=1))
    pick = np.argmin(np.stack(best), axis=0)
    wrist = np.where(pick[:, None] == 0, candidates[0], candidates[1])
    q[:, 4:] = np.clip(wrist, limits[4:, 0], limits[4:, 1])
    return q


def _wrap_into(angle: np.ndarray, limit: np.ndarray, near: np.ndarray) -> np.ndarray:
    """The angle + 2 pi k inside `limit` (nearest `near` where several are)."""
    options = angle[:, None] + 2 * np.pi * np.array([-2, -1, 0, 1, 2])
    inside = (options >= limit[0]) & (options <= limit[1])
    cost = np.abs(options - near[:, None]) + np.where(inside, 0, 100)
    return options[np.arange(len(angle)), np.argmin(cost, axis=1)]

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
WAM_LIMITS = np.array([(-2.6, 2.6), (-2.0, 2.0), (-2.8, 2.8), (-0.9, 3.1), (-4.76, 1.24), (-1.6, 1.6), (-3.0, 3.0)])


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
    frame = np.broadcast_to(np.eye(4), (n, 4, 4)).copy() if base is None else np.broadcast_to(base, (n, 4, 4)).copy()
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


def solve_ccd(
    q0: np.ndarray,
    target: np.ndarray,
    tool: np.ndarray,
    joints: tuple[int, ...] = (0, 1, 2, 3, 4),
    iterations: int = 10,
    tolerance: float = 0.002,
    base: np.ndarray | None = None,
    limits: np.ndarray = WAM_LIMITS,
) -> CCDResult:
    """CCD over `joints` (0-based; the wrist joints not listed keep their angles)."""
    q = np.array(np.atleast_2d(q0), dtype=float)
    target = np.atleast_2d(target)
    done = 0
    for done in range(1, iterations + 1):
        for j in reversed(joints):
            frames = forward_frames(q, base)
            flange = frames[:, 7]
            effector = flange[:, :3, :3] @ tool + flange[:, :3, 3]
            anchor = frames[:, j, :3, 3]
            axis = frames[:, j, :3, 2]
            e = effector - anchor
            t = target - anchor
            e -= np.sum(e * axis, axis=1, keepdims=True) * axis
            t -= np.sum(t * axis, axis=1, keepdims=True) * axis
            sin = np.sum(axis * np.cross(e, t), axis=1)
            cos = np.sum(e * t, axis=1)
            q[:, j] = np.clip(q[:, j] + np.arctan2(sin, cos), limits[j, 0], limits[j, 1])
        error = np.linalg.norm(end_effector(q, tool, base) - target, axis=1)
        if np.all(error <= tolerance):
            break
    error = np.linalg.norm(end_effector(q, tool, base) - target, axis=1)
    return CCDResult(q, error, error <= tolerance, done)

"""The discrete action rule of both stages (the paper's eq. (1) and its inverse).

One implementation serves the environments, the scripted experts, ingest and
live recording, so a demonstration is discretized exactly as the env applies it.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np

from vrdemo.envs.robot_hand import RobotHand

KEEP, INCREASE, DECREASE = 0, 1, 2
DIRECTION = np.array([0.0, 1.0, -1.0])  # d_t for a_t = 0, 1, 2


def action_space(branches: Sequence[int]) -> gym.spaces.MultiDiscrete:
    """A stage's gymnasium action space: one discrete branch per entry, of that many choices."""
    return gym.spaces.MultiDiscrete(list(branches))


def apply_actions(
    tau: np.ndarray, actions: np.ndarray, step: float | np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray:
    """tau_{t+1} = clip(tau_t + d_t * step, lo, hi) with step = nu * dt_fixed."""
    return np.clip(tau + DIRECTION[np.asarray(actions)] * step, lo, hi)


def hand_targets_step(
    tau: np.ndarray,
    actions: np.ndarray,
    step: float | np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    hand: RobotHand,
    coupling: float = 0.0,
) -> np.ndarray:
    """Eq. (1) for a robot hand's joint targets (branch order); with `coupling` > 0
    each coupled joint's target follows its leader's x coupling (the BarrettHand: distal after proximal,
    as the real hand's fingers do)."""
    tau = apply_actions(tau, actions, step, lo, hi)
    return hand.couple(tau, coupling, lo, hi)


def discretize(theta: np.ndarray, tau: np.ndarray, step: float | np.ndarray) -> np.ndarray:
    """a = 0 if |theta - tau| < step, else 1 if theta > tau, else 2 (section III-D.3)."""
    diff = np.asarray(theta) - np.asarray(tau)
    return np.where(np.abs(diff) < step, KEEP, np.where(diff > 0, INCREASE, DECREASE)).astype(np.int64)

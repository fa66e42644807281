"""A robot hand as vrdemo takes it: what the stages, retargeting, the experts and the reports need
to know of a hand, written once.

A `RobotHand` names its MJCF, its actuated joints (in action-branch order: one branch of keep,
increase, decrease per joint, eq. (1)), its fingertip touch sensors and the joints that follow
another (a fingertip coupling). The joint ranges are read from the MJCF, and the hand's part of
an observation (fingertip contacts, joint angles, joint forces) is named from it, so every
reader of the observation takes its slices from those names (envs/observation.py).
`envs/hand/model.py` describes the BarrettHand with it; a test describes a two-finger gripper.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from vrdemo.paths import assets_dir


@dataclass(frozen=True)
class RobotHand:
    name: str  # LeRobot's robot_type
    mjcf: str  # the hand's MJCF: a file under envs/ (assets_dir), or a path
    joints: tuple[str, ...]  # actuated joints, in action-branch order
    fingers: tuple[str, ...]  # fingers with a fingertip touch sensor, in observation order
    touch_sensors: tuple[str, ...]  # those sensors' names in the MJCF, in the same order
    # (follower, leader) joint indices: with a fingertip coupling the follower's target is the leader's x coupling
    coupled: tuple[tuple[int, int], ...] = ()

    def __post_init__(self) -> None:
        if len(self.fingers) != len(self.touch_sensors):
            raise ValueError(
                f"{self.name}: {len(self.fingers)} fingers for {len(self.touch_sensors)} touch sensors"
            )
        bad = [pair for pair in self.coupled if not all(0 <= j < len(self.joints) for j in pair)]
        if bad:
            raise ValueError(f"{self.name}: coupled joints {bad} are not joint indices")

    @property
    def num_joints(self) -> int:
        return len(self.joints)

    @property
    def path(self) -> Path:
        return Path(self.mjcf) if Path(self.mjcf).is_absolute() else assets_dir() / self.mjcf

    @property
    def observation_names(self) -> tuple[str, ...]:
        """The hand's part of an observation: fingertip contacts, joint angles, joint forces."""
        return (
            tuple(f"contact.{f}" for f in self.fingers)
            + tuple(f"joint.{j}" for j in self.joints)
            + tuple(f"force.{j}" for j in self.joints)
        )

    def spec(self) -> mujoco.MjSpec:
        return mujoco.MjSpec.from_file(str(self.path))

    def joint_ranges(self) -> dict[str, tuple[float, float]]:
        """Each joint's range (rad), branch order, as the MJCF gives it (the one place it is written)."""
        return _joint_ranges(str(self.path), self.joints)

    def limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) joint limits, branch order."""
        ranges = np.array(list(self.joint_ranges().values()))
        return ranges[:, 0], ranges[:, 1]

    def couple(self, tau: np.ndarray, coupling: float, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Targets `tau` (..., joints) with each follower set to its leader x `coupling`, within its range."""
        if coupling > 0 and self.coupled:
            follower = [f for f, _ in self.coupled]
            leader = [lead for _, lead in self.coupled]
            tau[..., follower] = np.clip(tau[..., leader] * coupling, lo[follower], hi[follower])
        return tau


@functools.lru_cache(maxsize=None)
def _joint_ranges(path: str, joints: tuple[str, ...]) -> dict[str, tuple[float, float]]:
    model = mujoco.MjSpec.from_file(path).compile()
    return {name: (float(model.joint(name).range[0]), float(model.joint(name).range[1])) for name in joints}

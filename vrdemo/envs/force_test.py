"""The paper's force test, shared by every stage: once the grasp is done and the support is away,
the object's own weight pushes it along +x, -x, +y, -y, +z, -z in turn (gravity cancelled), and it
is held if after each direction it stayed near the pose it had when the test began.

The hand stage runs the test inside its last decision (physics steps), the lift stage over
decisions after the lift; both take the forces and the verdict from here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vrdemo.config import ConfigError
from vrdemo.envs.geometry import quat_angle

GRAVITY = 9.81
DIRECTIONS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
DIRECTION_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")
_UP = np.array([0, 0, 1.0])


def pushing_forces(mass: np.ndarray, directions: np.ndarray | slice = slice(None)) -> np.ndarray:
    """The world force on each object: its weight along `directions` (indices into DIRECTIONS;
    default all six, giving (..., 6, 3)), plus its weight upwards to cancel gravity."""
    return (np.asarray(mass)[..., None] * GRAVITY) * (DIRECTIONS[directions] + _UP)


@dataclass(frozen=True)
class ForceTestConfig:
    """The force test's parameters, as every stage's env config gives them (its `force_test`, from
    its keys force_test_seconds, hold_max_displacement, hold_max_rotation)."""

    seconds: float  # each direction's duration
    max_displacement: float  # m the object may move from its pose at the start of the test
    max_rotation: float  # rad it may turn

    def validate(self) -> None:
        for key, value in (
            ("force_test_seconds", self.seconds),
            ("hold_max_displacement", self.max_displacement),
            ("hold_max_rotation", self.max_rotation),
        ):
            if not value > 0:
                raise ConfigError(f"{key} must be positive, got {value}")


class ForceTestKeys:
    """What an env config with the force test's three keys (a stage's env config dataclass) gives the test."""

    force_test_seconds: float
    hold_max_displacement: float
    hold_max_rotation: float

    @property
    def force_test(self) -> ForceTestConfig:
        return ForceTestConfig(self.force_test_seconds, self.hold_max_displacement, self.hold_max_rotation)


def stays(
    pos: np.ndarray, quat: np.ndarray, pos0: np.ndarray, quat0: np.ndarray, test: ForceTestConfig
) -> np.ndarray:
    """The object stayed: it moved at most `test.max_displacement` and turned at most `test.max_rotation`
    from (pos0, quat0). Shapes broadcast; positions (..., 3), quaternions (..., 4) wxyz."""
    displacement = np.linalg.norm(pos - pos0, axis=-1)
    return (displacement <= test.max_displacement) & (quat_angle(quat, quat0) <= test.max_rotation)

"""From a Quest controller to the lift stage's commands (the paper's section III-E.3).

- IK target: the controller's motion since the first frame, turned from the
  tracking frame (OpenXR: x right, y up, z back) into the robot's (x forward,
  y left, z up), scaled, added to the IK target the episode starts from. Each
  decision the action per axis is the sign of d = controller - target outside a
  dead band of one step (actions.discretize), so the target follows the hand.
- Wrist: the thumbstick past a dead zone steps pitch (up = increase) and yaw
  (left = increase, i.e. counter-clockwise seen from above).
- Grasp: a button (the primary one, A or X, by default) activates it.

The same functions serve ingest and `vrdemo record`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vrdemo.config import ConfigError, field
from vrdemo.envs.commands import STICK_DEAD_ZONE

# Robot-from-tracking rotation: robot x = -z_vr, y = -x_vr, z = y_vr.
TRACKING_TO_ROBOT = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


@dataclass
class ControllerConfig:
    """Controller -> lift-stage commands (docs/ingest.md)."""

    scale: float = field(1.0, doc="Metres of IK target motion per metre of controller motion.")
    heading: float = field(
        0.0,
        doc="Rotation (rad, about the vertical) from the operator's forward to the robot's +x, when the operator did not face the robot's forward.",
    )
    stick_dead_zone: float = field(
        STICK_DEAD_ZONE, doc="Thumbstick deflection below which pitch and yaw are kept."
    )
    grasp_button: str = field(
        "primary",
        doc="Button that activates the grasp: primary (A/X), secondary (B/Y), trigger, grip or stick.",
    )

    def validate(self) -> None:
        if self.scale <= 0:
            raise ConfigError("scale must be positive")
        if not 0 < self.stick_dead_zone < 1:
            raise ConfigError("stick_dead_zone must lie in (0, 1)")
        if self.grasp_button not in ("primary", "secondary", "trigger", "grip", "stick"):
            raise ConfigError(f"grasp_button: unknown button {self.grasp_button!r}")


def robot_from_tracking(config: ControllerConfig) -> np.ndarray:
    c, s = np.cos(config.heading), np.sin(config.heading)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return config.scale * turn @ TRACKING_TO_ROBOT


def controller_targets(
    position: np.ndarray, origin: np.ndarray, start_target: np.ndarray, config: ControllerConfig
) -> np.ndarray:
    """(K, 3) controller positions in robot space: start_target + R (p - origin)."""
    return start_target + (np.asarray(position) - origin) @ robot_from_tracking(config).T


def tracking_from_robot(
    targets: np.ndarray, origin: np.ndarray, start_target: np.ndarray, config: ControllerConfig
) -> np.ndarray:
    """The inverse of controller_targets (the scripted operator's hand positions)."""
    return origin + (np.asarray(targets) - start_target) @ np.linalg.inv(robot_from_tracking(config)).T

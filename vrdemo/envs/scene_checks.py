"""The checks every stage's scene passes before an env builds it (ConfigError naming the problem)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from vrdemo.config import ConfigError


def check_scene_values(
    position: list[float], quat: list[float], positive: dict[str, float], others: Sequence[float] = ()
) -> None:
    """3-vector position, unit quaternion, everything finite, the named values positive."""
    if len(position) != 3 or len(quat) != 4:
        raise ConfigError("scene: position needs 3 values, quat 4")
    values = np.array(list(position) + list(quat) + list(others) + list(positive.values()), float)
    if not np.all(np.isfinite(values)):
        raise ConfigError("scene: values must be finite")
    for name, value in positive.items():
        if value <= 0:
            raise ConfigError(f"scene: {name} must be positive, got {value}")
    norm = np.linalg.norm(quat)
    if abs(norm - 1) > 1e-3:
        raise ConfigError(f"scene: quat must be a unit quaternion, got norm {norm:.4f}")

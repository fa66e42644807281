"""A decision's timing, shared by every stage's env config: each decision is `dt_fixed` seconds of
`physics_dt` MuJoCo steps, a whole number of them, so that a recorded log sampled at dt_fixed
replays step for step."""

from __future__ import annotations

from vrdemo.config import ConfigError


class DecisionTiming:
    """What an env config with the keys dt_fixed and physics_dt (a stage's env config dataclass) gives."""

    dt_fixed: float
    physics_dt: float

    @property
    def substeps(self) -> int:
        """MuJoCo steps per decision."""
        return int(round(self.dt_fixed / self.physics_dt))

    def validate_timing(self) -> None:
        if self.dt_fixed <= 0 or self.physics_dt <= 0:
            raise ConfigError("dt_fixed and physics_dt must be positive")
        if self.substeps < 1 or abs(self.substeps * self.physics_dt - self.dt_fixed) > 1e-9:
            raise ConfigError(
                f"dt_fixed ({self.dt_fixed}) must be a whole multiple of physics_dt ({self.physics_dt})"
            )

"""Configuration of the proximity-grasp (hand stage) environment."""

from __future__ import annotations

from dataclasses import dataclass

from vrdemo.config import ConfigError, field
from vrdemo.envs.force_test import ForceTestKeys
from vrdemo.envs.hand.barrett import BARRETT_HAND
from vrdemo.envs.shapes import FAMILIES, ShapesConfig
from vrdemo.envs.timing import DecisionTiming

PRIMITIVES = ("cube", "cylinder", "sphere")


@dataclass
class SpawnConfig:
    """Per-episode randomisation of the object, all lengths in metres (hand frame)."""

    xy_range: float = field(
        0.012, doc="Object centre offset in the palm plane, uniform in +-xy_range on x and y."
    )
    gap: tuple[float, float] = field(
        (0.008, 0.025), doc="Distance from the palm face to the object's nearest point, uniform."
    )
    cube_half: tuple[float, float] = field((0.028, 0.04), doc="Cube half side, uniform.")
    sphere_radius: tuple[float, float] = field((0.033, 0.045), doc="Sphere radius, uniform.")
    cylinder_radius: tuple[float, float] = field((0.026, 0.038), doc="Cylinder radius, uniform.")
    cylinder_half_length: tuple[float, float] = field((0.04, 0.06), doc="Cylinder half length, uniform.")
    cylinder_upright_prob: float = field(
        0.3, doc="Probability a cylinder stands along the palm normal (else it lies in the palm plane)."
    )
    mass: tuple[float, float] = field((0.05, 0.4), doc="Object mass in kg, uniform.")
    friction: tuple[float, float] | None = field(
        None,
        doc="Object and support friction drawn per scene, uniform in [lo, hi] (a training distribution, e.g. [0.5, 1.0] takes in the paper's 0.6 test); null: every scene has env.friction.",
    )
    custom_stand_prob: float = field(
        0.0,
        doc='Probability a custom object with an awkward part (vrdemo_awkward_axis in its file) stands with that part up, pointing at the palm: the paper\'s "awkward" pose (section IV-A). 0 keeps custom objects as their files rest, turned about the vertical only.',
    )

    def validate(self) -> None:
        for name in ("gap", "cube_half", "sphere_radius", "cylinder_radius", "cylinder_half_length", "mass"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ConfigError(f"spawn.{name}: lower bound {lo} above upper bound {hi}")
            if lo <= 0 and name != "gap":
                raise ConfigError(f"spawn.{name}: must be positive, got {lo}")
            if lo < 0:
                raise ConfigError(f"spawn.{name}: must not be negative, got {lo}")
        if self.friction is not None:
            lo, hi = self.friction
            if lo > hi:
                raise ConfigError(f"spawn.friction: lower bound {lo} above upper bound {hi}")
            if lo <= 0:
                raise ConfigError(f"spawn.friction: must be positive, got {lo}")
        if self.xy_range < 0:
            raise ConfigError(f"spawn.xy_range: must not be negative, got {self.xy_range}")
        for name in ("cylinder_upright_prob", "custom_stand_prob"):
            if not 0 <= getattr(self, name) <= 1:
                raise ConfigError(f"spawn.{name}: must lie in [0, 1], got {getattr(self, name)}")


@dataclass
class HandEnvConfig(ForceTestKeys, DecisionTiming):
    """Proximity grasp, after the paper's section III-D."""

    joint_speed: float = field(
        2.0,
        doc="nu in eq. (1): joint target speed in rad/s; one action step moves a target by joint_speed * dt_fixed.",
    )
    dt_fixed: float = field(
        0.02, doc="Delta t_fixed in eq. (1): seconds per decision (Unity's fixed step default)."
    )
    physics_dt: float = field(0.002, doc="MuJoCo timestep; dt_fixed / physics_dt substeps per decision.")
    n_grasp: int = field(80, doc="Decisions before the force test (1.6 s at the defaults).")
    force_test_seconds: float = field(
        0.12,
        doc="Duration of each of the 6 force-test directions; a free object falls 7 cm in that time, well past hold_max_displacement.",
    )
    hold_max_displacement: float = field(
        0.03,
        doc="The object 'stays' if, at the end of every direction, its centre moved at most this far (m) from where it was when the test began, relative to the palm.",
    )
    hold_max_rotation: float = field(0.6, doc="... and it turned at most this much (rad).")
    friction: float = field(
        0.8,
        doc="Sliding friction of the object and support. MuJoCo takes the larger of a pair and the hand's pads are 0.3, so this is the effective friction of every grasp contact. The paper's generalisation test uses 0.6.",
    )
    objects: list[str] = field(
        factory=lambda: list(PRIMITIVES),
        doc="Object kinds drawn uniformly per episode: cube, cylinder, sphere, the procedural families (box, rod, capsule, ellipsoid, handled, ring; their ranges under shapes), or paths to object MJCF files (docs/envs.md).",
    )
    initial_targets: list[float] = field(
        factory=lambda: [0.0, 0.0, 0.3, 0.3, 0.3, 0.0, 0.0, 0.0],
        doc="Joint targets at reset (rad), branch order: F1 spread, F2 spread, F1-F3 proximal, F1-F3 distal.",
    )
    fingertip_coupling: float = field(
        0.0,
        doc="If > 0, each distal target follows proximal target x this ratio (the real hand's ~1/3 coupling) and the distal branches are ignored. 0 drives all 8 joints independently, as the paper does.",
    )
    spawn: SpawnConfig = field(factory=SpawnConfig, doc="Object randomisation.")
    shapes: ShapesConfig = field(factory=ShapesConfig, doc="The procedural families' size ranges.")

    @property
    def max_decisions(self) -> int:
        """Decisions of an episode (every episode has n_grasp)."""
        return self.n_grasp

    @property
    def force_test_steps(self) -> int:
        """Physics steps per force-test direction."""
        return max(1, int(round(self.force_test_seconds / self.physics_dt)))

    def validate(self) -> None:
        if self.joint_speed <= 0:
            raise ConfigError(f"joint_speed must be positive, got {self.joint_speed}")
        self.validate_timing()
        if self.n_grasp < 1:
            raise ConfigError(f"n_grasp must be at least 1, got {self.n_grasp}")
        self.force_test.validate()
        if self.friction <= 0:
            raise ConfigError(f"friction must be positive, got {self.friction}")
        if not self.objects:
            raise ConfigError("objects: at least one object kind is needed")
        for obj in self.objects:
            if obj not in PRIMITIVES and obj not in FAMILIES and not obj.endswith(".xml"):
                raise ConfigError(
                    f"objects: unknown object type {obj!r}; use one of {', '.join(PRIMITIVES + FAMILIES)} or a path to an .xml object file"
                )
        joints = len(BARRETT_HAND.joints)
        if len(self.initial_targets) != joints:
            raise ConfigError(f"initial_targets needs {joints} values, got {len(self.initial_targets)}")
        if self.fingertip_coupling < 0:
            raise ConfigError("fingertip_coupling must not be negative")
        self.spawn.validate()
        self.shapes.validate()

"""Configuration of the grasp-and-lift (lift stage) environment."""

from __future__ import annotations

from dataclasses import dataclass

from vrdemo.config import ConfigError, field
from vrdemo.envs.force_test import ForceTestKeys
from vrdemo.envs.hand.config import HandEnvConfig
from vrdemo.envs.hand.model import BARRETT_HAND
from vrdemo.envs.timing import DecisionTiming

TASKS = ("top", "side")


@dataclass
class LiftSpawnConfig:
    """Per-episode randomisation of the cylinder on the table (world frame, metres)."""

    x: tuple[float, float] = field(
        (0.48, 0.68), doc="Cylinder centre x (forwards from the arm's base), uniform: the spawn area's depth."
    )
    y: tuple[float, float] = field((-0.18, 0.18), doc="Cylinder centre y, uniform: the spawn area's width.")
    radius: tuple[float, float] = field(
        (0.028, 0.036),
        doc="Cylinder radius, uniform (inside the hand stage's range, so the skill has seen such sizes).",
    )
    half_length: tuple[float, float] = field(
        (0.07, 0.09),
        doc="Cylinder half height, uniform. Taller than the hand stage's cylinders: on a table, the fingers of a top grasp must close on the cylinder before their tips reach the table top (a 9-12 cm cylinder lets the fingertips hit the table first).",
    )
    mass: tuple[float, float] = field(
        (0.05, 0.4), doc="Cylinder mass in kg, uniform (the hand stage's range)."
    )

    def validate(self) -> None:
        for name in ("x", "y", "radius", "half_length", "mass"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ConfigError(f"spawn.{name}: lower bound {lo} above upper bound {hi}")
            if name in ("radius", "half_length", "mass") and lo <= 0:
                raise ConfigError(f"spawn.{name}: must be positive, got {lo}")


@dataclass
class ZoneConfig:
    """The grasp zones: where an activation counts as correct for each task (docs/envs.md)."""

    max_angle: float = field(
        0.44,
        doc="Largest angle (rad, 25 deg) between the palm normal and the zone's approach direction (down the cylinder axis for top; towards the axis, square to it, for side); for side also the largest tilt of the fingers' closing plane.",
    )
    top_radius: float = field(
        0.015, doc="Top zone: the palm centre's largest distance from the cylinder axis (m)."
    )
    top_gap: tuple[float, float] = field(
        (0.0, 0.035), doc="Top zone: distance from the palm face to the cylinder's top face (m)."
    )
    side_gap: tuple[float, float] = field(
        (0.0, 0.035), doc="Side zone: distance from the palm face to the cylinder's curved surface (m)."
    )
    side_height_margin: float = field(
        0.03,
        doc="Side zone: the palm centre stays this far inside the cylinder's top and bottom faces (at least 1 cm of band remains).",
    )


@dataclass
class LiftEnvConfig(ForceTestKeys, DecisionTiming):
    """Grasp and lift, after the paper's section III-E."""

    tasks: list[str] = field(
        factory=lambda: list(TASKS),
        doc="Tasks drawn uniformly per episode (top, side); reset(options={'task': ...}) fixes one.",
    )
    dt_fixed: float = field(0.02, doc="Seconds per decision (as the hand stage).")
    physics_dt: float = field(0.002, doc="MuJoCo timestep.")
    n_pos: int = field(
        300,
        doc="Decisions the arm has to reach a grasp pose and activate; without an activation by then the episode ends unrewarded (truncated).",
    )
    n_grasp: int = field(
        80, doc="Decisions the grasp skill drives the hand after activation (the hand stage's n_grasp)."
    )
    lift_height: float = field(0.1, doc="How far the arm raises the IK target after the grasp (m).")
    lift_steps: int = field(25, doc="Decisions the lift takes.")
    lift_min: float = field(
        0.05, doc="The object counts as lifted when its centre rose at least this much (m)."
    )
    force_test_seconds: float = field(
        0.12,
        doc="Duration of each of the 6 force-test directions (the hand stage's); a multiple of dt_fixed.",
    )
    hold_max_displacement: float = field(
        0.03, doc="Force test: largest displacement of the object from its pose at the start of the test (m)."
    )
    hold_max_rotation: float = field(0.6, doc="Force test: largest rotation (rad).")
    target_speed: float = field(
        0.25, doc="IK target speed in m/s; one action step moves a coordinate by target_speed * dt_fixed."
    )
    wrist_speed: float = field(1.5, doc="Wrist pitch/yaw target speed in rad/s.")
    joint_speed: float = field(
        2.0, doc="Hand joint target speed nu (the hand stage's), used while the skill runs."
    )
    initial_target: list[float] = field(
        factory=lambda: [0.42, 0.0, 0.48],
        doc="IK target (palm centre, world) at reset: above the table's near edge.",
    )
    workspace_low: list[float] = field(
        factory=lambda: [0.2, -0.45, 0.16], doc="Lower corner of the box the IK target is kept in (m)."
    )
    workspace_high: list[float] = field(factory=lambda: [0.85, 0.45, 0.75], doc="Upper corner of that box.")
    pitch_range: tuple[float, float] = field(
        (0.0, 1.5708), doc="Hand pitch target range (rad): 0 palm down, pi/2 palm horizontal."
    )
    ik_sweeps: int = field(3, doc="CCD sweeps per decision (warm-started from the last solution).")
    ik_elbow_weight: float = field(
        0.2,
        doc="Weight of the CCD hint that keeps the forearm along the approach direction, so the wrist stays inside its limits.",
    )
    friction: float = field(0.8, doc="Sliding friction of the cylinder and the table.")
    hand_initial_targets: list[float] = field(
        factory=lambda: list(HandEnvConfig().initial_targets),
        doc="Hand joint targets until the skill takes over (the hand stage's initial targets).",
    )
    spawn: LiftSpawnConfig = field(factory=LiftSpawnConfig, doc="Cylinder randomisation.")
    zones: ZoneConfig = field(factory=ZoneConfig, doc="Grasp zones.")

    @property
    def force_test_decisions(self) -> int:
        """Decisions per force-test direction."""
        return int(round(self.force_test_seconds / self.dt_fixed))

    @property
    def max_decisions(self) -> int:
        """An upper bound on an episode's decisions: the reach, the grasp, the lift and the force test."""
        return self.n_pos + self.n_grasp + self.lift_steps + 6 * self.force_test_decisions + 1

    def validate(self) -> None:
        self.validate_timing()
        self.force_test.validate()
        if (
            self.force_test_decisions < 1
            or abs(self.force_test_decisions * self.dt_fixed - self.force_test_seconds) > 1e-9
        ):
            raise ConfigError(
                f"force_test_seconds ({self.force_test_seconds}) must be a whole multiple of dt_fixed ({self.dt_fixed})"
            )
        for name in ("n_pos", "n_grasp", "lift_steps", "ik_sweeps"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be at least 1")
        if not self.tasks or any(t not in TASKS for t in self.tasks):
            raise ConfigError(f"tasks: use one or both of {', '.join(TASKS)}, got {self.tasks}")
        for name in ("initial_target", "workspace_low", "workspace_high"):
            if len(getattr(self, name)) != 3:
                raise ConfigError(f"{name} needs 3 values")
        if any(lo >= hi for lo, hi in zip(self.workspace_low, self.workspace_high)):
            raise ConfigError("workspace_low must lie below workspace_high on every axis")
        if len(self.hand_initial_targets) != BARRETT_HAND.num_joints:
            raise ConfigError(f"hand_initial_targets needs {BARRETT_HAND.num_joints} values")
        self.spawn.validate()

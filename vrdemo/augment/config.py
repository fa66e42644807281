"""`vrdemo augment`'s parameters (`AugmentConfig`), every one of which enters the new version's fingerprint."""

from __future__ import annotations

from dataclasses import dataclass

from vrdemo.config import ConfigError, field, to_dict
from vrdemo.envs.render import CameraConfig
from vrdemo.envs.shapes import FAMILIES

# hand_kinds: which objects a hand demonstration is replayed on (augment/hand.py draws them)
HAND_KINDS = ("same", "all", "shapes", "all+shapes")
# approach: how a lift reach gets to its moved segment (augment/lift.py plans it)
APPROACHES = ("replan", "stretch")


@dataclass
class AugmentConfig:
    """Parameters of `vrdemo augment`; all of them enter the new version's fingerprint."""

    per_demo: int = field(32, doc="Accepted episodes wanted per source episode (ignored when total is set).")
    total: int = field(
        0, doc="Accepted episodes wanted in all, spread evenly over the source episodes (0: use per_demo)."
    )
    seed: int = field(
        0, doc="Seed of the scene draws; the same seed, source and parameters give the same episodes."
    )
    attempts: int = field(
        4, doc="Candidates drawn per wanted episode at most, before a source is given up on."
    )
    segment_distance: float = field(
        0.08,
        doc="Lift: the object-centric segment is the end of the reach within this distance (m) of the activation pose; it moves with the cylinder.",
    )
    approach: str = field(
        "replan",
        doc="Lift: how the reach gets to the moved segment: replan (straight, every axis a step per decision, the wrist turned on the way) or stretch (the person's approach with the extra steps spread over it).",
    )
    hand_kinds: str = field(
        "same",
        doc="Hand: draw new objects of the demonstration's kind (same), of every kind of the source's env (all), of the procedural families (shapes: box, rod, capsule, ellipsoid, handled, ring; docs/envs.md), or of both (all+shapes).",
    )
    hand_families: list[str] = field(
        factory=lambda: list(FAMILIES),
        doc="Hand, with hand_kinds shapes or all+shapes: the procedural families drawn (e.g. [ring, handled] to add grasps of those alone).",
    )
    keep_sources: bool = field(
        True, doc="Put the source episodes into the new version before the generated ones."
    )
    skip_failed: bool = field(
        False, doc="Leave out source episodes whose own replay failed (otherwise they are refused)."
    )
    batch_size: int = field(64, doc="Candidates replayed together in one batched env.")
    cameras: CameraConfig = field(
        factory=CameraConfig,
        doc="Cameras of the new version (`--cameras`); no names: the source's own cameras, at its size.",
    )

    def fingerprinted(self) -> dict:
        """The parameters a new version's fingerprint holds: every family drawn, as every augmentation
        drew them before hand_families could choose, leaves that key out, so their fingerprints stand."""
        parameters = to_dict(self)
        if list(self.hand_families) == list(FAMILIES):
            del parameters["hand_families"]
        return parameters

    def validate(self) -> None:
        if self.per_demo < 1:
            raise ConfigError(f"per_demo must be at least 1, got {self.per_demo}")
        if self.total < 0:
            raise ConfigError(f"total must be at least 1 (or 0 to use per_demo), got {self.total}")
        if self.attempts < 1:
            raise ConfigError(f"attempts must be at least 1, got {self.attempts}")
        if self.segment_distance <= 0:
            raise ConfigError("segment_distance must be positive")
        if self.approach not in APPROACHES:
            raise ConfigError(f"approach must be one of {', '.join(APPROACHES)}, got {self.approach!r}")
        if self.hand_kinds not in HAND_KINDS:
            raise ConfigError(f"hand_kinds must be one of {', '.join(HAND_KINDS)}, got {self.hand_kinds!r}")
        unknown = [f for f in self.hand_families if f not in FAMILIES]
        if unknown or not self.hand_families:
            raise ConfigError(
                f"hand_families: {', '.join(unknown) or 'none given'}; use some of {', '.join(FAMILIES)}"
            )
        if self.batch_size < 1:
            raise ConfigError("batch_size must be at least 1")

"""`vrdemo render`: each stage's pictures of its scene and its scripted expert, by stage name."""

from __future__ import annotations

from pathlib import Path

from vrdemo.config import ConfigError
from vrdemo.envs import stages


def _hand(out: Path, seed: int) -> list[Path]:
    from vrdemo.envs.hand.pictures import grasp_picture, shapes_picture

    return [
        grasp_picture(out / "hand_objects.png", seed=seed),
        shapes_picture(out / "hand_shapes.png", seed=seed),
    ]


def _lift(out: Path, seed: int) -> list[Path]:
    from vrdemo.envs.lift.pictures import lift_picture, zone_schematic, zones_picture

    return [
        zones_picture(out / "lift_zones.png", seed=seed),
        lift_picture(out / "lift_grasps.png", seed=seed),
        zone_schematic(out / "lift_zone_schematic.png"),
    ]


PICTURES = {stages.HAND.name: _hand, stages.LIFT.name: _lift}


def stage_pictures(stage: str, out: Path, seed: int = 0) -> list[Path]:
    """Write the stage's PNGs under `out`; hand: the scripted grasp of each object type and of each procedural family; lift: the scene, the zones, the expert's grasps."""
    if stage not in PICTURES:
        raise ConfigError(
            f"render: no pictures for the {stage} stage (stages with pictures: {', '.join(PICTURES)})"
        )
    out.mkdir(parents=True, exist_ok=True)
    return PICTURES[stage](out, seed)

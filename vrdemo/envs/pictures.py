"""`vrdemo render`: each stage's pictures of its scene and its scripted expert (`StageSpec.pictures`)."""

from __future__ import annotations

from pathlib import Path

from vrdemo.config import ConfigError
from vrdemo.envs import stages


def stage_pictures(stage: str, out: Path, seed: int = 0) -> list[Path]:
    """Write the stage's PNGs under `out`."""
    pictures = stages.get(stage).pictures
    if pictures is None:
        with_pictures = [name for name in stages.names() if stages.get(name).pictures is not None]
        raise ConfigError(
            f"render: no pictures for the {stage} stage (stages with pictures: {', '.join(with_pictures)})"
        )
    out.mkdir(parents=True, exist_ok=True)
    return pictures(out, seed)

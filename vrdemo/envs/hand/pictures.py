"""Pictures of the hand stage for the docs: the expert's grasp of each object type, and of each procedural family."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vrdemo.envs.hand.config import HandEnvConfig
from vrdemo.envs.hand.expert import HandExpert
from vrdemo.envs.hand.sim import HandBatch
from vrdemo.envs.objects import PRIMITIVE_TYPES
from vrdemo.envs.render import SlotRenderer
from vrdemo.envs.shapes import FAMILIES


def grasp_picture(
    out: Path, seed: int = 0, width: int = 360, height: int = 300, kinds: tuple[str, ...] = PRIMITIVE_TYPES
) -> Path:
    """One row per camera, one column per object kind, after n_grasp - 1 decisions."""
    from PIL import Image

    config = HandEnvConfig(objects=list(kinds))
    batch = HandBatch(config, num_envs=len(kinds), nthread=1)
    rng = np.random.default_rng(seed)
    for i, kind in enumerate(kinds):
        batch.reset(i, batch.sample_scene(rng, kind=kind))
    expert = HandExpert.for_batch(batch)
    obs = batch.observe()
    for _ in range(config.n_grasp - 1):
        obs = batch.step(expert.act(batch, obs)).obs
    renderer = SlotRenderer(batch, width, height)
    rows = [
        np.concatenate([renderer.render(i, cam) for i in range(len(kinds))], axis=1)
        for cam in ("side", "front")
    ]
    renderer.close()
    batch.close()
    Image.fromarray(np.concatenate(rows, axis=0)).save(out)
    return out


def shapes_picture(out: Path, seed: int = 0) -> Path:
    """The expert's grasp of one draw of each procedural family (vrdemo.envs.shapes)."""
    return grasp_picture(out, seed=seed, width=300, height=260, kinds=FAMILIES)


def hand_pictures(out: Path, seed: int = 0) -> list[Path]:
    """`vrdemo render --stage hand`: the scripted grasp of each object type and of each procedural family."""
    return [
        grasp_picture(out / "hand_objects.png", seed=seed),
        shapes_picture(out / "hand_shapes.png", seed=seed),
    ]

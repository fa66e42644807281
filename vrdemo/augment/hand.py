"""Hand-stage augmentation: a person's grasp, replayed on new objects, checked in physics.

The hand does not move in the hand stage, so the object-centric part is the
whole episode: the operator's retargeted theta trajectory is replayed, through
the same discretization as ingest, on objects drawn from the env's own spawn
distribution (position in the palm plane, distance, rotation, size, mass) of
the demonstration's kind, or of every kind (`hand_kinds: all`), or of the
procedural families (`shapes`, `all+shapes`), where the grasp may transfer. With the demonstration's own scene the replay is the
demonstration, action for action.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from vrdemo.augment.sources import SourceReport, Sources, generate_rounds, generated_meta
from vrdemo.augment.stages import AugmentStage, register
from vrdemo.config import ConfigError
from vrdemo.dataset.loading import DatasetError, stage_frames
from vrdemo.envs.force_test import DIRECTION_NAMES
from vrdemo.envs.hand.config import HandEnvConfig
from vrdemo.envs.hand.sim import HandBatch, HandScene
from vrdemo.envs.shapes import FAMILIES
from vrdemo.envs.stages import HAND
from vrdemo.ingest.replay import Episode, run_hand_commands

if TYPE_CHECKING:
    from vrdemo.augment.config import AugmentConfig


def with_drawn_kinds(env: HandEnvConfig, kinds: str, families: Sequence[str] = FAMILIES) -> HandEnvConfig:
    """The source's env, with the drawn procedural families among its objects where `kinds` draws them."""
    if "shapes" not in kinds:
        return env
    return dataclasses.replace(env, objects=[*env.objects, *(f for f in families if f not in env.objects)])


def draw_scene(
    batch: HandBatch, rng: np.random.Generator, kind: str, kinds: str, families: Sequence[str] = FAMILIES
) -> HandScene:
    """A new scene for a demonstration of object `kind`."""
    if kinds == "shapes":
        kind = families[int(rng.integers(len(families)))]
    elif kinds != "same":  # all and all+shapes: every kind the batch has, of the families those drawn
        pool = [k.name for k in batch.hm.kinds if k.name not in FAMILIES or k.name in families]
        kind = pool[int(rng.integers(len(pool)))]
    return batch.sample_scene(rng, seed=int(rng.integers(2**31)), kind=kind)


def failure_reason(force_test: list[bool]) -> str:
    """Why a replayed grasp failed: the first force-test direction it did not hold."""
    for name, held in zip(DIRECTION_NAMES, force_test):
        if not held:
            return f"dropped in the force test ({name})"
    return "not held"


def augment_hand(
    sources: Sources,
    usable: list[int],
    wanted: list[int],
    env: HandEnvConfig,
    config: AugmentConfig,
    progress,
):
    batch = HandBatch(env, num_envs=config.batch_size)
    reports: list[SourceReport] = []
    scenes: list[HandScene] = []
    theta: list[np.ndarray] = []
    for pos, want in zip(usable, wanted):
        episode = sources.indices[pos]
        try:
            scene = HandScene.from_dict(sources.scene(pos))
            batch.kind_by_name(scene.kind)
        except ConfigError as exc:
            batch.close()
            raise DatasetError(
                f"{sources.ds.root}: episode {episode}: its scene cannot be built ({exc})"
            ) from None
        f = sources.ds.episode_frames(episode)
        commanded = stage_frames(sources.ds, f).complete(sources.ds.root)[2]
        reports.append(SourceReport(episode, scene.kind, want))
        if len(commanded) != env.n_grasp:
            reports[
                -1
            ].unusable = f"{len(commanded)} decisions, the env's episodes have n_grasp = {env.n_grasp}"
        scenes.append(scene)
        theta.append(commanded.astype(float))

    def draw(s: int, rng: np.random.Generator):
        return (s, draw_scene(batch, rng, scenes[s].kind, config.hand_kinds, config.hand_families)), None

    def replay(candidates: list[tuple[int, HandScene]]) -> list[Episode]:
        episodes = run_hand_commands(
            batch, [scene for _, scene in candidates], np.stack([theta[s] for s, _ in candidates])
        )
        for ep in episodes:
            if not ep.success:
                ep.info["failure"] = failure_reason(ep.info["force_test"])
        return episodes

    def describe(s: int, candidate: tuple[int, HandScene], ep: Episode, index: int) -> dict:
        source, scene = scenes[s], candidate[1]
        return generated_meta(
            ep,
            reports[s].episode,
            sources.meta(usable[s]),
            index,
            {
                "kind": [source.kind, scene.kind],
                "position_change": [round(b - a, 6) for a, b in zip(source.position, scene.position)],
                "size": scene.size,
                "mass": scene.mass,
            },
        )

    try:
        generated, replayed = generate_rounds(reports, config, draw, replay, describe, progress)
    finally:
        batch.close()
    return reports, generated, replayed


register(
    HAND.name,
    AugmentStage(
        augment_hand,
        env_field="hand_env",
        env_for=lambda env, config: with_drawn_kinds(env, config.hand_kinds, config.hand_families),
    ),
)

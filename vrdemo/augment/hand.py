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

import numpy as np

from vrdemo.envs.force_test import DIRECTION_NAMES
from vrdemo.envs.hand_config import HandEnvConfig
from vrdemo.envs.hand_sim import HandBatch, HandScene
from vrdemo.envs.shapes import FAMILIES

HAND_KINDS = ("same", "all", "shapes", "all+shapes")


def with_drawn_kinds(env: HandEnvConfig, kinds: str) -> HandEnvConfig:
    """The source's env, with the procedural families among its objects where `kinds` draws them."""
    if "shapes" not in kinds:
        return env
    return dataclasses.replace(env, objects=[*env.objects, *(f for f in FAMILIES if f not in env.objects)])


def draw_scene(batch: HandBatch, rng: np.random.Generator, kind: str, kinds: str) -> HandScene:
    """A new scene for a demonstration of object `kind`."""
    if kinds != "same":  # all and all+shapes: every kind the batch has (with_drawn_kinds added the families)
        pool = list(FAMILIES) if kinds == "shapes" else [k.name for k in batch.hm.kinds]
        kind = pool[int(rng.integers(len(pool)))]
    return batch.sample_scene(rng, seed=int(rng.integers(2**31)), kind=kind)


def failure_reason(force_test: list[bool]) -> str:
    """Why a replayed grasp failed: the first force-test direction it did not hold."""
    for name, held in zip(DIRECTION_NAMES, force_test):
        if not held:
            return f"dropped in the force test ({name})"
    return "not held"

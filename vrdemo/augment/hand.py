"""Hand-stage augmentation: a person's grasp, replayed on new objects, checked in physics.

The hand does not move in the hand stage, so the object-centric part is the
whole episode: the operator's retargeted theta trajectory is replayed, through
the same discretization as ingest, on objects drawn from the env's own spawn
distribution (position in the palm plane, distance, rotation, size, mass) of
the demonstration's kind, or of every kind (`hand_kinds: all`), where the
grasp may transfer. With the demonstration's own scene the replay is the
demonstration, action for action.
"""

from __future__ import annotations

import numpy as np

from vrdemo.envs.hand_sim import FORCE_DIRECTION_NAMES, HandBatch, HandScene


def draw_scene(batch: HandBatch, rng: np.random.Generator, kind: str, kinds: str) -> HandScene:
    """A new scene for a demonstration of object `kind`."""
    if kinds == "all":
        kind = batch.hm.kinds[int(rng.integers(len(batch.hm.kinds)))].name
    return batch.sample_scene(rng, seed=int(rng.integers(2**31)), kind=kind)


def failure_reason(force_test: list[bool]) -> str:
    """Why a replayed grasp failed: the first force-test direction it did not hold."""
    for name, held in zip(FORCE_DIRECTION_NAMES, force_test):
        if not held:
            return f"dropped in the force test ({name})"
    return "not held"

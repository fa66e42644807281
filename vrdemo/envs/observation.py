"""Observation layouts by name: a group of values is found from the stage's observation names.

Each stage names its observation once (hand_sim.OBS_NAMES, lift_sim.LIFT_OBS_NAMES);
the code that writes or reads a group of values (the contacts, the joints, the
object's orientation) takes its slice from those names, so the layout is written
in one place and a reordering cannot leave a reader behind.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np


def group(names: Sequence[str], prefix: str) -> slice:
    """The slice of the names under `prefix` ('contact' -> contact.f1..f3); they must be contiguous."""
    where = [i for i, name in enumerate(names) if name == prefix or name.startswith(prefix + ".")]
    if not where:
        raise KeyError(f"no observation named {prefix!r} or {prefix}.*")
    if where != list(range(where[0], where[-1] + 1)):
        raise ValueError(f"the observation's {prefix}.* values are not contiguous")
    return slice(where[0], where[-1] + 1)


# Observation values that are flags or one-hot codes (a fingertip touching, the object's kind, the task): in [0, 1].
UNIT_PREFIXES = ("contact.", "type.", "task.")


def bounds(names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of every named value: the flags and codes in [0, 1], the scaled rest in [-1, 1]."""
    low = np.array([0.0 if name.startswith(UNIT_PREFIXES) else -1.0 for name in names], np.float32)
    return low, np.ones(len(names), np.float32)


def observation_space(names: Sequence[str]) -> gym.spaces.Box:
    """A stage's gymnasium observation space, its bounds from the names."""
    low, high = bounds(names)
    return gym.spaces.Box(low=low, high=high, dtype=np.float32)


def index(names: Sequence[str], name: str) -> int:
    """The position of one named value."""
    return list(names).index(name)


__all__ = ["bounds", "group", "index", "observation_space"]

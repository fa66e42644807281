"""A stage's continuous command -> its env's discrete commands, by stage name (the rule is the
stage spec's `commands`, envs/commands.py's for the built-in stages)."""

from __future__ import annotations

from typing import Any

import numpy as np

from vrdemo.envs import stages
from vrdemo.envs.commands import STICK_DEAD_ZONE, CommandRule


def rule(stage: str) -> CommandRule:
    rule = stages.get(stage).commands
    if rule is None:
        raise ValueError(f"stage {stage!r} has no continuous command rule")
    return rule


def sim_targets(stage: str, sim: Any) -> tuple[np.ndarray, float]:
    """The sim's current targets the rule compares against, and its step: (N, 8) and step_size for the
    hand, (N, 3) IK target and target_step for the lift."""
    return rule(stage).targets(sim)


def continuous_to_discrete(
    stage: str,
    continuous: np.ndarray,
    current_targets: np.ndarray,
    step: float | np.ndarray | None = None,
    stick_dead_zone: float = STICK_DEAD_ZONE,
) -> np.ndarray:
    """(N, C) continuous commands (a dataset's `action`) -> (N, B) int64 discrete commands (`action.discrete`),
    against the env's current targets; `step`: the env's (default: the stage's default config's)."""
    r = rule(stage)
    if step is None:
        step = float(r.step(stages.get(stage).sim_config()))
    return r.discrete(continuous, current_targets, step, stick_dead_zone)

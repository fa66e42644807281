"""The operator's continuous command -> the env's discrete commands, for each stage.

A dataset's `action` is what the operator asked for each decision (LeRobot's
policies regress it); the env takes discrete commands (`action.discrete`).
One rule turns the first into the second, for ingest, record and a LeRobot
policy run in vrdemo's envs alike:

- hand: `action` is theta, the 8 joint targets asked; each branch is
  `actions.discretize(theta, tau, step)` against the env's current targets tau
  (`HandBatch.targets`, step `HandBatch.step_size`).
- lift: `action` is the controller's IK target (x, y, z, robot frame), the
  thumbstick (x, y) and the grasp button. The target branches are
  `discretize(controller, ik_target, step)` against the env's current IK target
  (`LiftBatch.target`, step `LiftBatch.target_step`); pitch and yaw are the
  thumbstick past a dead zone (`stick_actions`); grasp is the button held
  (above 0.5). The env ignores all six while the grasp skill runs.

Each stage's spec carries its rule (`StageSpec.commands`); by stage name, with a stage's sim
(`envs.stage_commands`):

    targets, step = sim_targets(stage, sim)
    sim.step(continuous_to_discrete(stage, continuous, targets, step))
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from vrdemo.envs.actions import DECREASE, INCREASE, KEEP, discretize

STICK_DEAD_ZONE = 0.5  # thumbstick deflection below which pitch and yaw keep (ingest's default)
BUTTON_HELD = 0.5  # a grasp button value above this is pressed


def stick_actions(thumbstick: np.ndarray, dead_zone: float) -> tuple[np.ndarray, np.ndarray]:
    """(pitch, yaw) actions (K,) each from thumbstick (K, 2): up increases pitch, left increases yaw."""
    x, y = thumbstick[:, 0], thumbstick[:, 1]
    pitch = np.where(y > dead_zone, INCREASE, np.where(y < -dead_zone, DECREASE, KEEP))
    yaw = np.where(x < -dead_zone, INCREASE, np.where(x > dead_zone, DECREASE, KEEP))
    return pitch.astype(np.int64), yaw.astype(np.int64)


def stick_for(pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """A thumbstick deflection (K, 2) that gives these actions (the scripted operator's)."""
    y = np.select([pitch == INCREASE, pitch == DECREASE], [0.9, -0.9], 0.0)
    x = np.select([yaw == INCREASE, yaw == DECREASE], [-0.9, 0.9], 0.0)
    return np.stack([x, y], axis=1)


def hand_commands(theta: np.ndarray, targets: np.ndarray, step: float | np.ndarray) -> np.ndarray:
    """(N, 8) theta asked -> (N, 8) discrete commands against the current targets."""
    return discretize(theta, targets, step)


def lift_commands(
    continuous: np.ndarray,
    ik_target: np.ndarray,
    step: float | np.ndarray,
    stick_dead_zone: float = STICK_DEAD_ZONE,
) -> np.ndarray:
    """(N, 6) controller target, thumbstick, button -> (N, 6) discrete commands against the IK target."""
    continuous = np.asarray(continuous, dtype=float).reshape(-1, 6)
    actions = np.zeros((len(continuous), 6), np.int64)
    actions[:, :3] = discretize(continuous[:, :3], np.asarray(ik_target).reshape(-1, 3), step)
    actions[:, 3], actions[:, 4] = stick_actions(continuous[:, 3:5], stick_dead_zone)
    actions[:, 5] = continuous[:, 5] > BUTTON_HELD
    return actions


def _hand_rule(continuous, targets, step, stick_dead_zone):
    targets = np.asarray(targets)
    return hand_commands(np.asarray(continuous).reshape(-1, targets.shape[-1]), targets, step)


@dataclass(frozen=True)
class CommandRule:
    """A stage's rule: how its continuous command becomes discrete commands, and what of the sim it reads."""

    discrete: Callable[
        [np.ndarray, np.ndarray, Any, float], np.ndarray
    ]  # (continuous, targets, step, dead zone)
    targets: Callable[[Any], tuple[np.ndarray, float]]  # sim -> (current targets, step)
    step: Callable[[Any], float]  # the stage's env config -> step


HAND_COMMANDS = CommandRule(
    _hand_rule, lambda sim: (sim.targets, sim.step_size), lambda c: c.joint_speed * c.dt_fixed
)
LIFT_COMMANDS = CommandRule(
    lift_commands, lambda sim: (sim.target, sim.target_step), lambda c: c.target_speed * c.dt_fixed
)

"""Replaying demonstrations in the stage's env: discretize, step, record.

All episodes of an ingest are replayed together in one batched simulator, each
in the scene its log's header names. Each decision the operator's command is
discretized against the env's *current* targets (actions.discretize, the
paper's rule) and applied with eq. (1), exactly as `vrdemo record` does live, so
the replay reproduces what the operator saw.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import cast

import numpy as np

from vrdemo.config import ConfigError
from vrdemo.envs.actions import discretize
from vrdemo.envs.commands import hand_commands
from vrdemo.envs.hand.config import HandEnvConfig
from vrdemo.envs.hand.sim import HandBatch, HandScene
from vrdemo.envs.lift.config import LiftEnvConfig
from vrdemo.envs.lift.env import lift_outcome
from vrdemo.envs.lift.sim import REACH, LiftBatch, LiftScene
from vrdemo.ingest.demonstration import Demonstration
from vrdemo.ingest.interventions import (
    PolicyControl,
    apply_policy_control,
    intervention_flags,
    proposed_actions,
)
from vrdemo.readers import LogError


@dataclass
class Episode:
    demo: Demonstration | None  # None for episodes augment generated
    scene: dict
    obs: np.ndarray  # (K, O) float32, before each decision
    action: np.ndarray  # (K, B) int64
    continuous: np.ndarray  # (K, C) float32: what the operator asked for
    reward: np.ndarray  # (K,) float32, after each decision
    done: np.ndarray  # (K,) bool
    agent_control: np.ndarray  # (K,) bool: the action was used (lift: False while the skill runs)
    success: bool
    info: dict = field(default_factory=dict)
    # Where a policy drove (vrdemo record --policy): (K,) the operator's command was stepped, and
    # (K, B) the policy's proposals (-1 where none); None for a demonstration.
    intervention: np.ndarray | None = None
    proposed: np.ndarray | None = None


def build_hand_scene(demo: Demonstration, batch: HandBatch) -> HandScene:
    try:
        scene = HandScene.from_dict(demo.log.header.scene)
        batch.kind_by_name(scene.kind)
    except ConfigError as exc:
        raise LogError(demo.log.path, 1, f"header: the scene cannot be built: {exc}") from None
    return scene


def build_lift_scene(demo: Demonstration) -> LiftScene:
    try:
        return LiftScene.from_dict(demo.log.header.scene)
    except ConfigError as exc:
        raise LogError(demo.log.path, 1, f"header: the scene cannot be built: {exc}") from None


def hand_actions(batch: HandBatch, theta: np.ndarray) -> np.ndarray:
    """(N, 8) commanded theta -> the decision's (N, 8) actions against the current targets."""
    return hand_commands(theta, batch.targets, batch.step_size)


def lift_actions(
    batch: LiftBatch, target: np.ndarray, pitch: np.ndarray, yaw: np.ndarray, grasp: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The decision's (N, 6) actions from the controller's commands, and where the agent has control
    (the reach phase; the env ignores actions while the skill runs, so they are recorded as 0)."""
    control = batch.phase == REACH
    actions = np.zeros((len(target), 6), np.int64)
    actions[:, :3] = discretize(target, batch.target, batch.target_step)
    actions[:, 3], actions[:, 4], actions[:, 5] = pitch, yaw, grasp
    actions[~control] = 0
    return actions, control


def replay_hand(
    demos: list[Demonstration], config: HandEnvConfig, nthread: int | None = None
) -> list[Episode]:
    batch = HandBatch(config, num_envs=len(demos), nthread=nthread)
    try:
        scenes = [build_hand_scene(d, batch) for d in demos]
        theta = np.stack([cast(np.ndarray, d.theta) for d in demos])  # hand demonstrations carry theta
        episodes = run_hand_commands(batch, scenes, theta, [d.control for d in demos])
    finally:
        batch.close()
    for ep, d in zip(episodes, demos):
        ep.demo = d
    return episodes


def run_hand_commands(
    batch: HandBatch,
    scenes: list[HandScene],
    theta: np.ndarray,
    controls: list[PolicyControl | None] | None = None,
) -> list[Episode]:
    """Each slot of `batch` runs its scene with its (n_grasp, 8) commanded theta, discretized
    decision by decision against the env's current targets (ingest, record and augment alike);
    where a policy drove (`controls`), its logged proposals wherever the operator did not act."""
    n, K = len(scenes), batch.config.n_grasp
    for i in range(batch.num_envs):
        batch.reset(i, scenes[i] if i < n else scenes[0])
    obs = np.zeros((n, K, 38), np.float32)
    actions = np.zeros((n, K, 8), np.int64)
    reward = np.zeros((n, K), np.float32)
    done = np.zeros((n, K), bool)
    current = batch.observe()[:n]
    for k in range(K):
        obs[:, k] = current
        actions[:, k] = hand_actions(batch, _pad_rows(theta[:, k], batch.num_envs))[:n]
        if controls is not None:
            apply_policy_control(actions[:, k], controls, k)
        result = batch.step(_pad_rows(actions[:, k], batch.num_envs))
        reward[:, k], done[:, k] = result.reward[:n], result.terminated[:n]
        current = result.obs[:n]
    return [
        Episode(
            None,
            scenes[i].to_dict(),
            obs[i],
            actions[i],
            theta[i].astype(np.float32),
            reward[i],
            done[i],
            np.ones(K, bool),
            bool(result.success[i]),
            {"object": scenes[i].kind, "force_test": result.force_test[i].tolist()},
            *_control_record(controls[i] if controls is not None else None, K, actions.shape[2]),
        )
        for i in range(n)
    ]


def _control_record(control: PolicyControl | None, decisions: int, width: int) -> tuple:
    """An Episode's intervention flags and the policy's proposals, (None, None) for a demonstration."""
    if control is None:
        return None, None
    return intervention_flags(control, decisions), proposed_actions(control, decisions, width)


def _pad_rows(values: np.ndarray, rows: int) -> np.ndarray:
    """A batch larger than the scenes it runs (the last round of augment) steps its idle slots with
    copies of row 0; their outcomes are never read."""
    if len(values) == rows:
        return values
    return np.concatenate([values, np.repeat(values[:1], rows - len(values), axis=0)])


def replay_lift(
    demos: list[Demonstration], config: LiftEnvConfig, nthread: int | None = None
) -> list[Episode]:
    scenes = [build_lift_scene(d) for d in demos]
    # Commands padded to a common length; a log that ends early holds its last command.
    length = np.array([d.decisions for d in demos])
    width = int(length.max())

    def pad(get):
        return np.stack(
            [np.concatenate([get(d), np.repeat(get(d)[-1:], width - d.decisions, axis=0)]) for d in demos]
        )

    target, stick = pad(lambda d: d.controller), pad(lambda d: d.stick)
    pitch, yaw, grasp = pad(lambda d: d.pitch), pad(lambda d: d.yaw), pad(lambda d: d.grasp)
    rows = np.arange(len(demos))
    controls = [d.control for d in demos]

    def decide(k: int, batch: LiftBatch) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        j = np.minimum(k, length - 1)
        continuous = np.concatenate([target[rows, j], stick[rows, j], grasp[rows, j, None]], axis=1).astype(
            np.float32
        )
        actions, control = lift_actions(batch, target[rows, j], pitch[rows, j], yaw[rows, j], grasp[rows, j])
        apply_policy_control(actions, controls, k)
        actions[~control] = 0  # the env ignores them while the skill runs, as it did live
        return actions, continuous, control

    batch = LiftBatch(config, num_envs=len(demos), nthread=nthread)
    try:
        episodes = run_lift_commands(batch, scenes, decide)
    finally:
        batch.close()
    for ep, d in zip(episodes, demos):
        ep.demo = d
        ep.intervention, ep.proposed = _control_record(d.control, len(ep.obs), ep.action.shape[1])
    return episodes


def run_lift_commands(batch: LiftBatch, scenes: list[LiftScene], decide) -> list[Episode]:
    """Each slot of `batch` runs its scene to the end of its episode; `decide(k, batch)` gives the
    decision's (N, 6) actions, (N, 6) continuous commands and (N,) agent-control flags."""
    n = batch.num_envs
    config = batch.config
    limit = config.max_decisions
    records: list[dict[str, list]] = [
        {k: [] for k in ("obs", "action", "continuous", "reward", "done", "control")} for _ in range(n)
    ]
    over = np.zeros(n, bool)
    success = np.zeros(n, bool)
    for i in range(n):
        batch.reset(i, scenes[i] if i < len(scenes) else scenes[0])
    over[len(scenes) :] = True
    current = batch.observe()
    for k in range(limit):
        if over.all():
            break
        actions, continuous, control = decide(k, batch)
        result = batch.step(actions)
        ended = result.terminated | result.truncated
        for i in np.flatnonzero(~over):
            r = records[i]
            r["obs"].append(current[i])
            r["action"].append(actions[i])
            r["continuous"].append(continuous[i])
            r["reward"].append(result.reward[i])
            r["done"].append(ended[i])
            r["control"].append(control[i])
        success[ended & ~over] = result.success[ended & ~over]
        over |= ended
        current = result.obs
    episodes = []
    for i, scene in enumerate(scenes):
        r = records[i]
        outcome = lift_outcome(batch, i)
        episodes.append(
            Episode(
                None,
                scene.to_dict(),
                np.array(r["obs"], np.float32),
                np.array(r["action"], np.int64),
                np.array(r["continuous"], np.float32),
                np.array(r["reward"], np.float32),
                np.array(r["done"], bool),
                np.array(r["control"], bool),
                bool(success[i]),
                dict(outcome, object="cylinder"),
            )
        )
    return episodes

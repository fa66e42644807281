"""Lift-stage augmentation: a person's reach, re-anchored to a new cylinder, checked in physics.

After MimicGen (Mandlekar et al., CoRL 2023): a demonstration is an approach
followed by an object-centric segment (the last part of the reach, within
`segment_distance` of the activation pose). For a new scene the segment is
moved with the object, so the hand meets the new cylinder exactly as the
person's met theirs:

  top grasp   the segment moves with the cylinder's top face (its centre on
              the table moves by the change in x, y; the face by twice the
              change in half height);
  side grasp  it moves with the cylinder's axis, and outwards along the
              approach by the change in radius, at the same height above the
              centre.

The IK target moves on a lattice of one action step per axis, so the move is
rounded to whole steps and the new cylinder is shifted by the remainder
(at most half a step, 2.5 mm, per axis): the hand-object relation of the
segment is then reproduced exactly, not approximately. The approach is the
person's own, with the extra steps the move needs spread evenly over the
the approach is re-planned: every axis moves a step per decision towards the
moved segment's start until it is there, and the wrist turns by the person's
net pitch and yaw steps on the way (`transform`'s `stretch` keeps the person's
approach instead and spreads the extra steps over it). With the demonstration's
own scene the move is zero and the episode is the demonstration, action for
action. Every candidate is replayed in the
batched env with the env's grasp skill; only successes are kept.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from vrdemo.augment.config import APPROACHES
from vrdemo.augment.sources import SourceReport, Sources, generate_rounds, generated_meta
from vrdemo.augment.stages import AugmentStage, register
from vrdemo.config import ConfigError
from vrdemo.dataset.loading import DatasetError, stage_frames
from vrdemo.envs.actions import DIRECTION
from vrdemo.envs.commands import stick_for
from vrdemo.envs.lift.config import LiftEnvConfig
from vrdemo.envs.lift.model import TABLE_TOP
from vrdemo.envs.lift.sim import REACH, LiftBatch, LiftScene
from vrdemo.envs.stages import LIFT
from vrdemo.ingest.replay import Episode, run_lift_commands

if TYPE_CHECKING:
    from vrdemo.augment.config import AugmentConfig

GRASP_BRANCH = 5


@dataclass
class LiftSource:
    """What augmentation needs of one demonstrated lift episode."""

    index: int  # episode index in the source dataset
    scene: LiftScene
    actions: np.ndarray  # (A + 1, 6) the reach: A moves, then the activation
    targets: np.ndarray  # (A + 1, 3) the IK target before each of those decisions
    segment_start: int  # first decision of the object-centric segment

    @property
    def activation(self) -> int:
        return len(self.actions) - 1


class SourceError(ValueError):
    """A source episode augmentation cannot use; the message says why."""


def lift_source(
    index: int,
    scene: LiftScene,
    actions: np.ndarray,
    control: np.ndarray,
    config: LiftEnvConfig,
    segment_distance: float,
) -> LiftSource:
    """The reach of a recorded episode (actions where the agent had control, up to the activation)."""
    reach = np.asarray(actions)[np.asarray(control, bool)]
    grasp = np.flatnonzero(reach[:, GRASP_BRANCH] == 1)
    if len(grasp) == 0:
        raise SourceError("the episode never activates the grasp")
    reach = reach[: grasp[0] + 1]
    step = config.target_speed * config.dt_fixed
    lo, hi = np.asarray(config.workspace_low), np.asarray(config.workspace_high)
    targets = np.empty((len(reach), 3))
    targets[0] = config.initial_target
    for k in range(len(reach) - 1):
        targets[k + 1] = np.clip(targets[k] + DIRECTION[reach[k, :3]] * step, lo, hi)
    far = np.flatnonzero(np.linalg.norm(targets - targets[-1], axis=1) > segment_distance)
    return LiftSource(index, scene, reach.astype(np.int64), targets, int(far[-1] + 1) if len(far) else 0)


@dataclass
class LiftCandidate:
    source: LiftSource
    scene: LiftScene
    actions: np.ndarray  # (A', 6) the new reach, activation last
    move: np.ndarray  # (3,) IK-target move of the segment, in whole steps (m)
    added_decisions: int  # decisions appended to the approach


def segment_move(source: LiftSource, scene: LiftScene) -> np.ndarray:
    """The (unrounded) move of the object-centric segment from the source's cylinder to `scene`'s."""
    old = source.scene
    move = np.zeros(3)
    move[:2] = np.subtract(scene.position[:2], old.position[:2])
    if scene.task == "top":
        move[2] = 2 * (scene.half_length - old.half_length)
    else:
        out = source.targets[-1][:2] - np.asarray(old.position[:2])
        norm = np.linalg.norm(out)
        if norm > 1e-9:
            move[:2] += (scene.radius - old.radius) * out / norm
        move[2] = scene.position[2] - old.position[2]
    return move


def snap_scene(source: LiftSource, scene: LiftScene, step: float) -> tuple[LiftScene, np.ndarray]:
    """Round the segment's move to whole IK steps and shift the cylinder by the remainder."""
    move = segment_move(source, scene)
    rounded = np.round(move / step) * step
    position = list(scene.position)
    position[0] += float(rounded[0] - move[0])
    position[1] += float(rounded[1] - move[1])
    half_length = scene.half_length
    if scene.task == "top":
        half_length = source.scene.half_length + rounded[2] / 2
        position[2] = TABLE_TOP + half_length
    snapped = LiftScene(
        scene.task,
        position,
        list(scene.quat),
        scene.radius,
        float(half_length),
        scene.mass,
        scene.friction,
        scene.seed,
    )
    return snapped, rounded


def spread_steps(axis_moves: np.ndarray, extra: int) -> tuple[np.ndarray, int]:
    """Add `extra` (signed) whole steps to one axis's approach moves (values in -1, 0, 1).

    Each decision can take one more step in the wanted direction if it was idle
    or moving the other way; the steps are spread evenly over those decisions,
    and what they cannot hold is returned as steps still to append.
    """
    moves = axis_moves.copy()
    if extra == 0:
        return moves, 0
    sign = int(np.sign(extra))
    room = np.flatnonzero(moves != sign)
    take = min(abs(extra), len(room))
    if take:
        chosen = room[np.round(np.linspace(0, len(room) - 1, take)).astype(int)] if take < len(room) else room
        moves[chosen] += sign
    return moves, (abs(extra) - take) * sign


def transform(
    source: LiftSource, scene: LiftScene, config: LiftEnvConfig, approach: str = "replan"
) -> LiftCandidate:
    """The new reach for `scene`: an approach to the moved segment, then the person's segment.

    `replan` (default) goes straight for the moved segment's start, every axis a step per
    decision until it is there, turning the wrist by the person's net pitch and yaw steps on
    the way: what a policy can learn, since each action follows from the state. `stretch`
    keeps the person's approach and spreads the extra steps over it, which keeps their
    timing but makes the added steps unpredictable from the state (measured: BC fits it
    worse). With no move (the demonstration's own scene) both give the person's reach.
    """
    if approach not in APPROACHES:
        raise ValueError(f"approach must be one of {', '.join(APPROACHES)}, got {approach!r}")
    step = config.target_speed * config.dt_fixed
    snapped, move = snap_scene(source, scene, step)
    steps = np.round(move / step).astype(int)
    s = source.segment_start
    if not steps.any():
        return LiftCandidate(source, snapped, source.actions.copy(), move, 0)
    if approach == "replan":
        head = _straight_approach(source, steps)
    else:
        head = _stretched_approach(source, steps)
    actions = np.concatenate([head, source.actions[s:]])
    return LiftCandidate(source, snapped, actions, move, len(head) - s)


def _as_actions(moves: np.ndarray) -> np.ndarray:
    """Signed unit moves (-1, 0, 1) -> actions (2, 0, 1)."""
    return np.select([moves == 1, moves == -1], [1, 2], 0).astype(np.int64)


def _straight_approach(source: LiftSource, steps: np.ndarray) -> np.ndarray:
    s = source.segment_start
    own = DIRECTION[source.actions[:s]].astype(int)  # (s, 6) signed unit moves of the person's approach
    remaining = np.concatenate(
        [own[:, :3].sum(axis=0) + steps, own[:, 3:5].sum(axis=0)]
    )  # position, pitch, yaw
    length = int(np.abs(remaining).max())
    head = np.zeros((length, 6), np.int64)
    for k in range(length):
        moves = np.sign(remaining)
        head[k, :5] = _as_actions(moves)
        remaining -= moves
    return head


def _stretched_approach(source: LiftSource, steps: np.ndarray) -> np.ndarray:
    s = source.segment_start
    approach = DIRECTION[source.actions[:s, :3]].astype(int)  # (s, 3) in -1, 0, 1
    left = np.zeros(3, int)
    for axis in range(3):
        approach[:, axis], left[axis] = spread_steps(approach[:, axis], int(steps[axis]))
    tail = int(np.abs(left).max())
    appended = np.zeros((tail, 3), int)
    for axis in range(3):
        appended[: abs(left[axis]), axis] = np.sign(left[axis])
    moves = np.concatenate([approach, appended])
    head = np.zeros((len(moves), 6), np.int64)
    head[:, :3] = _as_actions(moves)
    head[:s, 3:5] = source.actions[:s, 3:5]
    return head


def reject_reason(candidate: LiftCandidate, config: LiftEnvConfig) -> str | None:
    """Why a candidate cannot be replayed as planned, before any physics (None: it can)."""
    if len(candidate.actions) > config.n_pos:
        return "reach longer than n_pos"
    step = config.target_speed * config.dt_fixed
    lo, hi = np.asarray(config.workspace_low), np.asarray(config.workspace_high)
    path = config.initial_target + np.cumsum(DIRECTION[candidate.actions[:-1, :3]] * step, axis=0)
    if np.any(path < lo - 1e-9) or np.any(path > hi + 1e-9):
        return "IK target leaves the workspace"
    sp = config.spawn
    x, y, _ = candidate.scene.position
    if not (sp.x[0] <= x <= sp.x[1] and sp.y[0] <= y <= sp.y[1]):
        return "cylinder outside the spawn area"
    if not sp.half_length[0] <= candidate.scene.half_length <= sp.half_length[1]:
        return "cylinder height outside the spawn range"
    return None


def draw_scene(batch: LiftBatch, rng: np.random.Generator, task: str) -> LiftScene:
    return batch.sample_scene(rng, seed=int(rng.integers(2**31)), task=task)


def padded_actions(candidates: list[LiftCandidate], slots: int) -> np.ndarray:
    """(slots, L, 6) every candidate's reach, zeros after it (the env ignores actions once the skill runs)."""
    width = max(len(c.actions) for c in candidates)
    out = np.zeros((slots, width, 6), np.int64)
    for i, c in enumerate(candidates):
        out[i, : len(c.actions)] = c.actions
    return out


def augment_lift(
    sources: Sources,
    usable: list[int],
    wanted: list[int],
    env: LiftEnvConfig,
    config: AugmentConfig,
    progress,
):
    reports: list[SourceReport] = []
    parsed: list[LiftSource | None] = []
    for pos, want in zip(usable, wanted):
        episode = sources.indices[pos]
        try:
            scene = LiftScene.from_dict(sources.scene(pos))
        except ConfigError as exc:
            raise DatasetError(
                f"{sources.ds.root}: episode {episode}: its scene cannot be built ({exc})"
            ) from None
        reports.append(SourceReport(episode, scene.task, want))
        f = sources.ds.episode_frames(episode)
        n = len(f["index"])
        try:
            parsed.append(
                lift_source(
                    episode,
                    scene,
                    stage_frames(sources.ds, f).complete(sources.ds.root)[1],
                    f["agent_control"].reshape(n),
                    env,
                    config.segment_distance,
                )
            )
        except SourceError as exc:
            reports[-1].unusable = str(exc)
            parsed.append(None)
    batch = LiftBatch(env, num_envs=config.batch_size)

    def draw(s: int, rng: np.random.Generator):
        source = parsed[s]
        assert source is not None  # only usable sources are drawn from
        candidate = transform(source, draw_scene(batch, rng, source.scene.task), env, config.approach)
        reason = reject_reason(candidate, env)
        return (candidate, None) if reason is None else (None, reason)

    def describe(s: int, candidate: LiftCandidate, ep: Episode, index: int) -> dict:
        return generated_meta(
            ep,
            candidate.source.index,
            sources.meta(usable[s]),
            index,
            {
                "segment_move": [round(float(v), 6) for v in candidate.move],
                "segment_start": candidate.source.segment_start,
                "added_decisions": candidate.added_decisions,
                "radius_change": round(candidate.scene.radius - candidate.source.scene.radius, 6),
                "half_length_change": round(
                    candidate.scene.half_length - candidate.source.scene.half_length, 6
                ),
            },
        )

    try:
        generated, replayed = generate_rounds(
            reports, config, draw, lambda cands: replay_lift_candidates(batch, cands), describe, progress
        )
    finally:
        batch.close()
    return reports, generated, replayed


def replay_lift_candidates(batch: LiftBatch, candidates: list[LiftCandidate]) -> list[Episode]:
    """Each candidate's reach stepped in `batch`; the continuous commands recorded are the IK
    targets the actions ask for (no controller was held), the thumbstick and button that give them.
    The button reads held from the activation to the episode's end, as in a person's logs (they
    hold the trigger while the hand grasps and the arm lifts): a policy that regresses `action`
    learns a step, not a one-decision impulse among ~220 zeros."""
    plan = padded_actions(candidates, batch.num_envs)
    step = batch.target_step

    def decide(k: int, b: LiftBatch):
        control = b.phase == REACH
        actions = plan[:, k] if k < plan.shape[1] else np.zeros_like(plan[:, 0])
        actions = np.where(control[:, None], actions, 0)
        commanded = b.target + DIRECTION[actions[:, :3]] * step
        button = np.where(control, actions[:, 5], 1)[:, None]
        continuous = np.concatenate(
            [commanded, stick_for(actions[:, 3], actions[:, 4]), button], axis=1
        ).astype(np.float32)
        return actions, continuous, control

    episodes = run_lift_commands(batch, [c.scene for c in candidates], decide)
    for ep in episodes:
        if not ep.success:
            ep.info["failure"] = lift_failure(ep.info)
    return episodes


def lift_failure(info: dict) -> str:
    if not info.get("activated"):
        return "episode ended before the activation (cylinder knocked off the table)"
    if not info.get("correct_activation"):
        return "activation outside the task's zone"
    if not info.get("lifted"):
        return "not lifted"
    return "dropped in the force test"


register(LIFT.name, AugmentStage(augment_lift, env_field="lift_env"))

"""A scripted reach expert for the lift stage (no learning).

It plays the teleoperator of the paper's section III-E.3: it moves the IK
target through a few waypoints to a pre-grasp pose for the requested task,
turns the wrist, waits for the arm to settle and presses the grasp button; the
grasp itself is the skill's. Its targets turn into discrete actions with the
controller rule ingest applies (d = waypoint - IK target, per coordinate, with
a dead band of one step), so its episodes are what a careful operator would
record. It reads the scene (privileged), as an operator sees it.
"""

from __future__ import annotations

import numpy as np

from vrdemo.envs.actions import discretize
from vrdemo.envs.lift.geometry import palm_pose, pitch_yaw, solve_arm
from vrdemo.envs.lift.sim import GRASP, REACH, LiftBatch

GAP = 0.012  # palm face to the object, as the hand stage's spawn (0.008-0.025)
# side grasp: palm centre this far above the cylinder's centre (keeps the palm off the table)
SIDE_LIFT = 0.01
CLEARANCE = 0.10  # height of the pre-grasp pose over the object's top
STANDOFF = 0.10  # side grasp: pre-grasp distance from the cylinder surface
SETTLE = 0.008  # palm within this of the IK target before activating (the servos sag a few mm under the hand's weight)
STILL = 0.0005  # ... and moving less than this per decision (m)
PITCH_TOLERANCE = 0.06  # rad


class LiftExpert:
    """Waypoint follower per slot of a LiftBatch."""

    def __init__(self, num_envs: int, approach_task: np.ndarray | None = None):
        """`approach_task` (N,) of task indices makes it approach for that task instead
        of the requested one (wrong-zone demonstrations and tests)."""
        self.approach_task = approach_task
        self.stage: np.ndarray = np.zeros(num_envs, np.int64)
        self.approach = np.full(num_envs, np.nan)
        self.last_palm = np.zeros((num_envs, 3))

    def reset(self, index: np.ndarray | None = None) -> None:
        slots = slice(None) if index is None else index
        self.stage[slots] = 0
        self.approach[slots] = np.nan

    def plan(self, batch: LiftBatch) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Waypoints (N, S, 3), pitch and yaw goals (N,), and the number of waypoints (N,)."""
        pos, _ = batch.object_pose()
        r, h = batch.radius, batch.half_length
        top = pos[:, 2] + h
        n = batch.num_envs
        side = (batch.task_index if self.approach_task is None else self.approach_task) == 1
        approach = np.where(side, self._side_approach(batch, pos, r), 0.0)
        u = np.stack([np.cos(approach), np.sin(approach), np.zeros(n)], axis=1)
        waypoints = np.zeros((n, 3, 3))
        # top: above it, then down to GAP over its top face
        waypoints[~side, 0] = np.column_stack([pos[:, 0], pos[:, 1], top + CLEARANCE])[~side]
        waypoints[~side, 1] = np.column_stack([pos[:, 0], pos[:, 1], top + GAP])[~side]
        waypoints[~side, 2] = waypoints[~side, 1]
        # side: stand off high, come down beside it, then move in to GAP from its surface
        standoff = pos - (r + STANDOFF)[:, None] * u
        final = pos - (r + GAP)[:, None] * u
        height = pos[:, 2] + SIDE_LIFT
        waypoints[side, 0] = np.column_stack([standoff[:, 0], standoff[:, 1], top + CLEARANCE])[side]
        waypoints[side, 1] = np.column_stack([standoff[:, 0], standoff[:, 1], height])[side]
        waypoints[side, 2] = np.column_stack([final[:, 0], final[:, 1], height])[side]
        pitch = np.where(side, np.pi / 2, 0.0)
        yaw = np.where(side, approach, 0.0)
        return waypoints, pitch, yaw, np.full(n, 3)

    def _side_approach(self, batch: LiftBatch, pos: np.ndarray, radius: np.ndarray) -> np.ndarray:
        """Azimuth of the side approach per slot, chosen once per episode.

        Straight out from the base the shoulder reaches its limit before the
        wrist can level the palm; so the expert tries approaches from the
        left and right and keeps the one whose final pose the IK reaches best
        (as an operator would try the comfortable side).
        """
        todo = np.flatnonzero(np.isnan(self.approach))
        if len(todo) == 0:
            return self.approach
        azimuth = np.arctan2(pos[todo, 1], pos[todo, 0])
        best: np.ndarray = azimuth.copy()
        best_cost: np.ndarray = np.full(len(todo), np.inf)
        for offset in np.radians([-90, 90, -60, 60, -120, 120]):
            yaw = np.arctan2(np.sin(azimuth + offset), np.cos(azimuth + offset))
            normal = np.stack([np.cos(yaw), np.sin(yaw), np.zeros(len(todo))], axis=1)
            palm = pos[todo] - (radius[todo] + GAP)[:, None] * normal
            palm[:, 2] += SIDE_LIFT
            pitch = np.full(len(todo), np.pi / 2)
            q = np.tile(batch.q_home, (len(todo), 1))
            q = solve_arm(q, palm, pitch, yaw, 60, batch.config.ik_elbow_weight)
            reached, _ = palm_pose(q)
            margin = np.minimum(q - batch.lm.arm_range[:, 0], batch.lm.arm_range[:, 1] - q).min(axis=1)
            cost = np.linalg.norm(reached - palm, axis=1) + 0.01 * np.maximum(0.2 - margin, 0)
            better = cost < best_cost - 1e-6
            best, best_cost = np.where(better, yaw, best), np.where(better, cost, best_cost)
        self.approach[todo] = best
        return self.approach

    def act(self, batch: LiftBatch) -> np.ndarray:
        n = batch.num_envs
        waypoints, pitch, yaw, count = self.plan(batch)
        palm, rot = batch.palm()
        stage = np.minimum(self.stage, count - 1)
        goal = waypoints[np.arange(n), stage]
        actions = np.zeros((n, 6), np.int64)
        actions[:, :3] = discretize(goal, batch.target, batch.target_step)
        actions[:, 3] = discretize(pitch, batch.pitch, batch.wrist_step)
        actions[:, 4] = discretize(yaw, batch.yaw, batch.wrist_step)
        actual_pitch, _ = pitch_yaw(rot)
        arrived = np.all(np.abs(goal - batch.target) < batch.target_step, axis=1)
        # The target sits on a grid of one step, so compare the palm with the target, not the goal.
        tracking = np.linalg.norm(palm - batch.target, axis=1)
        still = np.linalg.norm(palm - self.last_palm, axis=1) < STILL
        self.last_palm = palm.copy()
        settled = arrived & still & (tracking < SETTLE) & (np.abs(actual_pitch - pitch) < PITCH_TOLERANCE)
        moving_on = settled | (arrived & (tracking < 2 * SETTLE) & (stage < count - 1))
        last = stage == count - 1
        activate = last & settled & (batch.phase == REACH)
        actions[activate] = 0
        actions[activate, 5] = 1
        self.stage = np.where(moving_on & ~last, self.stage + 1, self.stage)
        actions[batch.phase >= GRASP] = 0
        return actions


def run_lift_expert(
    config, episodes: int, seed: int = 0, num_envs: int = 50, task: str | None = None, progress=None
) -> list[dict]:
    """Run the reach expert (with the scripted grasp skill) on `episodes` scenes drawn with `seed`."""
    num_envs = max(1, min(num_envs, episodes))
    batch = LiftBatch(config, num_envs=num_envs)
    rng = np.random.default_rng(seed)
    expert = LiftExpert(num_envs)
    outcomes: list[dict] = []
    try:
        while len(outcomes) < episodes:
            for i in range(num_envs):
                batch.reset(i, batch.sample_scene(rng, task=task))
            expert.reset()
            over = np.zeros(num_envs, bool)
            success = np.zeros(num_envs, bool)
            while not over.all():
                result = batch.step(expert.act(batch))
                ended = (result.terminated | result.truncated) & ~over
                success[ended] = result.success[ended]
                over |= ended
            for i in range(num_envs):
                if len(outcomes) < episodes:
                    outcomes.append(
                        {
                            "task": batch.scenes[i].task,
                            "success": bool(success[i]),
                            "activated": bool(batch.activated[i]),
                            "correct": bool(batch.correct[i]),
                            "lifted": bool(batch.lifted[i]),
                            "held": batch.held[i].tolist(),
                            "steps": int(batch.step_count[i]),
                        }
                    )
            if progress is not None:
                progress(num_envs)
    finally:
        batch.close()
    return outcomes

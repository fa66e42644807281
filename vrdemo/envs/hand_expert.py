"""A scripted grasp expert for the hand stage (no learning).

It plays the role of the demonstrator: it picks a pre-shape from the object's
type and orientation, closes each finger until its bumper touches, then squeezes
a fixed amount further. It produces desired joint angles theta and turns them
into discrete actions with the same rule ingest applies to human hands.
"""

from __future__ import annotations

import numpy as np

from vrdemo.envs.actions import discretize
from vrdemo.envs.geometry import quat_to_mat

TRIPOD_SPREAD = np.pi / 3  # F1, F2 and F3 120 degrees apart
OPPOSED_SPREAD = np.pi / 2  # F1 and F2 face each other


class HandExpert:
    """Closed-loop scripted grasp for every slot of a HandBatch."""

    def __init__(self, squeeze: float = 0.35, distal_close: float = 0.6):
        self.squeeze = squeeze
        self.distal_close = distal_close
        self._contact_angle: np.ndarray | None = None

    def reset(self, batch, index: np.ndarray | None = None) -> None:
        n = batch.num_envs
        if self._contact_angle is None or len(self._contact_angle) != n:
            self._contact_angle = np.full((n, 3), np.nan)
        if index is None:
            self._contact_angle[:] = np.nan
        else:
            self._contact_angle[index] = np.nan

    def desired(self, batch, obs: np.ndarray) -> np.ndarray:
        """Desired joint angles theta (N, 8) in branch order."""
        if self._contact_angle is None:
            self.reset(batch)
        n = batch.num_envs
        theta = np.zeros((n, 8))
        spread, f3_open = self._preshape(batch)
        theta[:, 0] = theta[:, 1] = spread
        joints = batch.joint_angles()
        touching = obs[:, 0:3] > 0.5
        new = touching & np.isnan(self._contact_angle)
        self._contact_angle[new] = joints[:, 2:5][new]
        contact = ~np.isnan(self._contact_angle)
        # A finger that touches first waits for the others, so it does not push
        # the object off its support; all squeeze together once all touch.
        needed = contact | np.column_stack([np.zeros((n, 2), bool), f3_open])
        all_touch = needed.all(axis=1, keepdims=True)
        hold = self._contact_angle + np.where(all_touch, self.squeeze, 0.0)
        prox = np.where(contact, hold, batch.hi[2:5])
        prox[:, 2] = np.where(f3_open, np.minimum(prox[:, 2], 0.9), prox[:, 2])
        theta[:, 2:5] = prox
        theta[:, 5:8] = np.where(contact & all_touch, self.distal_close, 0.0)
        return np.clip(theta, batch.lo, batch.hi)

    def act(self, batch, obs: np.ndarray) -> np.ndarray:
        return discretize(self.desired(batch, obs), batch.targets, batch.step_size)

    def _preshape(self, batch) -> tuple[np.ndarray, np.ndarray]:
        """Spread per slot, and whether F3 stays back (two-finger pinch across a cylinder)."""
        n = batch.num_envs
        spread = np.full(n, TRIPOD_SPREAD)
        f3_open = np.zeros(n, bool)
        _, quat = batch.object_pose()
        rot = quat_to_mat(quat)
        for i in range(n):
            kind = batch.hm.kinds[batch.kind_index[i]].name
            if kind == "cube":
                spread[i] = 0.0
            elif kind == "cylinder":
                axis = batch.hm.palm_rot.T @ rot[i][:, 2]  # cylinder axis in the hand frame
                if abs(axis[2]) > 0.7:
                    spread[i] = TRIPOD_SPREAD  # standing along the palm normal
                elif abs(axis[1]) >= abs(axis[0]):
                    spread[i] = 0.0  # axis across the fingers: wrap all three round it
                else:
                    spread[i] = OPPOSED_SPREAD  # axis along F3: pinch with F1 and F2
                    f3_open[i] = True
        return spread, f3_open


def run_expert(config, episodes: int, seed: int = 0, num_envs: int = 50, progress=None) -> list[dict]:
    """Run the expert on `episodes` scenes drawn with `seed`; one outcome dict per episode."""
    from vrdemo.envs.hand_sim import HandBatch

    num_envs = max(1, min(num_envs, episodes))
    batch = HandBatch(config, num_envs=num_envs)
    rng = np.random.default_rng(seed)
    expert = HandExpert()
    outcomes: list[dict] = []
    try:
        while len(outcomes) < episodes:
            for i in range(num_envs):
                batch.reset(i, batch.sample_scene(rng))
            expert.reset(batch)
            obs = batch.observe()
            while True:
                result = batch.step(expert.act(batch, obs))
                obs = result.obs
                if result.terminated.all():
                    break
            for i in range(num_envs):
                if len(outcomes) < episodes:
                    outcomes.append({"kind": batch.scenes[i].kind, "success": bool(result.success[i])})
            if progress is not None:
                progress(num_envs)
    finally:
        batch.close()
    return outcomes

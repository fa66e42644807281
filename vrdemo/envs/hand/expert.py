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
from vrdemo.envs.hand.model import BARRETT_HAND
from vrdemo.envs.hand.sim import CONTACTS, JOINTS, OBJECT_QUAT, TYPES

TRIPOD_SPREAD = np.pi / 3  # F1, F2 and F3 120 degrees apart
OPPOSED_SPREAD = np.pi / 2  # F1 and F2 face each other


class HandExpert:
    """Closed-loop scripted grasp for a batch of slots, from the 38-value observation alone.

    Working from the observation (not the simulator's internals) lets the same
    expert serve the hand stage and, through the lift stage's skill slot, grasp
    in a scene it was never written for.
    """

    def __init__(self, lo: np.ndarray, hi: np.ndarray, squeeze: float = 0.35, distal_close: float = 0.6):
        self.lo, self.hi = np.asarray(lo, float), np.asarray(hi, float)
        self.squeeze = squeeze
        self.distal_close = distal_close
        self.contact_angle: np.ndarray = np.full(
            (0, 3), np.nan
        )  # (N, 3) proximal angle at each finger's first touch, NaN before

    @classmethod
    def for_batch(cls, batch) -> "HandExpert":
        expert = cls(batch.lo, batch.hi)
        expert.reset(batch.num_envs)
        return expert

    def reset(self, num_envs: int, index: np.ndarray | None = None) -> None:
        """Forget the contacts of slots `index` (all slots when None)."""
        if len(self.contact_angle) != num_envs:
            self.contact_angle = np.full((num_envs, 3), np.nan)
        if index is None:
            self.contact_angle[:] = np.nan
        else:
            self.contact_angle[index] = np.nan

    def desired(self, obs: np.ndarray, slots: np.ndarray | None = None) -> np.ndarray:
        """Desired joint angles theta (n, 8) in branch order for the slots' observations."""
        slots = np.arange(len(obs)) if slots is None else np.asarray(slots)
        n = len(obs)
        theta = np.zeros((n, BARRETT_HAND.num_joints))
        spread, f3_open = self.preshape(obs)
        theta[:, 0] = theta[:, 1] = spread
        joints = self.lo + (obs[:, JOINTS] + 1) / 2 * (self.hi - self.lo)
        touching = obs[:, CONTACTS] > 0.5
        contact_angle = self.contact_angle[slots]
        new = touching & np.isnan(contact_angle)
        contact_angle[new] = joints[:, 2:5][new]
        self.contact_angle[slots] = contact_angle
        contact = ~np.isnan(contact_angle)
        # A finger that touches first waits for the others, so it does not push
        # the object off its support; all squeeze together once all touch.
        needed = contact | np.column_stack([np.zeros((n, 2), bool), f3_open])
        all_touch = needed.all(axis=1, keepdims=True)
        hold = contact_angle + np.where(all_touch, self.squeeze, 0.0)
        prox = np.where(contact, hold, self.hi[2:5])
        prox[:, 2] = np.where(f3_open, np.minimum(prox[:, 2], 0.9), prox[:, 2])
        theta[:, 2:5] = prox
        theta[:, 5:8] = np.where(contact & all_touch, self.distal_close, 0.0)
        return np.clip(theta, self.lo, self.hi)

    def act(self, batch, obs: np.ndarray) -> np.ndarray:
        """Hand-stage actions for every slot of a HandBatch."""
        return discretize(self.desired(obs), batch.targets, batch.step_size)

    @staticmethod
    def preshape(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Spread per slot, and whether F3 stays back (two-finger pinch across a cylinder)."""
        n = len(obs)
        spread = np.full(n, TRIPOD_SPREAD)
        f3_open = np.zeros(n, bool)
        kind = np.argmax(obs[:, TYPES], axis=1)  # cube, cylinder, sphere
        spread[kind == 0] = 0.0
        axis = quat_to_mat(obs[:, OBJECT_QUAT].astype(float))[:, :, 2]  # object z in the hand frame
        cylinder = kind == 1
        standing = np.abs(axis[:, 2]) > 0.7
        across = np.abs(axis[:, 1]) >= np.abs(axis[:, 0])
        # Standing along the palm normal: tripod; axis across the fingers: wrap all
        # three round it; axis along F3: pinch with F1 and F2.
        spread[cylinder & ~standing & across] = 0.0
        pinch = cylinder & ~standing & ~across
        spread[pinch] = OPPOSED_SPREAD
        f3_open[pinch] = True
        return spread, f3_open


def run_expert(
    config, episodes: int, seed: int = 0, num_envs: int = 50, progress=None, expert_class=HandExpert
) -> list[dict]:
    """Run the expert (or a variant of it, `expert_class`) on `episodes` scenes drawn with `seed`; one outcome dict
    per episode, its scene included."""
    from vrdemo.envs.hand.sim import HandBatch

    num_envs = max(1, min(num_envs, episodes))
    batch = HandBatch(config, num_envs=num_envs)
    rng = np.random.default_rng(seed)
    expert = expert_class.for_batch(batch)
    outcomes: list[dict] = []
    try:
        while len(outcomes) < episodes:
            for i in range(num_envs):
                batch.reset(i, batch.sample_scene(rng))
            expert.reset(num_envs)
            obs = batch.observe()
            while True:
                result = batch.step(expert.act(batch, obs))
                obs = result.obs
                if result.terminated.all():
                    break
            for i in range(num_envs):
                if len(outcomes) < episodes:
                    scene = batch.scenes[i]
                    outcomes.append(
                        {"object": scene.kind, "success": bool(result.success[i]), "scene": scene.to_dict()}
                    )
            if progress is not None:
                progress(num_envs)
    finally:
        batch.close()
    return outcomes

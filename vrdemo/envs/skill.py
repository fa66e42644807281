"""The lift stage's skill slot: the hand-stage grasp, plugged into the arm's env.

A grasp skill is anything with

    act(obs, slots, first) -> actions

where `obs` is (k, 38) float32, the hand stage's observation built from the lift
scene (palm frame, hand.sim.OBS_NAMES), `slots` (k,) are the env slots these rows
belong to (so a recurrent skill keeps one memory per slot), `first` (k,) marks the
first step of a new grasp in that slot (reset the memory there), and `actions`
is (k, 8) int in {0 keep, 1 increase, 2 decrease}, the hand stage's branches. The
lift env applies them with the hand stage's eq. (1), from the hand's initial
targets, for n_grasp steps. That is the whole interface: a trained hand policy
(policies.skill) and the scripted expert below both fit it.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from vrdemo.envs.actions import apply_actions, discretize
from vrdemo.envs.hand.expert import HandExpert


class GraspSkill(Protocol):
    def act(self, obs: np.ndarray, slots: np.ndarray, first: np.ndarray) -> np.ndarray: ...


class ScriptedGraspSkill:
    """The hand stage's scripted expert as a skill: it sees only the 38 observations.

    It keeps its own copy of each slot's joint targets (starting from the hand's
    initial targets on `first`), exactly as the env integrates them, to turn its
    desired angles into discrete actions.
    """

    def __init__(self, joint_range: np.ndarray, initial_targets, step: float, num_slots: int):
        self.lo, self.hi = joint_range[:, 0], joint_range[:, 1]
        self.initial = np.clip(np.asarray(initial_targets, float), self.lo, self.hi)
        self.step = step
        self.expert = HandExpert(self.lo, self.hi)
        self.expert.reset(num_slots)
        self.targets: np.ndarray = np.tile(self.initial, (num_slots, 1))

    def act(self, obs: np.ndarray, slots: np.ndarray, first: np.ndarray) -> np.ndarray:
        slots = np.asarray(slots)
        starting = slots[np.asarray(first, bool)]
        if len(starting):
            self.expert.reset(len(self.targets), starting)
            self.targets[starting] = self.initial
        actions = discretize(self.expert.desired(obs, slots), self.targets[slots], self.step)
        self.targets[slots] = apply_actions(self.targets[slots], actions, self.step, self.lo, self.hi)
        return actions

    def get_state(self) -> dict:
        """Each slot's joint targets and the expert's contacts (a resumed run's grasps go on as they were)."""
        return {"targets": self.targets.copy(), "contact_angle": self.expert.contact_angle.copy()}

    def set_state(self, state: dict) -> None:
        self.targets = np.array(state["targets"], float)
        self.expert.contact_angle = np.array(state["contact_angle"], float)

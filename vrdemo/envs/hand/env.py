"""Gymnasium front ends of the hand stage: `ProximityGraspEnv` and its vector env."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from vrdemo.config import as_config
from vrdemo.envs.actions import action_space
from vrdemo.envs.force_test import DIRECTION_NAMES
from vrdemo.envs.hand.config import HandEnvConfig
from vrdemo.envs.hand.sim import (
    NUM_BRANCHES,
    OBS_NAMES,
    HandBatch,
    HandScene,
)
from vrdemo.envs.observation import observation_space
from vrdemo.envs.render import SingleSlotRendering
from vrdemo.envs.vector import BatchVectorEnv


def hand_outcome(sim: HandBatch, i: int) -> dict[str, Any]:
    """Slot i's episode facts (results are grouped by the object's kind; `awkward`: the paper's awkward pose)."""
    return {"object": sim.scenes[i].kind, "awkward": sim.awkward(i)}


class ProximityGraspEnv(SingleSlotRendering, gym.Env):
    """One BarrettHand grasp episode: n_grasp decisions, then the force test.

    reset(options={"scene": HandScene | dict}) replays an exact scene; otherwise
    the scene is drawn from the spawn distribution with the reset seed.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}
    sim: HandBatch
    obs_names = OBS_NAMES

    def __init__(
        self, config: HandEnvConfig | dict | None = None, render_mode: str | None = None, camera: str = "side"
    ):
        self.config = as_config(HandEnvConfig, config, "env config")
        self.sim = HandBatch(self.config, num_envs=1, nthread=1)
        self.observation_space = observation_space(OBS_NAMES)
        self.action_space = action_space([3] * NUM_BRANCHES)
        self._init_rendering(render_mode, camera, self.config.dt_fixed)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        scene = (options or {}).get("scene")
        if scene is None:
            scene = self.sim.sample_scene(self.np_random, seed=seed)
        elif isinstance(scene, dict):
            scene = HandScene.from_dict(scene)
        self.sim.reset(0, scene)
        return self.sim.observe()[0], {"scene": scene.to_dict()}

    def step(self, action):
        result = self.sim.step(np.asarray(action, dtype=np.int64).reshape(1, NUM_BRANCHES))
        info: dict[str, Any] = {"step": int(self.sim.step_count[0]), "targets": self.sim.targets[0].copy()}
        if result.terminated[0]:
            info["success"] = bool(result.success[0])
            info["force_test"] = dict(zip(DIRECTION_NAMES, map(bool, result.force_test[0])))
        return result.obs[0], float(result.reward[0]), bool(result.terminated[0]), False, info


class ProximityGraspVectorEnv(BatchVectorEnv):
    """N proximity-grasp scenes stepped together (envs.vector: SAME_STEP autoreset; infos["success"]
    and infos["force_test"] describe the finished slots)."""

    scene_class = HandScene

    def __init__(self, num_envs: int, config: HandEnvConfig | dict | None = None, nthread: int | None = None):
        self.config = as_config(HandEnvConfig, config, "env config")
        super().__init__(
            HandBatch(self.config, num_envs=num_envs, nthread=nthread),
            observation_space(OBS_NAMES),
            action_space([3] * NUM_BRANCHES),
        )

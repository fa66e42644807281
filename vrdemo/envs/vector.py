"""The gymnasium vector env of any stage's batched sim: N scenes stepped together by MuJoCo's
multithreaded rollout (`vrdemo/ProximityGrasp-v0`'s and `vrdemo/GraspAndLift-v0`'s vector envs).

Autoreset is SAME_STEP: a finished episode's slot is reset inside the same `step`; its last
observation is in infos["final_obs"] and its outcome in infos["success"], infos["force_test"]
(per direction) and what the stage adds, where infos["_final"] is True.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector.utils import batch_space


class BatchVectorEnv(gym.vector.VectorEnv):
    """A stage's vector env; the stage's subclass says how a slot's scene is drawn and what its
    infos add (`draw`, `final_infos`, `step_infos`, `reset_infos`)."""

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}
    scene_class: Any  # the stage's scene (from_dict)

    def __init__(self, sim, single_observation_space: gym.Space, single_action_space: gym.Space):
        self.sim = sim
        self.num_envs = sim.num_envs
        self.single_observation_space = single_observation_space
        self.single_action_space = single_action_space
        self.observation_space = batch_space(single_observation_space, self.num_envs)
        self.action_space = batch_space(single_action_space, self.num_envs)
        self._rngs: list[np.random.Generator] = [np.random.default_rng(i) for i in range(self.num_envs)]
        self._seeds: list[int | None] = [None] * self.num_envs

    # ---------------------------------------------------------------- the stage's part
    def draw(self, i: int, seed: int | None):
        """Slot i's next scene, drawn with its own generator (`seed`: the reset's, for the first)."""
        return self.sim.sample_scene(self._rngs[i], seed=seed)

    def begin(self, options: dict) -> None:
        """Keep what of reset's options the following draws use."""

    def final_infos(self) -> dict[str, np.ndarray]:
        """What the stage adds about the slots that just finished, read before they reset."""
        return {}

    def step_infos(self) -> dict[str, np.ndarray]:
        return {}

    def reset_infos(self) -> dict[str, np.ndarray]:
        return {}

    # ---------------------------------------------------------------- gymnasium
    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if seed is not None:
            seeds: list[int | None] = (
                list(seed) if isinstance(seed, (list, tuple)) else [seed + i for i in range(self.num_envs)]
            )
            self._rngs = [np.random.default_rng(s) for s in seeds]
            self._seeds = seeds
        self.begin(options or {})
        scenes = (options or {}).get("scenes")
        for i in range(self.num_envs):
            scene = scenes[i] if scenes is not None else self.draw(i, self._seeds[i])
            self.sim.reset(i, self.scene_class.from_dict(scene) if isinstance(scene, dict) else scene)
        return self.sim.observe(), self.reset_infos()

    def step(self, actions):
        result = self.sim.step(np.asarray(actions, dtype=np.int64))
        done = result.terminated | result.truncated
        infos: dict[str, Any] = {}
        obs = result.obs
        if done.any():
            infos["final_obs"] = obs.copy()
            infos["_final"] = done.copy()
            infos["success"] = result.success.copy()
            infos["force_test"] = result.force_test.copy()
            infos.update(self.final_infos())
            for i in np.flatnonzero(done):
                self.sim.reset(i, self.draw(i, None))
            obs = self.sim.observe()
        infos.update(self.step_infos())
        return obs, result.reward, result.terminated, result.truncated, infos

    def close_extras(self, **kwargs):
        self.sim.close()

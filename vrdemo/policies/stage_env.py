"""The batched simulators as the trainer sees them: N slots, auto-reset, seeded.

Both stages step all slots in one call (HandBatch / LiftBatch). `control` (N,)
says whether each slot's current observation is a decision the agent makes; in
the lift stage it is False while the grasp skill, the lift and the force test
run, and the trainer treats that stretch as one macro step. The whole state
(simulator arrays and the scene generators) can be saved and restored, so a
resumed run continues exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vrdemo.envs import stages


@dataclass
class StepOutcome:
    obs: np.ndarray  # (N, D) after the step (reset slots: the new episode's first observation)
    reward: np.ndarray  # (N,)
    done: np.ndarray  # (N,) the episode ended (terminated or truncated)
    terminated: np.ndarray  # (N,) ended by the task (no bootstrap); done & ~terminated is a time limit
    success: np.ndarray  # (N,) outcome where done
    control: np.ndarray  # (N,) the returned observation is an agent decision
    # (N, D) the observation the step ended in, before any reset (obs where not done)
    final_obs: np.ndarray | None = None


class StageEnv:
    """N slots of a stage's simulator with same-step auto-reset."""

    def __init__(
        self, stage: str, num_envs: int, seed: int, env_config=None, skill=None, nthread: int | None = None
    ):
        self.stage = stage
        self.spec = stages.get(stage)
        self.num_envs = num_envs
        self.sim = self.spec.make_sim(num_envs, env_config, nthread, skill)
        self.branches = self.spec.branches
        self.obs_dim = self.spec.obs_size
        self.rngs = [np.random.default_rng([seed, i]) for i in range(num_envs)]
        self.episode_index: np.ndarray = np.zeros(num_envs, np.int64)
        for i in range(num_envs):
            self.sim.reset(i, self.sim.sample_scene(self.rngs[i]))
        self.obs = self.sim.observe()

    def control(self) -> np.ndarray:
        if self.spec.control is None:
            return np.ones(self.num_envs, bool)
        return self.spec.control(self.sim)

    def step(self, actions: np.ndarray) -> StepOutcome:
        result = self.sim.step(actions)
        done = result.terminated | result.truncated
        terminated = result.terminated.copy()
        success = result.success.copy()
        reward = result.reward.astype(np.float32)
        obs = result.obs
        if done.any():
            for i in np.flatnonzero(done):
                self.sim.reset(i, self.sim.sample_scene(self.rngs[i]))
                self.episode_index[i] += 1
            obs = self.sim.observe()
        self.obs = obs
        return StepOutcome(obs, reward, done, terminated, success, self.control(), result.obs)

    # ------------------------------------------------------------- resume
    def get_state(self) -> dict:
        """The sim's own state (its get_state: arrays, scenes, skill), the scene generators and the episode counts."""
        return dict(
            self.sim.get_state(),
            rngs=[r.bit_generator.state for r in self.rngs],
            episode_index=self.episode_index.copy(),
        )

    def set_state(self, state: dict) -> None:
        self.sim.set_state(state)
        for r, s in zip(self.rngs, state["rngs"]):
            r.bit_generator.state = s
        self.episode_index = np.asarray(state["episode_index"]).copy()
        self.obs = self.sim.observe()

    def close(self) -> None:
        self.sim.close()

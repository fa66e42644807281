"""Gymnasium front ends of the lift stage: `GraspAndLiftEnv` and its vector env."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from vrdemo.config import as_config
from vrdemo.envs.actions import action_space
from vrdemo.envs.lift.config import TASKS, LiftEnvConfig
from vrdemo.envs.lift.sim import (
    LIFT_ACTION_NAMES,
    LIFT_BRANCHES,
    LIFT_OBS_NAMES,
    PHASE_NAMES,
    REACH,
    LiftBatch,
    LiftScene,
)
from vrdemo.envs.observation import observation_space
from vrdemo.envs.render import SingleSlotRendering
from vrdemo.envs.skill import GraspSkill
from vrdemo.envs.vector import BatchVectorEnv


def _scene_for(sim: LiftBatch, rng: np.random.Generator, seed: int | None, options: dict | None) -> LiftScene:
    options = options or {}
    scene = options.get("scene")
    if scene is None:
        task = options.get("task")
        if task is not None and task not in TASKS:
            raise ValueError(f"task must be one of {', '.join(TASKS)}, got {task!r}")
        return sim.sample_scene(rng, seed=seed, task=task)
    return LiftScene.from_dict(scene) if isinstance(scene, dict) else scene


def lift_outcome(sim: LiftBatch, i: int) -> dict[str, Any]:
    """Slot i's episode facts: its task, whether and where the skill was activated, the lift and the force test.

    The one place they are read from the simulator (evaluation, ingest's replay, live recording, the gym env)."""
    return {
        "task": TASKS[sim.task_index[i]],
        "activated": bool(sim.activated[i]),
        "correct_activation": bool(sim.correct[i]),
        "lifted": bool(sim.lifted[i]),
        "force_test": sim.held[i].tolist(),
    }


def lift_rates(outcomes: list[dict]) -> dict[str, float]:
    """The correct-activation rate and p_grasp = successes / correct activations (section IV)."""
    correct = [o for o in outcomes if o["correct_activation"]]
    return {
        "correct_activation": len(correct) / max(len(outcomes), 1),
        "p_grasp": float(np.mean([o["success"] for o in correct])) if correct else 0.0,
    }


def agent_control(sim: LiftBatch) -> np.ndarray:
    """(N,) whose observation is an agent decision: the reach; the skill, the lift and the force test are not."""
    return sim.phase == REACH


def outcome_info(sim: LiftBatch, i: int, success: bool) -> dict[str, Any]:
    """What evaluation needs of a finished episode (overall, per-task and p_grasp rates)."""
    return {
        "success": bool(success),
        **lift_outcome(sim, i),
        "activation_zone": [z for z, inside in zip(TASKS, sim.activation_zones[i]) if inside],
        "steps": int(sim.step_count[i]),
    }


class GraspAndLiftEnv(SingleSlotRendering, gym.Env):
    """One WAM + BarrettHand episode: reach, activate the grasp skill, lift, force test.

    reset(options={"task": "top" | "side"}) fixes the task; options={"scene": ...}
    replays an exact scene. `skill` is the grasp skill in the skill slot (skill.py);
    the scripted hand expert when None. info["agent_control"] says whether the
    next action will be used: it is False while the skill, the lift and the
    force test run, when actions are ignored.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}
    sim: LiftBatch
    obs_names = LIFT_OBS_NAMES
    action_names = LIFT_ACTION_NAMES

    def __init__(
        self,
        config: LiftEnvConfig | dict | None = None,
        render_mode: str | None = None,
        camera: str = "overview",
        skill: GraspSkill | None = None,
    ):
        self.config = as_config(LiftEnvConfig, config, "env config")
        self.sim = LiftBatch(self.config, num_envs=1, nthread=1, skill=skill)
        self.observation_space = observation_space(LIFT_OBS_NAMES)
        self.action_space = action_space(LIFT_BRANCHES)
        self._init_rendering(render_mode, camera, self.config.dt_fixed)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        scene = _scene_for(self.sim, self.np_random, seed, options)
        self.sim.reset(0, scene)
        return self.sim.observe()[0], {"scene": scene.to_dict(), "agent_control": True}

    def step(self, action):
        result = self.sim.step(np.asarray(action, dtype=np.int64).reshape(1, len(LIFT_BRANCHES)))
        info: dict[str, Any] = {
            "phase": PHASE_NAMES[self.sim.phase[0]],
            "agent_control": bool(self.sim.phase[0] == REACH),
            "ik_target": self.sim.target[0].copy(),
        }
        terminated, truncated = bool(result.terminated[0]), bool(result.truncated[0])
        if terminated or truncated:
            info.update(outcome_info(self.sim, 0, result.success[0]))
        return result.obs[0], float(result.reward[0]), terminated, truncated, info


class GraspAndLiftVectorEnv(BatchVectorEnv):
    """N lift scenes stepped together (envs.vector: SAME_STEP autoreset). reset(options={"task": ...})
    fixes the task of every draw; the finished slots' infos add the task index, activated,
    correct_activation and lifted. infos["agent_control"] (N,) is False where the slot's next action
    will be ignored (skill, lift or test running); a trainer treats that stretch as one macro step.
    """

    scene_class = LiftScene

    def __init__(
        self,
        num_envs: int,
        config: LiftEnvConfig | dict | None = None,
        nthread: int | None = None,
        skill: GraspSkill | None = None,
    ):
        self.config = as_config(LiftEnvConfig, config, "env config")
        self._options: dict = {}
        super().__init__(
            LiftBatch(self.config, num_envs=num_envs, nthread=nthread, skill=skill),
            observation_space(LIFT_OBS_NAMES),
            action_space(LIFT_BRANCHES),
        )

    def begin(self, options: dict) -> None:
        self._options = {k: v for k, v in options.items() if k == "task"}

    def draw(self, i: int, seed: int | None) -> LiftScene:
        return _scene_for(self.sim, self._rngs[i], seed, self._options)

    def final_infos(self) -> dict[str, np.ndarray]:
        return {
            "task": self.sim.task_index.copy(),
            "activated": self.sim.activated.copy(),
            "correct_activation": self.sim.correct.copy(),
            "lifted": self.sim.lifted.copy(),
        }

    def step_infos(self) -> dict[str, np.ndarray]:
        return {"agent_control": agent_control(self.sim)}

    def reset_infos(self) -> dict[str, np.ndarray]:
        return {"agent_control": np.ones(self.num_envs, bool)}

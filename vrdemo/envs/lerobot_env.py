"""A stage's env as LeRobot's policies see it: named float features and a continuous action.

LeRobot's `lerobot-eval` steps a gymnasium vector env whose observations are a dict
(`agent_pos`, `environment_state`; its `preprocess_observation` renames them to
`observation.state` and `observation.environment_state`) and whose actions are the
float vector a policy regresses (`action`). vrdemo's envs observe one vector and apply
discrete commands. `LeRobotStageEnv` is the bridge, for any registered stage:

- observation: the stage's observation split by name (`StageSpec.state_names`: the
  robot's own senses; `StageSpec.environment_names`: the object and the task);
- action: the operator's continuous command (`StageSpec.continuous_names`: the hand's
  8 joint targets theta, the lift's controller position, thumbstick and grasp button),
  turned into the env's discrete commands each decision by `stage_commands.continuous_to_discrete`,
  the one rule ingest and `vrdemo record` apply to a person's commands;
- `info["is_success"]` on every step (True only on the last step of a successful
  episode), `task` and `task_description` (LeRobot's language task), and
  `_max_episode_steps` (the stage's longest episode), as `lerobot-eval` reads them.

The policy-side checks (`feature_problems`) name what a LeRobot policy must take and
give for this env, so a policy trained on another stage or another layout is refused
before it runs.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from vrdemo.envs import stages
from vrdemo.envs.render import SingleSlotRendering
from vrdemo.envs.stage_commands import continuous_to_discrete, sim_targets

# The gym observation keys LeRobot's preprocess_observation maps to its feature names.
STATE_KEY, ENVIRONMENT_KEY = "agent_pos", "environment_state"
OBS_STATE, OBS_ENVIRONMENT, ACTION = "observation.state", "observation.environment_state", "action"
FEATURE_KEYS = {STATE_KEY: OBS_STATE, ENVIRONMENT_KEY: OBS_ENVIRONMENT, ACTION: ACTION}


def command_actions(stage: str, sim, commands: np.ndarray) -> np.ndarray:
    """The stage's (N, B) discrete actions for (N, C) continuous commands, against `sim`'s current targets."""
    targets, step = sim_targets(stage, sim)
    return continuous_to_discrete(stage, np.asarray(commands, dtype=np.float64), targets, step)


def lerobot_features(stage: str) -> dict[str, tuple[str, tuple[int, ...]]]:
    """LeRobot's feature name -> (FeatureType name, shape) of what the stage's env gives and takes."""
    spec = stages.get(stage)
    return {
        OBS_STATE: ("STATE", (len(spec.state_names),)),
        OBS_ENVIRONMENT: ("ENV", (len(spec.environment_names),)),
        ACTION: ("ACTION", (len(spec.continuous_names),)),
    }


def feature_problems(
    stage: str,
    inputs: dict[str, tuple[str, tuple[int, ...]]],
    outputs: dict[str, tuple[str, tuple[int, ...]]],
) -> list[str]:
    """What stops a policy with these input and output features from running in the stage's env.

    Every input must be one the env gives, of the same type and shape; the outputs must hold
    the stage's `action` (others, such as a dataset's `action.discrete` that LeRobot also
    counts as an action, are not sent to the env). Empty: the policy fits."""
    features = lerobot_features(stage)
    problems = []
    for name, (kind, shape) in sorted(inputs.items()):
        if name not in features or name == ACTION:
            given = ", ".join(f"{n} {features[n][1]}" for n in (OBS_STATE, OBS_ENVIRONMENT))
            problems.append(
                f"it takes {name} {tuple(shape)}, which the {stage} env does not give (it gives {given})"
            )
        elif (kind, tuple(shape)) != features[name]:
            want_kind, want_shape = features[name]
            problems.append(
                f"it takes {name} as {kind} {tuple(shape)}; the {stage} env gives {want_kind} {want_shape}"
            )
    if not inputs:
        problems.append("it takes no inputs")
    want_kind, want_shape = features[ACTION]
    got = outputs.get(ACTION)
    if got is None:
        problems.append(f"it gives no {ACTION}; the {stage} env takes {ACTION} {want_shape}")
    elif tuple(got[1]) != want_shape:
        problems.append(
            f"it gives {ACTION} {tuple(got[1])}; the {stage} env takes {want_shape} "
            f"({', '.join(stages.get(stage).continuous_names)})"
        )
    return problems


def split_observation(stage: str, obs: np.ndarray) -> dict[str, np.ndarray]:
    """(..., O) observations -> LeRobot's {agent_pos, environment_state} float32 arrays (..., S), (..., E)."""
    spec = stages.get(stage)
    obs = np.asarray(obs, dtype=np.float32)
    return {STATE_KEY: obs[..., spec.state_index], ENVIRONMENT_KEY: obs[..., spec.environment_index]}


def _vector_space(size: int) -> gym.spaces.Box:
    return gym.spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float32)


class LeRobotStageEnv(SingleSlotRendering, gym.Env):
    """One episode of a stage, with LeRobot's observation dict and continuous action.

    `config` is the stage's env config (`StageSpec.sim_config`), `skill` the grasp skill of
    a stage that has a skill slot. `render()` gives `render_size` (width, height) images
    from `camera` (with shadows unless `render_shadows` is False) when `render_mode` is
    "rgb_array". `reset(seed=s)` draws the scene with PCG64 from `s`, as the stage's own
    gymnasium env does; `reset(options={"scene": ...})` replays one.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}
    sim: Any  # the stage's batched simulator (StageSpec.sim) of one slot

    def __init__(
        self,
        stage: str,
        config=None,
        skill=None,
        render_mode: str | None = None,
        camera: str = "side",
        render_size: tuple[int, int] = (480, 360),
        render_shadows: bool = True,
    ):
        self.stage_spec = stages.get(stage)
        self.stage = stage
        self.sim = self.stage_spec.make_sim(1, config, nthread=1, skill=skill)
        self.config = self.sim.config
        self.observation_space = gym.spaces.Dict(
            {
                STATE_KEY: _vector_space(len(self.stage_spec.state_names)),
                ENVIRONMENT_KEY: _vector_space(len(self.stage_spec.environment_names)),
            }
        )
        self.action_space = _vector_space(len(self.stage_spec.continuous_names))
        self.action_names = self.stage_spec.continuous_names
        self._max_episode_steps = self.config.max_decisions
        self._init_rendering(render_mode, camera, self.config.dt_fixed, render_size, render_shadows)

    @property
    def task(self) -> str:
        """The episode's group fact (the hand's object kind, the lift's task)."""
        return str(self.stage_spec.outcome(self.sim, 0)[self.stage_spec.group_key])

    @property
    def task_description(self) -> str:
        """LeRobot's language task of the episode (the dataset's task string)."""
        return self.stage_spec.task_template.format(**self.stage_spec.outcome(self.sim, 0))

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        scene = (options or {}).get("scene")
        if scene is None:
            scene = self.sim.sample_scene(self.np_random, seed=seed)
        elif isinstance(scene, dict):
            scene_type: Any = self.stage_spec.scene  # a SceneRecord subclass
            scene = scene_type.from_dict(scene)
        self.sim.reset(0, scene)
        return split_observation(self.stage, self.sim.observe()[0]), {
            "scene": scene.to_dict(),
            "is_success": False,
        }

    def step(self, action):
        commands = np.asarray(action, dtype=np.float64).reshape(1, len(self.action_names))
        result = self.sim.step(command_actions(self.stage, self.sim, commands))
        terminated = bool(result.terminated[0])
        truncated = bool(result.truncated[0])
        info: dict[str, Any] = {"is_success": bool((terminated or truncated) and result.success[0])}
        if terminated or truncated:
            info[self.stage_spec.group_key] = self.task
        return (
            split_observation(self.stage, result.obs[0]),
            float(result.reward[0]),
            terminated,
            truncated,
            info,
        )

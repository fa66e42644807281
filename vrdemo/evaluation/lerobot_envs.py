"""vrdemo's stages as LeRobot env configs (`lerobot-eval --env.type=vrdemo_hand` / `vrdemo_lift`).

The classes are LeRobot `EnvConfig`s as its own envs are (pusht, aloha): `features`
and `features_map` name what the env gives and takes, `create_envs` builds the vector
env `lerobot-eval` steps. They are registered with `EnvConfig.register_subclass` by the
`lerobot_env_vrdemo` plugin (plugins/lerobot_env_vrdemo), which LeRobot imports at
start-up as it does every installed `lerobot_env_*` distribution; importing this
module registers nothing.

Each sub-env is a `LeRobotStageEnv` (envs/lerobot_env.py). The lift runs the hand skill
`--env.skill` names (a hand policy version folder or its hand.pt, loaded as `vrdemo eval`
loads it), or the scripted grasp when none is given. When `lerobot-eval` names a local
policy folder (`--policy.path`), its features are checked against the env's before any
env is built: a policy of another stage or another dataset layout is refused with a
one-line message and exit code 2.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from typing import Any, ClassVar

import gymnasium as gym
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig

from vrdemo.config import ConfigError
from vrdemo.envs import stages
from vrdemo.envs.lerobot_env import FEATURE_KEYS, LeRobotStageEnv, lerobot_features


def refuse(message: str) -> None:
    """End `lerobot-eval` with vrdemo's one-line error and exit code 2 (LeRobot's CLI has no error path of its own)."""
    print(f"error: {message}", file=sys.stderr)
    raise SystemExit(2)


def _env_features(stage: str) -> dict[str, PolicyFeature]:
    features = lerobot_features(stage)
    return {
        gym_key: PolicyFeature(type=FeatureType[features[name][0]], shape=features[name][1])
        for gym_key, name in FEATURE_KEYS.items()
    }


@dataclass
class VrdemoEnvConfig(EnvConfig):
    """What both stages' configs share; `stage` names the registry record."""

    stage: ClassVar[str]
    fps: int = 50  # 1 / dt_fixed at the stages' defaults
    render_mode: str = "rgb_array"
    camera: str = "side"  # the MuJoCo camera lerobot-eval's videos are rendered from
    video_width: int = 480  # lerobot-eval renders its first 10 episodes to MP4 at this size
    video_height: int = 360
    video_shadows: bool = True  # without, a frame renders ~5x faster on a CPU
    friction: float | None = None  # the object's friction (the paper's novel-object test: 0.6)
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=lambda: dict(FEATURE_KEYS))

    def __post_init__(self) -> None:
        if not self.features:
            self.features = _env_features(self.stage)

    @property
    def gym_kwargs(self) -> dict:
        """LeRobotStageEnv's keywords besides the stage, its env config and skill."""
        return {
            "render_mode": self.render_mode,
            "camera": self.camera,
            "render_size": (self.video_width, self.video_height),
            "render_shadows": self.video_shadows,
        }

    def sim_config(self):
        """The stage's env config with this config's choices."""
        config = stages.get(self.stage).sim_config()
        self.configure(config)
        if self.friction is not None:
            config.friction = self.friction
        config.validate()
        return config

    def configure(self, config) -> None:
        """Set the stage's own choices on its env config."""

    def make_skill(self, index: int):
        """The grasp skill of sub-env `index` (stages with a skill slot)."""
        return None

    def check_policy(self) -> None:
        """The policy lerobot-eval was given (`--policy.path`, a local folder), against this env's features."""
        from pathlib import Path

        from lerobot.configs import parser

        from vrdemo.evaluation.lerobot_policy import check_fits

        path = parser.get_path_arg("policy")
        if path and Path(path).is_dir():
            check_fits(path, self.stage)

    def create_envs(
        self, n_envs: int, use_async_envs: bool = False
    ) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        try:
            self.check_policy()
            config = self.sim_config()
            skills = [self.make_skill(i) for i in range(n_envs)]
        except ConfigError as exc:
            refuse(str(exc))

        def factory(index: int):
            return lambda: LeRobotStageEnv(self.stage, config, skills[index], **self.gym_kwargs)

        env_cls = gym.vector.AsyncVectorEnv if use_async_envs and n_envs > 1 else gym.vector.SyncVectorEnv
        extra: dict[str, Any] = {"context": "forkserver"} if env_cls is gym.vector.AsyncVectorEnv else {}
        vec = env_cls(
            [factory(i) for i in range(n_envs)], autoreset_mode=gym.vector.AutoresetMode.SAME_STEP, **extra
        )
        return {self.type: {0: vec}}


@dataclass
class VrdemoHandEnv(VrdemoEnvConfig):
    """The proximity grasp (vrdemo/ProximityGrasp-v0): 80 decisions, then the force test."""

    stage: ClassVar[str] = stages.HAND.name
    task: str | None = "ProximityGrasp-v0"
    objects: list[str] | None = None  # object kinds or .xml files (default: cube, cylinder, sphere)

    def configure(self, config) -> None:
        if self.objects:
            config.objects = list(self.objects)


@dataclass
class VrdemoLiftEnv(VrdemoEnvConfig):
    """Grasp and lift (vrdemo/GraspAndLift-v0) with a hand skill in its slot."""

    stage: ClassVar[str] = stages.LIFT.name
    task: str | None = "GraspAndLift-v0"
    camera: str = "overview"
    tasks: list[str] | None = None  # top, side (default: both, drawn per episode)
    skill: str | None = None  # a hand policy version folder or its hand.pt; none: the scripted grasp

    def configure(self, config) -> None:
        if self.tasks:
            config.tasks = list(self.tasks)

    def make_skill(self, index: int):
        if self.skill is None:
            return None
        from vrdemo.policies.checkpoint import policy_file
        from vrdemo.policies.skill import PolicySkill

        return PolicySkill(policy_file(self.skill, stages.HAND.name), 1, seed=index)

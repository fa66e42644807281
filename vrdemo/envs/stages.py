"""The stage registry: one record per stage, looked up by name everywhere.

Every part of vrdemo that behaves differently per stage (the trainer's env,
evaluation's grouping and rates, the dataset writer's feature names, the
default training config...) reads it from the stage's `StageSpec` here instead
of comparing the stage's name. Adding a stage is one `register(StageSpec(...))`
beside the stage's own sim and scene (tests/test_registry.py adds a toy one).
After MuJoCo Playground's env registry (a dict of envs and `load(name, config)`)
and LeRobot's `EnvConfig.register_subclass`.

Layers above that need a per-stage piece of their own (ingest's replay
runners, the dataset report's plots) keep a dict keyed by the registry's names
(`HAND.name`, `LIFT.name`), not by string literals.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from vrdemo.config import ConfigError
from vrdemo.envs.commands import HAND_COMMANDS, LIFT_COMMANDS, CommandRule
from vrdemo.envs.hand.config import HandEnvConfig, SpawnConfig
from vrdemo.envs.hand.env import hand_outcome
from vrdemo.envs.hand.expert import run_expert
from vrdemo.envs.hand.model import BARRETT_HAND, HAND_JOINTS
from vrdemo.envs.hand.pictures import hand_pictures
from vrdemo.envs.hand.sim import NUM_BRANCHES, OBS_NAMES, HandBatch, HandScene
from vrdemo.envs.lift.config import LiftEnvConfig, LiftSpawnConfig
from vrdemo.envs.lift.env import agent_control, lift_outcome, lift_rates
from vrdemo.envs.lift.expert import run_lift_expert
from vrdemo.envs.lift.pictures import lift_pictures
from vrdemo.envs.lift.sim import LIFT_ACTION_NAMES, LIFT_BRANCHES, LIFT_OBS_NAMES, LiftBatch, LiftScene
from vrdemo.paths import PROJECT_ROOT

# Observation names of the object: its box, pose, motion and kind.
OBJECT_PREFIXES = ("bbox.", "object.", "type.")


def no_rates(outcomes: list[dict]) -> dict[str, float]:
    """A stage whose episodes have nothing to report but success."""
    return {}


@dataclass(frozen=True)
class StageSpec:
    """What vrdemo knows of a stage; the sim and scene classes do the work.

    The sim is a batched simulator: `sim(config, num_envs=, nthread=)` (plus
    `skill=` when `skill_stage` is set), `sample_scene(rng)`, `reset(i, scene)`,
    `observe()` -> (N, obs_size), `step(actions)` -> a result with `obs`,
    `reward`, `terminated`, `truncated`, `success` (the built-in stages' is
    `envs.batch.StepResult`, with the force test's per-direction verdict),
    `scenes` (one scene per slot, with `to_dict`), `close()`. The scene class
    has `from_dict`.
    """

    name: str
    sim: type
    scene: type
    sim_config: type  # the env config dataclass (its defaults are the stage's)
    scene_config: type  # the per-episode randomisation dataclass inside it
    obs_names: tuple[str, ...]
    action_names: tuple[str, ...]
    branches: tuple[int, ...]  # choices per action branch
    group_key: str  # the episode fact results are grouped by ("object", "task")
    outcome: Callable[[Any, int], dict]  # (sim, slot) -> the slot's episode facts, group_key among them
    # outcomes -> the stage's extra rates (lift: p_grasp...)
    rates: Callable[[list[dict]], dict[str, float]] = no_rates
    # sim -> (N,) whose observation is an agent decision; None: all, always
    control: Callable[[Any], np.ndarray] | None = None
    # every episode is the same number of decisions (the time limit is part of the task)
    fixed_length: bool = False
    skill_stage: str | None = None  # the stage whose policy this stage runs as its grasp skill
    operator_input: str = ""  # what the person drives in a recorded log ("hand_tracking", "controller")
    continuous_names: tuple[
        str, ...
    ] = ()  # the operator's continuous command per frame (the dataset's `action`)
    # The observation's values the robot does not sense itself (the object, the task): LeRobot's
    # `observation.environment_state`; the rest, in observation order, is `observation.state`.
    environment_names: tuple[str, ...] = ()
    task_template: str = "{task}"  # LeRobot's task string, formatted with an episode's outcome facts
    robot_type: str = ""  # LeRobot's robot_type
    # how the operator's continuous command becomes the env's discrete commands (a LeRobot policy's action)
    commands: CommandRule | None = None
    # (env config, episodes, seed) -> the scripted expert's outcomes, group_key and success among them
    expert: Callable[[Any, int, int], list[dict]] | None = None
    # (folder, seed) -> the PNGs `vrdemo render --stage NAME` writes there
    pictures: Callable[[Path, int], list[Path]] | None = None
    train_config_path: Path | None = None  # the default training config, when not policies/<name>.yaml
    description: str = ""

    def __post_init__(self) -> None:
        if len(self.action_names) != len(self.branches):
            raise ValueError(
                f"stage {self.name}: {len(self.action_names)} action names for {len(self.branches)} branches"
            )
        unknown = sorted(set(self.environment_names) - set(self.obs_names))
        if unknown:
            raise ValueError(f"stage {self.name}: environment names not in the observation: {unknown}")

    @property
    def train_config(self) -> Path:
        """The stage's default training config (`vrdemo train --stage NAME` without --config)."""
        return self.train_config_path or PROJECT_ROOT / "policies" / f"{self.name}.yaml"

    @property
    def obs_size(self) -> int:
        return len(self.obs_names)

    @property
    def state_names(self) -> tuple[str, ...]:
        """The robot's own senses (LeRobot's `observation.state`), in observation order."""
        environment = set(self.environment_names)
        return tuple(n for n in self.obs_names if n not in environment)

    @property
    def state_index(self) -> np.ndarray:
        """Where `state_names` sit in the observation vector."""
        return np.array([self.obs_names.index(n) for n in self.state_names], dtype=np.int64)

    @property
    def environment_index(self) -> np.ndarray:
        """Where `environment_names` sit in the observation vector."""
        return np.array([self.obs_names.index(n) for n in self.environment_names], dtype=np.int64)

    @property
    def uses_skill(self) -> bool:
        """Episodes hand over to a grasp skill (another stage's policy) part-way."""
        return self.skill_stage is not None

    def make_sim(self, num_envs: int, config=None, nthread: int | None = None, skill=None):
        """The stage's batched simulator with `config` (default: the config class's defaults)."""
        extra = {"skill": skill} if self.uses_skill else {}
        return self.sim(config or self.sim_config(), num_envs=num_envs, nthread=nthread, **extra)


_REGISTRY: dict[str, StageSpec] = {}


def register(spec: StageSpec) -> StageSpec:
    """Add a stage; a name is registered once."""
    if spec.name in _REGISTRY:
        raise ValueError(f"stage {spec.name!r} is already registered")
    _REGISTRY[spec.name] = spec
    return spec


def unregister(name: str) -> None:
    """Remove a stage (tests that register a toy one)."""
    _REGISTRY.pop(name, None)


def names() -> tuple[str, ...]:
    return tuple(_REGISTRY)


def get(name: str | None) -> StageSpec:
    try:
        return _REGISTRY[name]  # type: ignore[index]
    except KeyError:
        raise ConfigError(f"unknown stage {name!r}; known stages: {', '.join(_REGISTRY)}") from None


def load(name: str, num_envs: int, config=None, nthread: int | None = None, skill=None):
    """The named stage's batched simulator (Playground's `registry.load`)."""
    return get(name).make_sim(num_envs, config, nthread, skill)


HAND = register(
    StageSpec(
        name="hand",
        sim=HandBatch,
        scene=HandScene,
        sim_config=HandEnvConfig,
        scene_config=SpawnConfig,
        obs_names=tuple(OBS_NAMES),
        action_names=HAND_JOINTS,
        branches=(3,) * NUM_BRANCHES,
        group_key="object",
        outcome=hand_outcome,
        fixed_length=True,
        operator_input="hand_tracking",
        continuous_names=tuple(f"theta.{n}" for n in HAND_JOINTS),
        environment_names=tuple(n for n in OBS_NAMES if n.startswith(OBJECT_PREFIXES)),
        task_template="grasp the {object}",
        robot_type=BARRETT_HAND.name,
        commands=HAND_COMMANDS,
        expert=run_expert,
        pictures=hand_pictures,
        description="proximity grasp: the BarrettHand closes on an object in front of its palm, then a force test",
    )
)

LIFT = register(
    StageSpec(
        name="lift",
        sim=LiftBatch,
        scene=LiftScene,
        sim_config=LiftEnvConfig,
        scene_config=LiftSpawnConfig,
        obs_names=tuple(LIFT_OBS_NAMES),
        action_names=LIFT_ACTION_NAMES,
        branches=LIFT_BRANCHES,
        group_key="task",
        outcome=lift_outcome,
        rates=lift_rates,
        control=agent_control,
        skill_stage=HAND.name,
        operator_input="controller",
        continuous_names=(
            "controller.x",
            "controller.y",
            "controller.z",
            "thumbstick.x",
            "thumbstick.y",
            "grasp_button",
        ),
        environment_names=tuple(n for n in LIFT_OBS_NAMES if n.startswith(OBJECT_PREFIXES + ("task.",))),
        task_template="{task} grasp and lift the cylinder",
        robot_type="barrett_wam_hand",
        commands=LIFT_COMMANDS,
        expert=run_lift_expert,
        pictures=lift_pictures,
        description="grasp and lift: the WAM reaches, activates the hand skill in a task's zone, lifts, force test",
    )
)

"""A LeRobot policy (a `pretrained_model` folder from `lerobot-train`) under the paper's protocol.

The folder is read with LeRobot's own loaders, never by unpickling: `config.json` (the
policy's type and features), `model.safetensors` (the weights), and the processor
pipelines `policy_preprocessor.json` / `policy_postprocessor.json` with their
safetensors states (normalisation statistics). Before anything is built,

- the features in `config.json` must fit the stage's env (`lerobot_env.feature_problems`:
  `observation.state` / `observation.environment_state` in, the stage's `action` out), and
  where its training dataset is at hand (`train_config.json`'s dataset root), the names of
  those features must be the stage's, so a policy of another stage or of another dataset
  layout is refused with what differs;
- every processor step must be one LeRobot registered by name: a step given as a
  `"class": "module.Name"` would make loading import and call whatever it names.

`evaluate_lerobot` runs the policy in the same batched env and scenes as vrdemo's own
policies (`StageEnv`, slot i's k-th episode from the generator [seed, i]). LeRobot's
policies keep one memory for the whole batch (ACT's action chunk, Diffusion Policy's
observation queue), so the slots run in rounds: every slot plays one episode, a slot that
finished early waits (its next episode restarted when the round ends), then the policy is
reset for the next round, as `lerobot-eval` runs its batches.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vrdemo import jsonsafe
from vrdemo.config import ConfigError
from vrdemo.envs import stages
from vrdemo.envs.lerobot_env import (
    ACTION,
    OBS_ENVIRONMENT,
    OBS_STATE,
    command_actions,
    feature_problems,
    split_observation,
)

CONFIG_FILE, WEIGHTS_FILE, TRAIN_CONFIG_FILE = "config.json", "model.safetensors", "train_config.json"
PROCESSOR_FILES = ("policy_preprocessor.json", "policy_postprocessor.json")


def is_lerobot_policy(path: str | Path) -> bool:
    """A folder as LeRobot saves a pretrained policy (with a `config.json`; vrdemo's hold a .pt file)."""
    path = Path(path)
    return path.is_dir() and (path / CONFIG_FILE).is_file()


def _read_json(path: Path):
    try:
        return jsonsafe.loads(path.read_bytes())
    except jsonsafe.JSONInputError as exc:
        raise ConfigError(f"{path}: not valid JSON: {exc}") from None


def _features(config: dict, key: str, path: Path) -> dict[str, tuple[str, tuple[int, ...]]]:
    raw = config.get(key, {})
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: {key} must be an object of features")
    out = {}
    for name, ft in raw.items():
        if (
            not isinstance(ft, dict)
            or not isinstance(ft.get("type"), str)
            or not isinstance(ft.get("shape"), list)
            or not all(jsonsafe.integer(n) for n in ft["shape"])
        ):
            raise ConfigError(f"{path}: {key}.{name} must have a type and a shape (a list of integers)")
        out[name] = (ft["type"], tuple(int(n) for n in ft["shape"]))
    return out


def policy_features(
    path: str | Path,
) -> tuple[str, dict[str, tuple[str, tuple[int, ...]]], dict[str, tuple[str, tuple[int, ...]]]]:
    """A pretrained_model folder's policy type, input features and output features (from config.json)."""
    file = Path(path) / CONFIG_FILE
    if not file.is_file():
        raise ConfigError(f"{path}: no {CONFIG_FILE}; not a LeRobot pretrained_model folder")
    config = _read_json(file)
    if not isinstance(config, dict) or not isinstance(config.get("type"), str):
        raise ConfigError(f"{file}: not a LeRobot policy config (no policy type)")
    return (
        config["type"],
        _features(config, "input_features", file),
        _features(config, "output_features", file),
    )


def dataset_name_problems(path: str | Path, stage: str, used: set[str]) -> list[str]:
    """Where the policy's training dataset is at hand (lerobot-train's `train_config.json` names its
    root), the names of the features the policy uses, against the stage's."""
    train_config = Path(path) / TRAIN_CONFIG_FILE
    if not train_config.is_file():
        return []
    config = _read_json(train_config)
    dataset = config.get("dataset") if isinstance(config, dict) else None
    root = dataset.get("root") if isinstance(dataset, dict) else None
    info = Path(root) / "meta" / "info.json" if isinstance(root, str) else None
    if info is None or not info.is_file():
        return []
    meta = _read_json(info)
    features = meta.get("features") if isinstance(meta, dict) else None
    if not isinstance(features, dict):
        raise ConfigError(f"{info}: not a LeRobot dataset's info (no features)")
    spec = stages.get(stage)
    wanted = {
        OBS_STATE: spec.state_names,
        OBS_ENVIRONMENT: spec.environment_names,
        ACTION: spec.continuous_names,
    }
    problems = []
    for name in sorted(used & set(wanted)):
        names = features.get(name, {}).get("names") if isinstance(features.get(name), dict) else None
        if isinstance(names, list) and tuple(names) != wanted[name]:
            differ = [f"{a} for {b}" for a, b in zip(names, wanted[name]) if a != b][:3]
            problems.append(
                f"its dataset {root} names {name} otherwise than the {stage} env ({', '.join(differ) or 'another count'})"
            )
    return problems


def check_fits(path: str | Path, stage: str) -> str:
    """The policy's type, if its features fit the stage's env; else a ConfigError saying what differs."""
    kind, inputs, outputs = policy_features(path)
    problems = feature_problems(stage, inputs, outputs)
    if not problems:
        problems = dataset_name_problems(path, stage, set(inputs) | set(outputs))
    if problems:
        raise ConfigError(
            f"{path}: this LeRobot {kind} policy does not fit the {stage} env: {'; '.join(problems)}"
        )
    return kind


def check_processors(path: str | Path) -> None:
    """Refuse processor pipelines that would import a class by name instead of a registered step."""
    from lerobot.processor import ProcessorStepRegistry

    known = set(ProcessorStepRegistry.list())
    for name in PROCESSOR_FILES:
        file = Path(path) / name
        if not file.is_file():
            raise ConfigError(f"{path}: no {name} (a pretrained_model folder from lerobot-train has it)")
        pipeline = _read_json(file)
        steps = pipeline.get("steps") if isinstance(pipeline, dict) else None
        if not isinstance(steps, list):
            raise ConfigError(f"{file}: not a LeRobot processor pipeline (no steps)")
        for i, step in enumerate(steps):
            registry_name = step.get("registry_name") if isinstance(step, dict) else None
            if registry_name not in known:
                raise ConfigError(
                    f"{file}: step {i} is not one of LeRobot's registered processor steps "
                    f"({registry_name or (step.get('class') if isinstance(step, dict) else step)!r}); "
                    "refused, as loading it would import and run the class it names"
                )


class LeRobotPolicy:
    """act(obs, tasks) -> (N, C) continuous commands for N env slots; reset() between batches of episodes."""

    def __init__(self, path: str | Path, stage: str, device: str = "cpu"):
        self.path = Path(path)
        self.stage = stage
        self.type = check_fits(self.path, stage)
        if not (self.path / WEIGHTS_FILE).is_file():
            raise ConfigError(
                f"{self.path}: no {WEIGHTS_FILE} beside {CONFIG_FILE}; not a whole pretrained_model folder"
            )
        check_processors(self.path)
        from lerobot.configs.policies import PreTrainedConfig
        from lerobot.policies.factory import get_policy_class, make_pre_post_processors

        config = PreTrainedConfig.from_pretrained(self.path)
        config.device = device
        self.policy = get_policy_class(config.type).from_pretrained(self.path, config=config)
        self.inputs = set(config.input_features)
        self.preprocessor, self.postprocessor = make_pre_post_processors(
            config,
            pretrained_path=str(self.path),
            preprocessor_overrides={"device_processor": {"device": device}},
        )

    def reset(self) -> None:
        self.policy.reset()

    def act(self, obs: np.ndarray, tasks: list[str]) -> np.ndarray:
        import torch

        split = split_observation(self.stage, obs)
        batch: dict = {OBS_STATE: torch.from_numpy(split["agent_pos"]), "task": list(tasks)}
        batch[OBS_ENVIRONMENT] = torch.from_numpy(split["environment_state"])
        batch = {k: v for k, v in batch.items() if k in self.inputs or k == "task"}
        with torch.inference_mode():
            action = self.policy.select_action(self.preprocessor(batch))
        return self.postprocessor(action).to("cpu").numpy().reshape(len(obs), -1)


def evaluate_lerobot(
    policy: LeRobotPolicy,
    stage: str,
    episodes: int,
    seed: int,
    num_envs: int = 50,
    env_config=None,
    skill=None,
    nthread: int | None = None,
) -> list[dict]:
    """`episodes` episodes of the policy, one outcome per episode, as `episodes.evaluate` gives them."""
    import torch

    from vrdemo.policies.stage_env import StageEnv

    spec = stages.get(stage)
    num_envs = max(1, min(num_envs, episodes))
    env = StageEnv(stage, num_envs, seed, env_config, skill, nthread)
    torch.manual_seed(seed)  # a policy that samples (Diffusion Policy's noise) repeats its test
    outcomes: list[dict] = []
    try:
        while len(outcomes) < episodes:
            policy.reset()
            scenes = [s.to_dict() for s in env.sim.scenes]
            round_outcomes: list[dict | None] = [None] * num_envs
            playing = np.ones(num_envs, bool)
            while playing.any():
                facts = [spec.outcome(env.sim, i) for i in range(num_envs)]
                tasks = [spec.task_template.format(**f) for f in facts]
                actions = command_actions(stage, env.sim, policy.act(env.obs, tasks))
                actions[~env.control()] = 0
                out = env.step(actions)
                for i in np.flatnonzero(out.done & playing):
                    round_outcomes[i] = dict(facts[i], success=bool(out.success[i]), scene=scenes[i])
                playing &= ~out.done
            outcomes += [o for o in round_outcomes if o is not None][: episodes - len(outcomes)]
            # A slot that finished early is part-way into its next scene: start that scene afresh.
            for i in range(num_envs):
                env.sim.reset(i, env.sim.scenes[i])
            env.obs = env.sim.observe()
    finally:
        env.close()
    return outcomes

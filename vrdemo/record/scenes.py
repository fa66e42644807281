"""Which scene each recorded episode happens in: draws from the env's spawn distribution, or a list."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml

from vrdemo.config import ConfigError
from vrdemo.envs import stages
from vrdemo.envs.batch import SceneRecord
from vrdemo.readers import LogError, find_logs, read_log


class SceneSource:
    """Scene i of a session: `scenes[i % len]` when a list is given, else the env's draw with seed + i."""

    def __init__(self, stage: str, batch, seed: int = 0, scenes: list[dict] | None = None):
        self.stage, self.batch, self.seed = stage, batch, seed
        self.scenes = scenes
        scene_type: type[SceneRecord] = stages.get(stage).scene
        for i, scene in enumerate(scenes or []):
            try:
                scene_type.from_dict(scene).check()
            except (ConfigError, TypeError, KeyError) as exc:
                raise ConfigError(f"scene {i}: {exc}") from None

    def scene(self, index: int) -> dict:
        if self.scenes:
            return dict(self.scenes[index % len(self.scenes)])
        seed = self.seed + index
        rng = np.random.default_rng(seed)
        return self.batch.sample_scene(rng, seed=seed).to_dict()


def load_scene_list(path: str | Path, stage: str) -> list[dict]:
    """Scenes from a JSON/YAML list, or from the headers of a folder of raw logs of `stage`."""
    path = Path(path)
    if path.is_dir():
        scenes = []
        for log_path in find_logs(path):
            log = read_log(log_path)
            if log.header.stage != stage:
                raise LogError(
                    log_path, 1, f"a {log.header.stage}-stage log; this session records the {stage} stage"
                )
            scenes.append(log.header.scene)
        if not scenes:
            raise ConfigError(f"{path}: no raw logs to take scenes from")
        return scenes
    if not path.is_file():
        raise ConfigError(f"{path}: no such scene list")
    text = path.read_text()
    try:
        data = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as exc:
        raise ConfigError(f"{path}: not a JSON/YAML list of scenes ({exc})") from None
    if not isinstance(data, list) or not data or not all(isinstance(s, dict) for s in data):
        raise ConfigError(f"{path}: expected a non-empty list of scene objects")
    return data

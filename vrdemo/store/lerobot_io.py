"""vrdemo's episodes as LeRobot v3.0 datasets, written and read with lerobot itself.

Frame features (per decision), layout 2 (LeRobot's conventions, docs/datasets.md):
`observation.state` (the robot's own senses, the stage's `state_names`),
`observation.environment_state` (what it does not sense itself: the object,
the task; `environment_names`), `action` (float32: what the operator asked
for, hand theta or controller target + thumbstick + button; what LeRobot's
policies regress), `action.discrete` (int64 branches: the env's commands,
what vrdemo's trainer learns from), `next.reward`, `next.done`,
`next.success`, and `agent_control` (False where the lift env ignored the
action because the skill ran). Layout 1, still read everywhere
(`vrdemo.dataset.loading.stage_frames`), had the whole observation in
`observation.state`, the discrete commands in `action` and the operator's
command in `action.continuous`. The task is LeRobot's task string. vrdemo's
per-episode metadata and the manifest (with `layout`) sit beside LeRobot's own
files in `meta/` (`vrdemo_episodes.jsonl`, `vrdemo_manifest.json`).
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import os
from pathlib import Path

import numpy as np

from vrdemo.envs import stages

FPS = 50  # 1 / dt_fixed of both stages
EPISODES_FILE = "vrdemo_episodes.jsonl"
LAYOUT = 2  # the features write_dataset writes (the module docstring); the manifest's `layout`
# The features both layouts share.
COMMON_FEATURES = {
    "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
    "next.done": {"dtype": "bool", "shape": (1,), "names": None},
    "next.success": {"dtype": "bool", "shape": (1,), "names": None},
    "agent_control": {"dtype": "bool", "shape": (1,), "names": None},
}


def _vector(dtype: str, names) -> dict:
    return {"dtype": dtype, "shape": (len(names),), "names": list(names)}


def features(stage: str, layout: int = LAYOUT) -> dict:
    """The frame features of a stage's dataset in `layout`: names and sizes from its registry record."""
    spec = stages.get(stage)
    if layout == 1:
        return {
            "observation.state": _vector("float32", spec.obs_names),
            "action": _vector("int64", spec.action_names),
            "action.continuous": _vector("float32", spec.continuous_names),
            **COMMON_FEATURES,
        }
    return {
        "observation.state": _vector("float32", spec.state_names),
        "observation.environment_state": _vector("float32", spec.environment_names),
        "action": _vector("float32", spec.continuous_names),
        "action.discrete": _vector("int64", spec.action_names),
        **COMMON_FEATURES,
    }


def stage_features(
    spec: stages.StageSpec, observation: np.ndarray, discrete: np.ndarray, continuous: np.ndarray
) -> dict[str, np.ndarray]:
    """One frame's (or a block of frames') layout-2 stage features from the whole observation, the
    discrete commands and the operator's continuous command."""
    observation = np.asarray(observation, np.float32)
    return {
        "observation.state": observation[..., spec.state_index],
        "observation.environment_state": observation[..., spec.environment_index],
        "action": np.asarray(continuous, np.float32),
        "action.discrete": np.asarray(discrete, np.int64),
    }


def repo_id(stage: str) -> str:
    return f"vrdemo/{stage}"


@contextlib.contextmanager
def quiet_lerobot():
    """lerobot's video back end probes FFmpeg libraries and prints tracebacks when
    they are missing; vrdemo stores no video in its datasets, so keep that quiet."""
    previous = logging.root.manager.disable
    logging.disable(logging.WARNING)
    sink = io.StringIO()
    try:
        with contextlib.redirect_stderr(sink):
            yield
    finally:
        logging.disable(previous)


def _lerobot_dataset():
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    with quiet_lerobot():
        from lerobot.datasets.lerobot_dataset import LeRobotDataset
    return LeRobotDataset


@contextlib.contextmanager
def _fast_episode_saves():
    """Two costs of lerobot's save_episode that do nothing for vrdemo's datasets:

    - it embeds image bytes row by row (datasets.map), ~1.8 ms per frame here,
      although these datasets have no image features;
    - Hugging Face `datasets` fingerprints every new in-memory episode table by
      pickling its whole state (~19 ms per episode), a key for its own cache,
      which an episode about to be written to parquet never uses;
    - it looks every frame's task up in a pandas index (~0.16 ms a frame, 37 ms
      for a 230-frame lift episode), though an episode has one task.

    The first two are replaced while vrdemo writes (an identity, a random
    fingerprint), the lookup is remembered per task (a task's index never
    changes once given); what lands on disk is the same.
    """
    import datasets.arrow_dataset as arrow_dataset
    from datasets.fingerprint import generate_random_fingerprint
    from lerobot.datasets import dataset_writer
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    saved = (
        dataset_writer.embed_images,
        arrow_dataset.generate_fingerprint,
        LeRobotDatasetMetadata.get_task_index,
    )
    lookup = saved[2]

    def remembered_task_index(meta, task):
        memo = meta.__dict__.setdefault("_vrdemo_task_index", {})
        if task not in memo:
            index = lookup(meta, task)
            if index is None:
                return None
            memo[task] = index
        return memo[task]

    dataset_writer.embed_images = lambda dataset: dataset
    arrow_dataset.generate_fingerprint = lambda dataset: generate_random_fingerprint()
    LeRobotDatasetMetadata.get_task_index = remembered_task_index
    try:
        yield
    finally:
        (
            dataset_writer.embed_images,
            arrow_dataset.generate_fingerprint,
            LeRobotDatasetMetadata.get_task_index,
        ) = saved


def write_dataset(
    root: Path, stage: str, episodes: list, episode_meta: list[dict], robot_type: str | None = None
) -> None:
    """Write `episodes` (replay.Episode) to a new LeRobot dataset at `root` (must not exist); robot_type: the stage's by default."""
    LeRobotDataset = _lerobot_dataset()
    spec = stages.get(stage)
    robot_type = robot_type or spec.robot_type
    with quiet_lerobot(), _fast_episode_saves():
        ds = LeRobotDataset.create(
            repo_id(stage),
            fps=FPS,
            features=features(stage),
            root=root,
            robot_type=robot_type,
            use_videos=False,
        )
        for ep, meta in zip(episodes, episode_meta):
            task = spec.task_template.format(
                object=ep.info.get("object", "object"), task=ep.info.get("task", "")
            )
            last = len(ep.obs) - 1
            for k in range(len(ep.obs)):
                ds.add_frame(
                    {
                        **stage_features(spec, ep.obs[k], ep.action[k], ep.continuous[k]),
                        "next.reward": np.array([ep.reward[k]], np.float32),
                        "next.done": np.array([bool(ep.done[k]) or k == last]),
                        "next.success": np.array([ep.success and k == last]),
                        "agent_control": np.array([bool(ep.agent_control[k])]),
                        "task": task,
                    }
                )
            ds.save_episode()
        ds.finalize()
    with open(root / "meta" / EPISODES_FILE, "w") as f:
        for meta in episode_meta:
            f.write(json.dumps(meta) + "\n")


def load_dataset(root: Path, stage: str | None = None):
    """Open a written dataset with lerobot (offline)."""
    LeRobotDataset = _lerobot_dataset()
    if stage is None:
        info = json.loads((Path(root) / "meta" / "info.json").read_text())
        features = info.get("features", {})
        discrete = features.get("action.discrete") or features.get("action", {})  # layout 2, or 1
        stage = stage_of_actions(discrete.get("shape", [0])[0])
    with quiet_lerobot():
        return LeRobotDataset(repo_id(stage), root=root)


def stage_of_actions(size: int) -> str:
    """The registered stage with `size` action branches (the first stage when none has)."""
    return next(
        (name for name in stages.names() if len(stages.get(name).branches) == size), stages.names()[0]
    )


def read_episode_meta(root: Path) -> list[dict]:
    path = Path(root) / "meta" / EPISODES_FILE
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]

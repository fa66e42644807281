"""vrdemo's episodes as LeRobot v3.0 datasets, written and read with lerobot itself.

Frame features (per decision): `observation.state` (the stage's observation,
named), `action` (int64 branches, named), `action.continuous` (what the
operator asked for: hand theta, or controller target + thumbstick + button),
`next.reward`, `next.done`, `next.success`, and `agent_control` (False where
the lift env ignored the action because the skill ran). The task is LeRobot's
task string. vrdemo's per-episode metadata and the manifest sit beside
LeRobot's own files in `meta/` (`vrdemo_episodes.jsonl`, `vrdemo_manifest.json`).
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import os
from pathlib import Path

import numpy as np

from vrdemo import jsonsafe
from vrdemo.envs import stages

FPS = 50  # 1 / dt_fixed of both stages
EPISODES_FILE = "vrdemo_episodes.jsonl"


class NonFiniteError(ValueError):
    """An episode holds NaN or infinity where a dataset holds numbers; the message names its source."""


def check_finite(episodes: list, episode_meta: list[dict]) -> None:
    """Refuse, before anything is written, an episode with a value that is not finite."""
    for i, (ep, meta) in enumerate(zip(episodes, episode_meta)):
        for name, values in (
            ("observation.state", ep.obs),
            ("action.continuous", ep.continuous),
            ("next.reward", ep.reward),
        ):
            bad = np.flatnonzero(~np.isfinite(np.asarray(values, float).reshape(len(values), -1)).all(axis=1))
            if len(bad):
                source = meta.get("source_path") or meta.get("source_file") or f"episode {i}"
                raise NonFiniteError(
                    f"{source}: {name} would hold NaN or infinity in {len(bad)} of {len(values)} frames "
                    f"(the first at frame {int(bad[0])}); nothing written"
                )


def features(stage: str) -> dict:
    """The frame features of a stage's dataset: names and sizes from its registry record."""
    spec = stages.get(stage)
    return {
        "observation.state": {"dtype": "float32", "shape": (spec.obs_size,), "names": list(spec.obs_names)},
        "action": {"dtype": "int64", "shape": (len(spec.action_names),), "names": list(spec.action_names)},
        "action.continuous": {
            "dtype": "float32",
            "shape": (len(spec.continuous_names),),
            "names": list(spec.continuous_names),
        },
        "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
        "next.done": {"dtype": "bool", "shape": (1,), "names": None},
        "next.success": {"dtype": "bool", "shape": (1,), "names": None},
        "agent_control": {"dtype": "bool", "shape": (1,), "names": None},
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
    check_finite(episodes, episode_meta)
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
        try:
            _add_episodes(ds, spec, episodes, episode_meta)
            ds.finalize()
        except BaseException:
            _abandon(ds)
            raise
    with open(root / "meta" / EPISODES_FILE, "w") as f:
        for meta in episode_meta:
            f.write(json.dumps(meta) + "\n")


def _abandon(ds) -> None:
    """Stop the writers of a dataset given up on (a full disk, an interrupt). Their safety net,
    finalizing in `__del__`, would otherwise write buffered metadata into the folder after the
    caller has removed it (at exit, when the traceback lets the dataset go)."""
    with contextlib.suppress(Exception):
        ds.finalize()
    for part in (ds, getattr(ds, "writer", None), getattr(ds, "meta", None)):
        if part is not None:
            part._is_finalized = part._finalized = True


def _add_episodes(ds, spec, episodes: list, episode_meta: list[dict]) -> None:
    """Each episode's frames, then lerobot's save of the episode."""
    for ep, _ in zip(episodes, episode_meta):
        task = spec.task_template.format(object=ep.info.get("object", "object"), task=ep.info.get("task", ""))
        last = len(ep.obs) - 1
        for k in range(len(ep.obs)):
            ds.add_frame(
                {
                    "observation.state": ep.obs[k].astype(np.float32),
                    "action": ep.action[k].astype(np.int64),
                    "action.continuous": ep.continuous[k].astype(np.float32),
                    "next.reward": np.array([ep.reward[k]], np.float32),
                    "next.done": np.array([bool(ep.done[k]) or k == last]),
                    "next.success": np.array([ep.success and k == last]),
                    "agent_control": np.array([bool(ep.agent_control[k])]),
                    "task": task,
                }
            )
        ds.save_episode()


def load_dataset(root: Path, stage: str | None = None):
    """Open a written dataset with lerobot (offline)."""
    LeRobotDataset = _lerobot_dataset()
    if stage is None:
        info = jsonsafe.loads((Path(root) / "meta" / "info.json").read_bytes())
        stage = stage_of_actions(info.get("features", {}).get("action", {}).get("shape", [0])[0])
    with quiet_lerobot():
        return LeRobotDataset(repo_id(stage), root=root)


def stage_of_actions(size: int) -> str:
    """The registered stage with `size` action branches (the first stage when none has)."""
    return next(
        (name for name in stages.names() if len(stages.get(name).branches) == size), stages.names()[0]
    )


def read_episode_meta(root: Path) -> list[dict]:
    """meta/vrdemo_episodes.jsonl, one object a line; a line that is not one is a
    jsonsafe.JSONInputError whose line is the file's."""
    path = Path(root) / "meta" / EPISODES_FILE
    if not path.is_file():
        return []
    out = []
    for number, line in enumerate(path.read_bytes().split(b"\n"), start=1):
        if not line.strip():
            continue
        try:
            record = jsonsafe.loads(line)
        except jsonsafe.JSONInputError as exc:
            raise jsonsafe.JSONInputError(f"{path}:{number}: {exc}", number, exc.column) from None
        if not isinstance(record, dict):
            raise jsonsafe.JSONInputError(f"{path}:{number}: each line must be a JSON object", number)
        out.append(record)
    return out

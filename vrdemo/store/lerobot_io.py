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
command in `action.continuous`. The task is LeRobot's task string. With
cameras, `observation.images.<name>` video features hold the scene's MuJoCo
cameras at every frame (`camera_features`), encoded by lerobot. vrdemo's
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

from vrdemo import jsonsafe
from vrdemo.envs import stages
from vrdemo.envs.render import CameraConfig, EpisodeCameras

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


class NonFiniteError(ValueError):
    """An episode holds NaN or infinity where a dataset holds numbers; the message names its source."""


def check_finite(episodes: list, episode_meta: list[dict]) -> None:
    """Refuse, before anything is written, an episode with a value that is not finite."""
    for i, (ep, meta) in enumerate(zip(episodes, episode_meta)):
        for name, values in (
            ("observation.state", ep.obs),
            ("action", ep.continuous),
            ("next.reward", ep.reward),
        ):
            bad = np.flatnonzero(~np.isfinite(np.asarray(values, float).reshape(len(values), -1)).all(axis=1))
            if len(bad):
                source = meta.get("source_path") or meta.get("source_file") or f"episode {i}"
                raise NonFiniteError(
                    f"{source}: {name} would hold NaN or infinity in {len(bad)} of {len(values)} frames "
                    f"(the first at frame {int(bad[0])}); nothing written"
                )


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


def intervention_features(stage: str) -> dict:
    """The features of a dataset of episodes a policy drove (vrdemo record --policy): `intervention`
    (the operator's command was stepped at this frame; True throughout a plain demonstration) and
    `action.policy` (the policy's proposed discrete action; -1 where no policy proposed)."""
    return {
        "intervention": {"dtype": "bool", "shape": (1,), "names": None},
        "action.policy": _vector("int64", stages.get(stage).action_names),
    }


def _intervention_frame(ep, k: int) -> dict:
    if ep.intervention is None:
        return {
            "intervention": np.array([True]),
            "action.policy": np.full(np.shape(ep.action)[1], -1, np.int64),
        }
    return {
        "intervention": np.array([bool(ep.intervention[k])]),
        "action.policy": np.asarray(ep.proposed[k], np.int64),
    }


IMAGE_PREFIX = "observation.images."


def camera_features(cameras: list[str], width: int, height: int) -> dict:
    """The LeRobot video features of rendered cameras, `observation.images.<name>`."""
    return {
        IMAGE_PREFIX + name: {
            "dtype": "video",
            "shape": (height, width, 3),
            "names": ["height", "width", "channels"],
        }
        for name in cameras
    }


def dataset_cameras(info_features: dict) -> CameraConfig:
    """The cameras a written dataset holds (its `observation.images.*` video features)."""
    videos = {
        k: v for k, v in info_features.items() if k.startswith(IMAGE_PREFIX) and v.get("dtype") == "video"
    }
    if not videos:
        return CameraConfig()
    height, width = next(iter(videos.values()))["shape"][:2]
    return CameraConfig([k[len(IMAGE_PREFIX) :] for k in videos], int(width), int(height))


def repo_id(stage: str) -> str:
    return f"vrdemo/{stage}"


@contextlib.contextmanager
def quiet_lerobot():
    """lerobot's video back end probes FFmpeg libraries and prints tracebacks when
    they are missing, which matters only to datasets with cameras: keep that quiet."""
    previous = logging.root.manager.disable
    logging.disable(logging.WARNING)
    sink = io.StringIO()
    try:
        with contextlib.redirect_stderr(sink):
            yield
    finally:
        logging.disable(previous)


def lerobot_dataset_class():
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    with quiet_lerobot():
        from lerobot.datasets.lerobot_dataset import LeRobotDataset
    return LeRobotDataset


@contextlib.contextmanager
def fast_episode_saves():
    """Two costs of lerobot's save_episode that do nothing for vrdemo's datasets:

    - it embeds image bytes row by row (datasets.map), ~1.8 ms per frame here,
      although these datasets have no image features (cameras are video features,
      which it does not embed);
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
    root: Path,
    stage: str,
    episodes: list,
    episode_meta: list[dict],
    robot_type: str | None = None,
    cameras: CameraConfig | None = None,
    env_config=None,
) -> dict:
    """Write `episodes` (replay.Episode) to a new LeRobot dataset at `root` (must not exist); robot_type: the stage's by default.

    With `cameras`, each episode is stepped again from its scene and actions in the stage's env
    (`env_config`: the one it was replayed in) and the cameras rendered at every frame go into
    lerobot's video features. Returns what rendering took ({"frames", "seconds"}; zeros without).
    """
    check_finite(episodes, episode_meta)
    LeRobotDataset = lerobot_dataset_class()
    spec = stages.get(stage)
    robot_type = robot_type or spec.robot_type
    names = cameras.names if cameras is not None else []
    video = camera_features(names, cameras.width, cameras.height) if cameras is not None else {}
    rig = EpisodeCameras(spec, cameras, env_config) if cameras is not None and names else None
    driven = any(getattr(ep, "intervention", None) is not None for ep in episodes)
    extra = intervention_features(stage) if driven else {}
    if video:
        # the AV1 encoder's banner and the MP4 muxer's notes, per episode and camera: errors only
        import av.logging

        os.environ.setdefault("SVT_LOG", "1")
        av.logging.set_libav_level(av.logging.ERROR)
    with quiet_lerobot(), fast_episode_saves():
        ds = LeRobotDataset.create(
            repo_id(stage),
            fps=FPS,
            features=features(stage) | extra | video,
            root=root,
            robot_type=robot_type,
            use_videos=bool(video),
        )
        try:
            _add_episodes(ds, spec, episodes, rig, driven)
            ds.finalize()
        except BaseException:
            _abandon(ds)
            raise
        finally:
            if rig is not None:
                rig.close()
    with open(root / "meta" / EPISODES_FILE, "w") as f:
        for meta in episode_meta:
            f.write(json.dumps(meta) + "\n")
    return {"frames": rig.frames if rig else 0, "seconds": rig.seconds if rig else 0.0}


def _prefixed(images: dict) -> dict:
    return {IMAGE_PREFIX + name: image for name, image in images.items()}


def _abandon(ds) -> None:
    """Stop the writers of a dataset given up on (a full disk, an interrupt). Their safety net,
    finalizing in `__del__`, would otherwise write buffered metadata into the folder after the
    caller has removed it (at exit, when the traceback lets the dataset go)."""
    with contextlib.suppress(Exception):
        ds.finalize()
    for part in (ds, getattr(ds, "writer", None), getattr(ds, "meta", None)):
        if part is not None:
            part._is_finalized = part._finalized = True


def _add_episodes(ds, spec, episodes: list, rig, driven: bool = False) -> None:
    """Each episode's frames (with its camera images where `rig` renders them), then lerobot's save."""
    for ep in episodes:
        task = spec.task_template.format(object=ep.info.get("object", "object"), task=ep.info.get("task", ""))
        last = len(ep.obs) - 1
        images = rig.frames_of(ep.scene, ep.action, ep.obs) if rig is not None else None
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
                | (_intervention_frame(ep, k) if driven else {})
                | (_prefixed(next(images)) if images is not None else {})
            )
        # one camera's encoder at a time: a process per camera and episode costs more than it saves on a few cores
        ds.save_episode(parallel_encoding=False)


def load_dataset(root: Path, stage: str | None = None):
    """Open a written dataset with lerobot (offline)."""
    LeRobotDataset = lerobot_dataset_class()
    if stage is None:
        info = jsonsafe.loads((Path(root) / "meta" / "info.json").read_bytes())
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

"""Opening a LeRobot v3.0 dataset folder for the toolkit, ours or anyone's.

`open_dataset(path)` reads `meta/info.json`, the episodes table and the frames
(with pyarrow, straight from the parquet files lerobot wrote) into numpy, plus
vrdemo's own metadata where present. Every problem (not a folder, not a
dataset, another format version, a missing meta file, a damaged parquet file)
becomes a `DatasetError` naming the path and what is wrong.

`stage_frames(ds, frames)` is the one reader of the stage's observation, its
discrete commands and the operator's continuous command, from either layout of
vrdemo's datasets (vrdemo/store/lerobot_io.py) or from anyone's dataset.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vrdemo import jsonsafe
from vrdemo.envs import stages
from vrdemo.store.lerobot_io import LAYOUT, read_episode_meta
from vrdemo.store.manifest import Manifest, ManifestError
from vrdemo.store.versions import read_manifest

FORMAT_VERSION = "v3.0"


class DatasetError(ValueError):
    """A dataset cannot be read; the message names the path and the problem."""


@dataclass
class Dataset:
    root: Path
    info: dict
    episodes: dict[str, np.ndarray]  # meta/episodes columns (episode_index, length, dataset_from_index, ...)
    frames: dict[str, np.ndarray]  # data columns, (N,) or (N, D)
    tasks: list[str]
    vrdemo_episodes: list[dict] = field(default_factory=list)  # meta/vrdemo_episodes.jsonl, if ours
    manifest: dict = field(default_factory=dict)  # meta/vrdemo_manifest.json, if ours

    @property
    def fps(self) -> int:
        return int(self.info["fps"])

    @property
    def features(self) -> dict:
        return self.info["features"]

    @property
    def num_frames(self) -> int:
        return len(self.frames["index"]) if "index" in self.frames else 0

    @property
    def num_episodes(self) -> int:
        return len(self.episodes.get("episode_index", []))

    @property
    def env_parameters(self) -> dict:
        """The env configs its episodes were replayed in, as its manifest records them ({} without one)."""
        try:
            return Manifest.from_dict(self.manifest).env_parameters if self.manifest else {}
        except ManifestError:
            return {}

    @property
    def layout(self) -> int:
        """vrdemo's feature layout: 2 (LeRobot's split, `action.discrete`) or 1 (the whole observation in
        `observation.state`, the discrete commands in `action`); the manifest's, else the features'."""
        if self.manifest.get("layout"):
            return int(self.manifest["layout"])
        return LAYOUT if "action.discrete" in self.features else 1

    @property
    def discrete_key(self) -> str:
        """The feature of the discrete commands: `action.discrete` (layout 2), else `action`."""
        return "action.discrete" if "action.discrete" in self.features else "action"

    @property
    def stage(self) -> str | None:
        if self.manifest.get("stage"):
            return self.manifest["stage"]
        names = [
            *(self.features.get("observation.state", {}).get("names") or []),
            *(self.features.get("observation.environment_state", {}).get("names") or []),
        ]
        # A dataset without a manifest: the stage whose observation it holds (first name and size).
        for name in stages.names():
            spec = stages.get(name)
            if names and names[0] in (spec.obs_names[0], spec.state_names[0]) and len(names) == spec.obs_size:
                return name
        return None

    @property
    def stage_spec(self) -> stages.StageSpec | None:
        """The registry's record of the dataset's stage; None for a stage vrdemo does not know (a LeRobot dataset from elsewhere)."""
        stage = self.stage
        return stages.get(stage) if stage in stages.names() else None

    def episode_slice(self, episode: int) -> slice:
        i = int(np.flatnonzero(self.episodes["episode_index"] == episode)[0])
        return slice(int(self.episodes["dataset_from_index"][i]), int(self.episodes["dataset_to_index"][i]))

    def episode_frames(self, episode: int) -> dict[str, np.ndarray]:
        s = self.episode_slice(episode)
        return {k: v[s] for k, v in self.frames.items()}


@dataclass
class StageFrames:
    """What vrdemo reads of a dataset's frames, whatever its layout."""

    observation: (
        np.ndarray | None
    )  # (N, obs_size) float32 in the stage's observation order; else observation.state
    discrete: np.ndarray | None  # (N, B) int64 discrete commands, where the dataset has them
    continuous: np.ndarray | None  # (N, C) float the operator's continuous command (or any float `action`)

    @property
    def commands(self) -> np.ndarray | None:
        """The decisions' commands as the env took them: the discrete ones where the dataset has them, else
        its continuous action (what idle, flicker and trim judge)."""
        return self.discrete if self.discrete is not None else self.continuous

    def complete(self, where: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(observation, discrete, continuous), all three, as a vrdemo dataset has them; DatasetError
        naming the dataset and the missing one otherwise."""
        if self.observation is None or self.discrete is None or self.continuous is None:
            missing = [
                name
                for name, value in (
                    ("the observation", self.observation),
                    ("discrete commands", self.discrete),
                    ("the operator's continuous command", self.continuous),
                )
                if value is None
            ]
            raise DatasetError(f"{where}: no {missing[0]} in its features (not a vrdemo dataset's layout)")
        return self.observation, self.discrete, self.continuous


def stage_frames(ds: Dataset, frames: dict[str, np.ndarray] | None = None) -> StageFrames:
    """The stage's full observation, discrete and continuous commands of `frames` (default: all of `ds`),
    from layout 2 (`observation.state` + `observation.environment_state`, `action.discrete`, `action`),
    layout 1 (`observation.state`, `action`, `action.continuous`) or another LeRobot dataset."""
    frames = ds.frames if frames is None else frames
    n = len(frames["index"]) if "index" in frames else None

    def rows(key: str) -> np.ndarray | None:
        values = frames.get(key)
        if values is None or values.dtype == object:
            return None
        return values.reshape(len(values) if n is None else n, -1)

    state, environment = rows("observation.state"), rows("observation.environment_state")
    action = rows("action")
    if "action.discrete" in ds.features:
        discrete, continuous = rows("action.discrete"), action
    elif "action.continuous" in ds.features or (
        action is not None and np.issubdtype(action.dtype, np.integer)
    ):
        discrete, continuous = action, rows("action.continuous")
    else:
        discrete, continuous = None, action
    observation = state
    if state is not None and environment is not None:
        spec = ds.stage_spec
        if spec is None:
            observation = np.concatenate([state, environment], axis=1)
        else:
            observation = np.empty((len(state), spec.obs_size), np.float32)
            observation[:, spec.state_index] = state
            observation[:, spec.environment_index] = environment
    if discrete is not None:
        discrete = discrete.astype(np.int64)
    return StageFrames(observation, discrete, continuous)


def require_layout(ds: Dataset, layout: int = LAYOUT, purpose: str = "LeRobot's policies") -> None:
    """A vrdemo dataset of an older layout is refused, naming the conversion that makes the new one."""
    if ds.manifest and ds.layout < layout:
        raise DatasetError(
            f"{ds.root}: a layout-{ds.layout} vrdemo dataset; {purpose} need layout {layout} "
            f"(observation.environment_state, a continuous action): convert it with `vrdemo edit convert {ds.root}`"
        )


def _read_parquet_files(folder: Path, what: str) -> dict[str, np.ndarray]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    files = sorted(folder.rglob("*.parquet"))
    if not files:
        raise DatasetError(f"{folder}: no parquet files ({what} missing)")
    tables = []
    for path in files:
        try:
            tables.append(pq.read_table(path))
        except (pa.ArrowInvalid, OSError) as exc:
            raise DatasetError(f"{path}: damaged parquet file ({what}): {exc}") from None
    try:
        table = pa.concat_tables(tables, promote_options="default")
    except pa.ArrowInvalid as exc:
        raise DatasetError(f"{folder}: parquet files do not share a schema: {exc}") from None
    out = {}
    for name in table.column_names:
        column = table.column(name)
        if pa.types.is_fixed_size_list(column.type) or pa.types.is_list(column.type):
            out[name] = np.array(column.to_pylist())
        else:
            try:
                out[name] = column.to_numpy(zero_copy_only=False)
            except (pa.ArrowInvalid, NotImplementedError):
                out[name] = np.array(column.to_pylist(), dtype=object)
    return out


def open_dataset(path: str | Path) -> Dataset:
    root = Path(path)
    if not root.exists():
        raise DatasetError(f"{root}: no such folder")
    if not root.is_dir():
        raise DatasetError(f"{root}: not a folder (a LeRobot dataset is a folder with meta/ and data/)")
    info_path = root / "meta" / "info.json"
    if not info_path.is_file():
        raise DatasetError(f"{root}: not a LeRobot dataset (meta/info.json missing)")
    try:
        info = jsonsafe.loads(info_path.read_bytes())
    except jsonsafe.JSONInputError as exc:
        raise DatasetError(f"{info_path}:{exc.line}: not valid JSON ({exc})") from None
    if not isinstance(info, dict):
        raise DatasetError(f"{info_path}: not a LeRobot info file (a JSON object)")
    version = info.get("codebase_version")
    if version != FORMAT_VERSION:
        raise DatasetError(
            f"{root}: LeRobot format {version!r}; vrdemo reads {FORMAT_VERSION} (convert it with lerobot's converter first)"
        )
    for key in ("fps", "features"):
        if key not in info:
            raise DatasetError(f"{info_path}: missing {key!r}")
    episodes = _read_parquet_files(root / "meta" / "episodes", "the episodes table meta/episodes")
    frames = _read_parquet_files(root / "data", "the frames data/")
    tasks_path = root / "meta" / "tasks.parquet"
    if not tasks_path.is_file():
        raise DatasetError(f"{root}: meta/tasks.parquet missing")
    tasks = _read_tasks(tasks_path)
    try:
        vrdemo_episodes = read_episode_meta(root)
    except jsonsafe.JSONInputError as exc:
        raise DatasetError(str(exc)) from None
    return Dataset(root, info, episodes, frames, tasks, vrdemo_episodes, read_manifest(root))


def _read_tasks(path: Path) -> list[str]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except (pa.ArrowInvalid, OSError) as exc:
        raise DatasetError(f"{path}: damaged parquet file (tasks): {exc}") from None
    data = table.to_pydict()
    names = data.get("task") or data.get("__index_level_0__") or []
    index = data.get("task_index", list(range(len(names))))
    ordered = [""] * (max(index) + 1 if index else 0)
    for i, name in zip(index, names):
        ordered[i] = name
    return ordered

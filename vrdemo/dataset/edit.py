"""`vrdemo edit filter | merge | split | trim | convert`: new dataset versions from existing ones.

Each operation uses lerobot's own dataset tools (`lerobot.datasets.dataset_tools`:
`delete_episodes` for filter, `merge_datasets` for merge, `split_dataset` with
explicit, seeded episode lists for split; lerobot has no trim, so trim writes
the kept frames again through `LeRobotDataset.add_frame`, which renumbers
frames and timestamps and recomputes the stats; convert writes every frame again
in the newest feature layout, vrdemo/store/lerobot_io.py), writes the result into the stage's
store as a new version (built aside, renamed into place, read-only), carries
vrdemo's per-episode metadata along (re-indexed), and records the operation, its
parameters and its parents (path and fingerprint) in the manifest. The inputs are
never changed; repeating an edit finds the version it made before.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path
from typing import Any, Callable

import numpy as np

import vrdemo
from vrdemo.dataset.loading import Dataset, DatasetError, open_dataset, stage_frames
from vrdemo.paths import dataset_store
from vrdemo.store.lerobot_io import (
    EPISODES_FILE,
    LAYOUT,
    features,
    load_dataset,
    quiet_lerobot,
    stage_features,
)
from vrdemo.store.manifest import Manifest, derive, fingerprint_of


def _fingerprint(operation: str, parameters: dict, parents: list[Dataset]) -> str:
    payload = {
        "operation": operation,
        "parameters": parameters,
        "parents": [p.manifest.get("fingerprint") or str(p.root.resolve()) for p in parents],
    }
    return fingerprint_of(payload)


def _target_root(ds: Dataset, out: Path | None) -> Path:
    if out is not None:
        return Path(out)
    if ds.stage is None:
        raise DatasetError(f"{ds.root}: not a vrdemo dataset (no stage); give --out for the result")
    return dataset_store(ds.stage)


def _new_version(
    operation: str,
    parameters: dict,
    parents: list[Dataset],
    out: Path | None,
    episodes: list[dict],
    write_files: Callable[[Path], None],
    layout: int | None = None,
    details: dict | None = None,
) -> tuple[Path, bool]:
    """The version `write_files(folder)` writes, its episodes' metadata and manifest after it, or (True)
    the one the same edit wrote before. `layout`: the features' layout, when the edit changes it."""
    digest = _fingerprint(operation, parameters, parents)

    def prepare() -> tuple[Manifest, Callable[[Path], None]]:
        manifest = Manifest(
            operation=operation,
            fingerprint=digest,
            stage=parents[0].stage,
            layout=layout or parents[0].layout,  # the edits keep the features; convert says otherwise
            parameters=parameters,
            parents=[str(p.root) for p in parents],
            parent_fingerprints=[p.manifest.get("fingerprint") for p in parents],
            code_version=vrdemo.code_revision(),
            episodes=len(episodes),
            replay_successes=int(sum(bool(m.get("replay_success")) for m in episodes)),
            # the parents' lineage, so `vrdemo inspect` can still name the source logs
            inputs=[i for p in parents for i in p.manifest.get("inputs", [])],
            details=details or {},
        )

        def write(folder: Path) -> None:
            write_files(folder)
            _write_episodes(folder, episodes)

        return manifest, write

    return derive(_target_root(parents[0], out), digest, prepare)


def _write_episodes(folder: Path, episodes: list[dict]) -> None:
    if episodes:
        with open(folder / "meta" / EPISODES_FILE, "w") as f:
            for i, meta in enumerate(episodes):
                f.write(json.dumps(dict(meta, episode_index=i)) + "\n")


def _copy_tree(source: Path, folder: Path) -> None:
    shutil.copytree(source, folder)
    for path in folder.rglob("*"):  # copies of read-only versions must be writable while built
        path.chmod(path.stat().st_mode | 0o200)


def select_episodes(
    ds: Dataset,
    success: bool = False,
    tasks: list[str] | None = None,
    objects: list[str] | None = None,
    episodes: list[int] | None = None,
    drop: list[int] | None = None,
) -> list[int]:
    """The episode indices a filter keeps."""
    known = {int(x) for x in ds.episodes["episode_index"]}
    unknown = sorted(set(episodes or []) - known) + sorted(set(drop or []) - known)
    if unknown:
        raise DatasetError(f"{ds.root}: no episode {unknown[0]} (it has episodes 0..{ds.num_episodes - 1})")
    keep = []
    for i, e in enumerate(int(x) for x in ds.episodes["episode_index"]):
        meta = ds.vrdemo_episodes[i] if i < len(ds.vrdemo_episodes) else {}
        frames = ds.episode_frames(e)
        task = (
            ds.tasks[int(frames["task_index"][0])]
            if "task_index" in frames and len(frames["task_index"])
            else ""
        )
        if episodes is not None and e not in episodes:
            continue
        if drop and e in drop:
            continue
        if success:
            ok = meta.get("replay_success")
            if ok is None and "next.success" in frames:
                ok = bool(np.any(frames["next.success"]))
            if not ok:
                continue
        if tasks and not any(t in (task, meta.get("task")) for t in tasks):
            continue
        if objects and meta.get("object") not in objects:
            continue
        keep.append(e)
    return keep


def filter_dataset(
    path,
    success: bool = False,
    tasks: list[str] | None = None,
    objects: list[str] | None = None,
    episodes: list[int] | None = None,
    out: Path | None = None,
    drop: list[int] | None = None,
    flags: Path | None = None,
) -> tuple[Path, bool]:
    """`flags`: a flag file of this version (flags.py, written by `vrdemo viz serve`); its episodes are dropped."""
    ds = open_dataset(path)
    if flags is not None:
        from vrdemo.dataset.flags import read_flags

        flagged = read_flags(flags, ds)
        if not flagged:
            raise DatasetError(f"{flags}: flags no episode; nothing to drop")
        drop = sorted(set(drop or []) | set(flagged))
    keep = select_episodes(ds, success, tasks, objects, episodes, drop)
    if not keep:
        raise DatasetError(f"{ds.root}: the filter keeps no episode")
    parameters = {"success": success, "tasks": tasks, "objects": objects, "episodes": episodes}
    if drop:  # only when given, so earlier filters keep their fingerprints
        parameters["drop"] = sorted(drop)
    drop = [e for e in (int(x) for x in ds.episodes["episode_index"]) if e not in keep]
    kept_meta = [ds.vrdemo_episodes[e] for e in keep] if ds.vrdemo_episodes else []

    def build(folder: Path) -> None:
        if drop:
            from lerobot.datasets.dataset_tools import delete_episodes

            with quiet_lerobot():
                delete_episodes(
                    load_dataset(ds.root, ds.stage or "dataset"),
                    drop,
                    output_dir=folder,
                    repo_id=f"vrdemo/{ds.stage or 'dataset'}",
                )
        else:
            _copy_tree(ds.root, folder)

    return _new_version("filter", parameters, [ds], out, kept_meta, build)


def merge_datasets(paths: list, out: Path | None = None) -> tuple[Path, bool]:
    parents = [open_dataset(p) for p in paths]
    if len(parents) < 2:
        raise DatasetError("merge needs at least two datasets")
    first = parents[0]
    for other in parents[1:]:
        if other.manifest and first.manifest and other.layout != first.layout:
            older = min((first, other), key=lambda p: p.layout)
            raise DatasetError(
                f"{other.root}: layout {other.layout}, but {first.root} is layout {first.layout}; merge needs one "
                f"layout (convert the older with `vrdemo edit convert {older.root}`)"
            )
        if other.fps != first.fps:
            raise DatasetError(
                f"{other.root}: fps {other.fps}, but {first.root} has {first.fps}; merge needs one fps"
            )
        mine = {k: (v["dtype"], tuple(v["shape"])) for k, v in first.features.items()}
        theirs = {k: (v["dtype"], tuple(v["shape"])) for k, v in other.features.items()}
        if mine != theirs:
            diff = sorted(set(mine.items()) ^ set(theirs.items()), key=str)
            raise DatasetError(
                f"{other.root}: its features differ from {first.root}'s ({diff[0][0]}: {diff[0][1]}); merge needs one schema"
            )
        if other.stage != first.stage:
            raise DatasetError(f"{other.root}: stage {other.stage}, but {first.root} is {first.stage}")
    metas = [m for p in parents for m in (p.vrdemo_episodes or [])]

    def build(folder: Path) -> None:
        from lerobot.datasets.dataset_tools import merge_datasets as lerobot_merge

        with quiet_lerobot():
            lerobot_merge(
                [load_dataset(p.root, p.stage or "dataset") for p in parents],
                output_repo_id=f"vrdemo/{first.stage or 'dataset'}",
                output_dir=folder,
            )

    return _new_version("merge", {}, parents, out, metas, build)


def split_episodes(count: int, val_fraction: float, seed: int) -> tuple[list[int], list[int]]:
    if not 0 < val_fraction < 1:
        raise DatasetError(f"the validation fraction must lie in (0, 1), got {val_fraction}")
    order = np.random.default_rng(seed).permutation(count)
    n_val = max(1, int(round(count * val_fraction)))
    if n_val >= count:
        raise DatasetError(
            f"a split of {count} episodes with fraction {val_fraction} leaves no training episode"
        )
    return sorted(int(e) for e in order[n_val:]), sorted(int(e) for e in order[:n_val])


def split_dataset(
    path, val_fraction: float = 0.2, seed: int = 0, out: Path | None = None
) -> dict[str, tuple[Path, bool]]:
    """Two new versions, train and val, from a seeded shuffle of the episodes."""
    ds = open_dataset(path)
    train, val = split_episodes(ds.num_episodes, val_fraction, seed)
    results = {}
    for name, chosen in (("train", train), ("val", val)):
        parameters = {"part": name, "val_fraction": val_fraction, "seed": seed, "episodes": chosen}
        metas = [ds.vrdemo_episodes[e] for e in chosen] if ds.vrdemo_episodes else []

        def build(folder: Path, chosen=chosen, name=name) -> None:
            from lerobot.datasets.dataset_tools import split_dataset as lerobot_split

            with tempfile.TemporaryDirectory(dir=folder.parent) as tmp, quiet_lerobot():
                lerobot_split(
                    load_dataset(ds.root, ds.stage or "dataset"), {name: chosen}, output_dir=Path(tmp)
                )
                Path(tmp, name).rename(folder)

        results[name] = _new_version("split", parameters, [ds], out, metas, build)
    return results


LEROBOT_COLUMNS = {"index", "episode_index", "frame_index", "timestamp", "task_index"}


def idle_trim(
    ds: Dataset, episode: int, lead: bool, tail: bool, scale: np.ndarray | None
) -> tuple[np.ndarray, int, int]:
    """Which frames of `episode` stay: (keep mask, idle decisions cut at the start, at the end).

    The tail is the idle run after the last move of the agent-controlled part;
    the frames after that part (the lift's grasp skill, lift and force test)
    stay. In the lift stage the last agent-controlled decision is the
    activation, so what goes is the operator's hesitation just before it.
    """
    from vrdemo.dataset.quality import hands_over, idle_mask, idle_runs

    f = ds.episode_frames(episode)
    n = len(f["index"])
    action = stage_frames(ds, f).commands
    assert action is not None  # trim_dataset refuses a dataset without commands
    control = f.get("agent_control", np.ones(n, bool)).astype(bool).reshape(-1)
    controlled = np.flatnonzero(control)
    continuous = not np.issubdtype(action.dtype, np.integer)
    idle = idle_mask(
        action[controlled].astype(float) if continuous else action[controlled], continuous, scale, 0.005
    )
    activated = hands_over(ds, control)
    head, end = idle_runs(idle, activated)
    last = (
        len(idle) - 1 if activated and len(idle) and not idle[-1] else len(idle)
    )  # the tail ends before this decision
    keep = np.ones(n, bool)
    if head == len(idle):  # never moves: all of it is lead-in and tail at once
        keep[controlled] = False
        return keep, head, 0
    if lead:
        keep[controlled[:head]] = False
    if tail:
        keep[controlled[last - end : last]] = False
    return keep, (head if lead else 0), (end if tail else 0)


def trim_dataset(
    path, lead: bool = True, tail: bool = True, episodes: list[int] | None = None, out: Path | None = None
) -> tuple[Path, bool]:
    """A new version with idle lead-in and/or tail decisions cut from the chosen episodes."""
    ds = open_dataset(path)
    if not (lead or tail):
        raise DatasetError("trim: say what to cut, --idle-lead and/or --idle-tail")
    if ds.stage_spec is not None and ds.stage_spec.fixed_length:
        raise DatasetError(
            f"{ds.root}: the {ds.stage} stage's episodes are a fixed number of decisions long by definition (the env "
            "always runs them all, the time limit is part of the task), so trimming them would make episodes the env never produces"
        )
    action = stage_frames(ds).commands
    if action is None:
        raise DatasetError(f"{ds.root}: trim needs an 'action' feature of numbers")
    unsupported = [k for k, v in ds.features.items() if v.get("dtype") in ("image", "video")]
    if unsupported:
        raise DatasetError(
            f"{ds.root}: trim rewrites the frames and does not handle image or video features ({unsupported[0]})"
        )
    known = [int(e) for e in ds.episodes["episode_index"]]
    chosen = known if episodes is None else sorted(set(episodes))
    missing = sorted(set(chosen) - set(known))
    if missing:
        raise DatasetError(f"{ds.root}: no episode {missing[0]} (it has episodes 0..{ds.num_episodes - 1})")
    scale = None
    if not np.issubdtype(action.dtype, np.integer):
        flat = action.astype(float)
        scale = np.maximum(flat.max(axis=0) - flat.min(axis=0), 1e-12)
    cuts = {}
    for e in chosen:
        keep, head, end = idle_trim(ds, e, lead, tail, scale)
        length = len(keep)
        if not keep.any():
            raise DatasetError(
                f"{ds.root}: episode {e} is idle throughout ({length} decisions); trimming it would leave it empty "
                f"(drop it with `vrdemo edit filter {ds.root} --drop {e}`)"
            )
        cuts[e] = (keep, head, end)
    parameters = {"idle_lead": lead, "idle_tail": tail, "episodes": episodes}
    metas = []
    for i, e in enumerate(known):
        meta = dict(ds.vrdemo_episodes[i]) if i < len(ds.vrdemo_episodes) else None
        if meta is not None and e in cuts:
            keep, head, end = cuts[e]
            meta.update(frames=int(keep.sum()), trimmed={"lead": head, "tail": end})
        if meta is not None:
            metas.append(meta)

    trimmed = {str(e): {"lead": h, "tail": t} for e, (_, h, t) in cuts.items()}
    return _new_version(
        "trim",
        parameters,
        [ds],
        out,
        metas,
        lambda folder: _write_trimmed(ds, folder, cuts),
        details={"trimmed": trimmed},
    )


def _write_trimmed(ds: Dataset, folder: Path, cuts: dict[int, tuple[np.ndarray, int, int]]) -> None:
    """Write every episode again through lerobot, less the cut decisions (new indices, timestamps, stats)."""
    features = {
        k: dict(v, shape=tuple(v["shape"])) for k, v in ds.features.items() if k not in LEROBOT_COLUMNS
    }
    rewrite_frames(ds, folder, features, keep={e: cut[0] for e, cut in cuts.items()})


def rewrite_frames(
    ds: Dataset,
    folder: Path,
    features: dict,
    columns: dict[str, np.ndarray] | None = None,
    keep: dict[int, np.ndarray] | None = None,
) -> None:
    """A new LeRobot dataset at `folder` with `features`, every episode of `ds` written again through
    lerobot (new indices, timestamps, stats): each feature's values from `columns` (N rows), else the
    dataset's own column; `keep`: per episode, a mask of the frames that stay (default: all)."""
    from vrdemo.store.lerobot_io import fast_episode_saves, lerobot_dataset_class

    columns = columns or {}
    LeRobotDataset = lerobot_dataset_class()
    with quiet_lerobot(), fast_episode_saves():
        out = LeRobotDataset.create(
            ds.info.get("repo_id") or f"vrdemo/{ds.stage or 'dataset'}",
            fps=ds.fps,
            features=features,
            root=folder,
            robot_type=ds.info.get("robot_type") or (ds.stage_spec.robot_type if ds.stage_spec else None),
            use_videos=False,
        )
        for e in (int(x) for x in ds.episodes["episode_index"]):
            s = ds.episode_slice(e)
            mask = keep[e] if keep and e in keep else np.ones(s.stop - s.start, bool)
            for row in s.start + np.flatnonzero(mask):
                frame: dict[str, Any] = {
                    k: np.asarray(
                        columns[k][row] if k in columns else ds.frames[k][row], dtype=v["dtype"]
                    ).reshape(v["shape"])
                    for k, v in features.items()
                }
                frame["task"] = (
                    ds.tasks[int(ds.frames["task_index"][row])] if "task_index" in ds.frames else ""
                )
                out.add_frame(frame)
            out.save_episode()
        out.finalize()


def convert_dataset(path, out: Path | None = None) -> tuple[Path, bool]:
    """A new version of an older-layout vrdemo dataset in layout LAYOUT: the same episodes, frames,
    tasks and metadata, the stage's features split and named as LeRobot's policies expect."""
    ds = open_dataset(path)
    spec = ds.stage_spec
    if spec is None or not ds.manifest:
        raise DatasetError(
            f"{ds.root}: not a vrdemo dataset (no manifest or stage); convert reads vrdemo's layouts"
        )
    if ds.layout >= LAYOUT:
        raise DatasetError(f"{ds.root}: already layout {ds.layout}; nothing to convert")
    read = stage_frames(ds)
    if read.observation is None or read.discrete is None or read.continuous is None:
        raise DatasetError(
            f"{ds.root}: layout {ds.layout} needs observation.state, action and action.continuous to convert"
        )
    unsupported = [k for k, v in ds.features.items() if v.get("dtype") in ("image", "video")]
    if unsupported:
        raise DatasetError(f"{ds.root}: convert does not handle image or video features ({unsupported[0]})")
    parameters = {"layout": LAYOUT}
    params = ds.env_parameters
    env_parameters = {k: params[k] for k in ("hand_env", "lift_env") if k in params}
    metas = list(ds.vrdemo_episodes)
    columns = stage_features(spec, read.observation, read.discrete, read.continuous)

    details: dict = {"from_layout": ds.layout}
    if env_parameters:
        details["env_parameters"] = env_parameters
    return _new_version(
        "convert",
        parameters,
        [ds],
        out,
        metas,
        lambda folder: rewrite_frames(ds, folder, features(spec.name), columns),
        layout=LAYOUT,
        details=details,
    )

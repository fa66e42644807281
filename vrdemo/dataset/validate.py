"""`vrdemo validate`: a dataset against LeRobot v3.0 and vrdemo's own schema.

Each problem is one line naming where it is (episode, frame, file). Checks:
- lerobot itself opens the dataset (offline);
- every feature the info declares is in the data, with its dtype and shape;
  vrdemo datasets also carry vrdemo's features (store/lerobot_io.py);
- `index` runs 0..N-1; every episode is one contiguous block whose bounds and
  length match the episodes table; `frame_index` runs 0..len-1 in each;
- timestamp = frame_index / fps (within lerobot's tolerance, 1e-4 s);
- the stats in meta/stats.json agree with the data (min, max, mean) for every
  feature but lerobot's bookkeeping columns (index, episode_index, ...);
- discrete actions lie inside their branch sizes;
- vrdemo datasets: the manifest's file hashes match the files, and the
  per-episode metadata has one line per episode; with `--lerobot`, a vrdemo
  dataset of an older layout than LeRobot's policies need is refused (exit 2).
"""

from __future__ import annotations

import json

import numpy as np

from vrdemo.dataset.loading import Dataset, DatasetError, open_dataset, require_layout, stage_frames
from vrdemo.envs import stages
from vrdemo.store.lerobot_io import features as vrdemo_features
from vrdemo.store.versions import file_hashes

TOLERANCE_S = 1e-4
LEROBOT_META_KEYS = {"index", "episode_index", "task_index", "frame_index", "timestamp"}
DTYPES = {
    "float32": np.floating,
    "float64": np.floating,
    "int64": np.integer,
    "int32": np.integer,
    "bool": np.bool_,
}


def validate(path, lerobot: bool = False) -> list[str]:
    """Problems found (empty when valid). Raises DatasetError when it cannot be read at all, or, with
    `lerobot`, when a vrdemo dataset is of an older layout than LeRobot's policies need."""
    ds = open_dataset(path)
    if lerobot:
        require_layout(ds)
    problems: list[str] = []
    problems += _lerobot_opens(ds)
    problems += _features(ds)
    problems += _indices(ds)
    problems += _stats(ds)
    problems += _branches(ds)
    problems += _vrdemo(ds)
    return problems


def _lerobot_opens(ds: Dataset) -> list[str]:
    from vrdemo.store.lerobot_io import load_dataset

    try:
        load_dataset(ds.root, ds.stage or "dataset")
    except Exception as exc:  # lerobot raises many kinds; report, do not crash
        return [
            f"lerobot cannot open it: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
        ]
    return []


def _features(ds: Dataset) -> list[str]:
    out = []
    expected = dict(ds.features)
    if ds.manifest and ds.stage in stages.names():
        for name, spec in vrdemo_features(ds.stage, ds.layout).items():
            if name not in expected:
                out.append(
                    f"feature {name!r}: missing from meta/info.json (vrdemo {ds.stage} schema, layout {ds.layout})"
                )
            elif (
                list(expected[name]["shape"]) != list(spec["shape"])
                or expected[name]["dtype"] != spec["dtype"]
            ):
                out.append(
                    f"feature {name!r}: {expected[name]['dtype']} {list(expected[name]['shape'])} in meta/info.json, vrdemo's {ds.stage} schema has {spec['dtype']} {list(spec['shape'])}"
                )
    for name, spec in expected.items():
        if spec.get("dtype") in ("image", "video", "string"):
            continue
        if name not in ds.frames:
            out.append(f"feature {name!r}: declared in meta/info.json but not in the data")
            continue
        column = ds.frames[name]
        kind = DTYPES.get(spec["dtype"])
        if kind is not None and column.dtype != object and not np.issubdtype(column.dtype, kind):
            out.append(
                f"feature {name!r}: data has dtype {column.dtype}, meta/info.json says {spec['dtype']}"
            )
        width = int(np.prod(spec["shape"]))
        got = int(np.prod(column.shape[1:])) if column.ndim > 1 else 1
        if got != width:
            out.append(
                f"feature {name!r}: data rows have {got} values, meta/info.json says shape {list(spec['shape'])}"
            )
    return out


def _indices(ds: Dataset) -> list[str]:
    out = []
    f = ds.frames
    for key in ("index", "episode_index", "frame_index", "timestamp"):
        if key not in f:
            return [f"column {key!r} missing from the data"]
    n = len(f["index"])
    order = np.argsort(f["index"], kind="stable")
    index = f["index"][order]
    expected = np.arange(n)
    if not np.array_equal(index, expected):
        bad = int(np.flatnonzero(index != expected)[0])
        out.append(
            f"frame {bad}: index {int(index[bad])}, expected {bad} (indices must run 0..{n - 1} without gaps)"
        )
    total = int(ds.info.get("total_frames", n))
    if total != n:
        out.append(f"meta/info.json: total_frames {total}, the data has {n}")
    if int(ds.info.get("total_episodes", ds.num_episodes)) != ds.num_episodes:
        out.append(
            f"meta/info.json: total_episodes {ds.info.get('total_episodes')}, meta/episodes has {ds.num_episodes}"
        )
    ep = ds.episodes
    for i in range(ds.num_episodes):
        e = int(ep["episode_index"][i])
        start, stop, length = (
            int(ep["dataset_from_index"][i]),
            int(ep["dataset_to_index"][i]),
            int(ep["length"][i]),
        )
        if stop - start != length:
            out.append(f"episode {e}: length {length} but its frames run {start}..{stop - 1}")
        rows = np.flatnonzero(f["episode_index"] == e)
        if len(rows) != length:
            out.append(f"episode {e}: the episodes table says {length} frames, the data has {len(rows)}")
            continue
        if len(rows) and (rows[0] != start or rows[-1] != stop - 1 or np.any(np.diff(rows) != 1)):
            out.append(f"episode {e}: its frames are not one contiguous block at {start}..{stop - 1}")
            continue
        frame_index = f["frame_index"][rows]
        wrong = np.flatnonzero(frame_index != np.arange(length))
        if len(wrong):
            out.append(
                f"episode {e}, frame {int(wrong[0])}: frame_index {int(frame_index[wrong[0]])}, expected {int(wrong[0])}"
            )
        ts = f["timestamp"][rows].astype(float)
        off = np.flatnonzero(np.abs(ts - frame_index / ds.fps) > TOLERANCE_S)
        if len(off):
            k = int(off[0])
            out.append(
                f"episode {e}, frame {k}: timestamp {ts[k]:.6f}, expected frame_index / fps = {frame_index[k] / ds.fps:.6f}"
            )
    return out


def _stats(ds: Dataset) -> list[str]:
    path = ds.root / "meta" / "stats.json"
    if not path.is_file():
        return ["meta/stats.json missing"]
    try:
        stats = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        return [f"meta/stats.json: not valid JSON ({exc})"]
    out = []
    for name, s in stats.items():
        # lerobot's own tools keep these bookkeeping columns' stats from the source
        # dataset on split/filter (dataset_tools.recompute_stats skips them too).
        if name in LEROBOT_META_KEYS or name not in ds.frames or ds.frames[name].dtype == object:
            continue
        data = ds.frames[name].astype(float).reshape(len(ds.frames[name]), -1)
        for key, value in (("min", data.min(axis=0)), ("max", data.max(axis=0)), ("mean", data.mean(axis=0))):
            if key not in s:
                continue
            stored = np.asarray(s[key], float).reshape(-1)
            if stored.shape != value.shape:
                out.append(f"meta/stats.json: {name}.{key} has {stored.size} values, the data {value.size}")
                break
            scale = np.maximum(np.abs(value), 1.0)
            if np.any(np.abs(stored - value) > 1e-3 * scale):
                j = int(np.argmax(np.abs(stored - value) / scale))
                out.append(
                    f"meta/stats.json: {name}.{key}[{j}] is {stored[j]:.6g}, the data gives {value[j]:.6g}"
                )
                break
    return out


def _branches(ds: Dataset) -> list[str]:
    action = stage_frames(ds).discrete
    if action is None:
        return []
    sizes = stages.get(ds.stage).branches if ds.stage in stages.names() else None
    if sizes is None or len(sizes) != action.shape[1]:
        return (
            []
            if action.min() >= 0
            else [f"frame {int(np.argmin(action.min(axis=1)))}: negative discrete action"]
        )
    bad = (action < 0) | (action >= np.array(sizes))
    if not bad.any():
        return []
    rows, cols = np.nonzero(bad)
    out = []
    for r, c in list(zip(rows, cols))[:10]:
        e, k = int(ds.frames["episode_index"][r]), int(ds.frames["frame_index"][r])
        out.append(
            f"episode {e}, frame {k}: action branch {c} is {int(action[r, c])}, outside 0..{sizes[c] - 1}"
        )
    if len(rows) > 10:
        out.append(f"... and {len(rows) - 10} more actions outside their branch sizes")
    return out


def _vrdemo(ds: Dataset) -> list[str]:
    if not ds.manifest:
        return []
    out = []
    recorded = ds.manifest.get("files")
    if recorded:
        actual = file_hashes(ds.root)
        for rel, digest in sorted(recorded.items()):
            if rel not in actual:
                out.append(f"{rel}: listed in the manifest but missing")
            elif actual[rel] != digest:
                out.append(f"{rel}: sha256 differs from the manifest (the file changed after it was written)")
        for rel in sorted(set(actual) - set(recorded)):
            out.append(f"{rel}: not in the manifest (added after the version was written)")
    if ds.vrdemo_episodes and len(ds.vrdemo_episodes) != ds.num_episodes:
        out.append(
            f"meta/vrdemo_episodes.jsonl: {len(ds.vrdemo_episodes)} lines for {ds.num_episodes} episodes"
        )
    return out


__all__ = ["DatasetError", "validate"]

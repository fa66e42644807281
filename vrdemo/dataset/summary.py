"""`vrdemo inspect`: what a dataset holds, in one screen (or as JSON)."""

from __future__ import annotations

from collections import Counter, defaultdict
from typing import Any

import numpy as np

from vrdemo.dataset.loading import Dataset, stage_frames
from vrdemo.store.manifest import Manifest, ManifestError

BRANCH_VALUES = ("keep", "increase", "decrease")


def _names(ds: Dataset, key: str, width: int) -> list[str]:
    names = ds.features.get(key, {}).get("names")
    if isinstance(names, dict):  # lerobot also allows {"axes": [...]}
        names = next(iter(names.values()), None)
    return list(names) if names and len(names) == width else [f"{key}[{i}]" for i in range(width)]


def summarize(ds: Dataset) -> dict:
    """The inspect summary as plain data (what --json prints)."""
    frames = ds.frames
    lengths = ds.episodes.get("length", np.array([]))
    task_index = frames.get("task_index")
    per_episode_task = []
    for e in range(ds.num_episodes):
        s = ds.episode_slice(int(ds.episodes["episode_index"][e]))
        per_episode_task.append(
            ds.tasks[int(task_index[s.start])] if task_index is not None and s.stop > s.start else ""
        )
    summary: dict = {
        "path": str(ds.root),
        "stage": ds.stage,
        "version": ds.root.name,
        "format": ds.info.get("codebase_version"),
        "robot_type": ds.info.get("robot_type"),
        "layout": ds.layout if ds.manifest else None,  # vrdemo's feature layout (store/lerobot_io.py)
        "fps": ds.fps,
        "episodes": ds.num_episodes,
        "frames": ds.num_frames,
        "duration_s": ds.num_frames / ds.fps if ds.fps else 0.0,
        "episode_length": {
            "min": int(lengths.min()),
            "mean": float(lengths.mean()),
            "max": int(lengths.max()),
        }
        if len(lengths)
        else {},
        "tasks": dict(Counter(per_episode_task)),
    }
    summary["success"] = _success(ds, per_episode_task)
    summary["actions"] = _actions(ds)
    summary["tracking"] = _tracking(ds)
    summary["lineage"] = _lineage(ds)
    return summary


def _success(ds: Dataset, tasks: list[str]) -> dict:
    """Success per task and per object: vrdemo's per-episode records, else next.success."""
    outcome = None
    if ds.vrdemo_episodes and len(ds.vrdemo_episodes) == ds.num_episodes:
        outcome = [bool(m.get("replay_success")) for m in ds.vrdemo_episodes]
        objects = [m.get("object") or "" for m in ds.vrdemo_episodes]
    elif "next.success" in ds.frames:
        outcome = [
            bool(np.any(ds.frames["next.success"][ds.episode_slice(int(e))]))
            for e in ds.episodes["episode_index"]
        ]
        objects = [""] * len(outcome)
    if outcome is None:
        return {}
    out: dict[str, dict] = {"overall": {"episodes": len(outcome), "successes": int(sum(outcome))}}
    for label, keys in (("by_task", tasks), ("by_object", objects)):
        groups: dict[str, list[bool]] = defaultdict(list)
        for key, ok in zip(keys, outcome):
            if key:
                groups[key].append(ok)
        out[label] = {k: {"episodes": len(v), "successes": int(sum(v))} for k, v in sorted(groups.items())}
    return out


def _actions(ds: Dataset) -> dict:
    read = stage_frames(ds)
    action = read.commands
    if action is None:
        return {}
    names = _names(ds, ds.discrete_key if read.discrete is not None else "action", action.shape[1])
    mask = ds.frames.get("agent_control")
    if mask is not None:
        action = action[mask.astype(bool).reshape(-1)]
    if np.issubdtype(action.dtype, np.integer):
        branches = {}
        for j, name in enumerate(names):
            values = action[:, j]
            size = max(3, int(values.max()) + 1) if len(values) else 3
            counts = np.bincount(values, minlength=size)
            labels = BRANCH_VALUES if size == 3 else tuple(str(v) for v in range(size))
            branches[name] = {label: float(c / max(len(values), 1)) for label, c in zip(labels, counts)}
        idle = float(np.mean(np.all(action == 0, axis=1))) if len(action) else 0.0
        return {"kind": "discrete", "frames": int(len(action)), "branches": branches, "idle_ratio": idle}
    stats = {
        name: {
            "mean": float(action[:, j].mean()),
            "std": float(action[:, j].std()),
            "min": float(action[:, j].min()),
            "max": float(action[:, j].max()),
        }
        for j, name in enumerate(names)
    }
    return {"kind": "continuous", "frames": int(len(action)), "dimensions": stats}


def _tracking(ds: Dataset) -> dict:
    if not ds.vrdemo_episodes:
        return {}
    keys = ("held_decisions", "untracked_frames", "duplicate_frames", "reordered_frames", "clock_jumps")
    return {k: int(sum(m.get(k, 0) for m in ds.vrdemo_episodes)) for k in keys}


def _lineage(ds: Dataset) -> dict:
    if not ds.manifest:
        return {}
    try:
        m = Manifest.from_dict(ds.manifest)
    except ManifestError:
        return {}  # not ours: the dataset is summarised from its LeRobot metadata alone
    out: dict[str, Any] = {"created": m.created, "code_version": m.code_version, "fingerprint": m.fingerprint}
    if m.inputs:
        out["source_logs"] = len(m.inputs)
        out["source_examples"] = [i["file"] for i in m.inputs[:3]]
    if m.parents:  # derived from other versions (augment, an edit), not ingested from logs
        out["operation"] = m.operation
        out["parents"] = m.parents
    params = m.parameters
    if params:
        out["parameters"] = {k: params[k] for k in ("clock_jump", "drop_failed") if k in params}
        ctl = params.get("controller")
        if ctl:
            out["parameters"]["controller"] = ctl
        cal = params.get("retarget", {}).get("calibration")
        if cal:
            out["parameters"]["calibration"] = cal
    return out


def render(summary: dict, console) -> None:
    """Rich tables of a summary."""
    from rich.table import Table

    head = Table(title=f"{summary['path']}", show_header=False)
    head.add_column("key", style="bold")
    head.add_column("value")
    length = summary.get("episode_length") or {}
    rows = [
        (
            "stage / version",
            f"{summary.get('stage') or 'unknown'} / {summary['version']}  (LeRobot {summary['format']}, robot {summary.get('robot_type')}"
            + (f", vrdemo layout {summary['layout']})" if summary.get("layout") else ")"),
        ),
        (
            "episodes / frames",
            f"{summary['episodes']} / {summary['frames']:,}  ({summary['duration_s']:.1f} s at {summary['fps']} fps)",
        ),
        (
            "episode length",
            f"{length.get('min')}–{length.get('max')} frames (mean {length.get('mean', 0):.0f})"
            if length
            else "-",
        ),
        ("tasks", ", ".join(f"{t} ×{n}" for t, n in summary["tasks"].items()) or "-"),
    ]
    success = summary.get("success") or {}
    if success:
        o = success["overall"]
        rows.append(
            ("success", f"{o['successes']}/{o['episodes']} ({o['successes'] / max(o['episodes'], 1):.0%})")
        )
        for label in ("by_task", "by_object"):
            groups = success.get(label) or {}
            if groups:
                rows.append(
                    (
                        f"  {label.replace('_', ' ')}",
                        ", ".join(f"{k} {v['successes']}/{v['episodes']}" for k, v in groups.items()),
                    )
                )
    tracking = summary.get("tracking") or {}
    if tracking:
        rows.append(("tracking loss", ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in tracking.items())))
    lineage = summary.get("lineage") or {}
    if lineage:
        src = (
            f"{lineage.get('source_logs', '?')} logs (e.g. {', '.join(lineage.get('source_examples', []))})"
            if "source_logs" in lineage
            else ""
        )
        op = (
            f"{lineage['operation']} of {', '.join(lineage.get('parents', []))}"
            if "operation" in lineage
            else ""
        )
        rows.append(
            (
                "lineage",
                "; ".join(
                    x
                    for x in (
                        src,
                        op,
                        f"created {lineage.get('created')}, vrdemo {lineage.get('code_version')}",
                    )
                    if x
                ),
            )
        )
        if lineage.get("parameters"):
            rows.append(("  parameters", ", ".join(f"{k}={v}" for k, v in lineage["parameters"].items())))
    for k, v in rows:
        head.add_row(k, v)
    console.print(head)
    actions = summary.get("actions") or {}
    if actions.get("kind") == "discrete":
        table = Table(
            title=f"actions ({actions['frames']:,} agent-controlled frames; idle, all branches keep: {actions['idle_ratio']:.0%})"
        )
        table.add_column("branch")
        labels = list(next(iter(actions["branches"].values())).keys())
        for label in labels:
            table.add_column(label, justify="right")
        for name, shares in actions["branches"].items():
            table.add_row(name, *[f"{shares.get(label, 0):.0%}" for label in labels])
        console.print(table)
    elif actions.get("kind") == "continuous":
        table = Table(title=f"actions (continuous, {actions['frames']:,} frames)")
        for column in ("dimension", "mean", "std", "min", "max"):
            table.add_column(column, justify="left" if column == "dimension" else "right")
        for name, s in actions["dimensions"].items():
            table.add_row(name, *(f"{s[k]:.3g}" for k in ("mean", "std", "min", "max")))
        console.print(table)

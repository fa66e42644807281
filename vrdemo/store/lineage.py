"""`vrdemo versions`: every dataset and checkpoint version of a stage, with its parents.

Every version's manifest is read as a `Manifest` (store.manifest), old ones included: its
operation, its parents, and the raw logs at the root of its lineage.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from vrdemo.paths import dataset_store, policy_store
from vrdemo.store.manifest import ManifestError, read
from vrdemo.store.versions import versions


@dataclass
class VersionInfo:
    kind: str  # dataset | checkpoint
    path: Path
    created: str
    size_bytes: int
    parents: list[str]
    summary: str


def _size(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def describe_version(kind: str, version: Path) -> VersionInfo:
    try:
        m = read(version)
    except ManifestError:
        return VersionInfo(kind, version, "?", _size(version), [], "manifest unreadable")
    if m is None:
        return VersionInfo(kind, version, "?", _size(version), [], "no manifest")
    episodes = "?" if m.episodes is None else m.episodes
    successes = "?" if m.replay_successes is None else m.replay_successes
    if m.kind == "checkpoint":
        parents = m.parents
        summary = m.summary or f"{m.details.get('algorithm', 'policy')}: {m.details.get('steps', '?')} steps"
    elif m.operation == "ingest":
        folders = sorted({str(Path(i["file"]).parent) for i in m.inputs})
        parents = [f"{len(m.inputs)} raw logs in {', '.join(folders)}"] if m.inputs else []
        summary = f"ingest: {episodes} episodes, {successes} replayed successfully"
    else:
        parents = m.parents
        generated = f" ({m.details['generated']} generated)" if "generated" in m.details else ""
        summary = f"{m.operation}: {episodes} episodes{generated}, {successes} successful"
    return VersionInfo(kind, version, m.created, _size(version), parents, summary)


def stage_versions(stage: str) -> list[VersionInfo]:
    out = [describe_version("dataset", v) for v in versions(dataset_store(stage))]
    out += [describe_version("checkpoint", v) for v in versions(policy_store(stage))]
    return out

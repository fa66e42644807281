"""`vrdemo versions`: every dataset and checkpoint version of a stage, with its parents.

Datasets keep their manifest in `meta/vrdemo_manifest.json`, checkpoints in
`vrdemo_manifest.json` at their root; both name what they came from (source logs,
parent versions, the dataset a policy learned from, the skill it used).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from vrdemo import jsonsafe
from vrdemo.paths import dataset_store, policy_store
from vrdemo.store.versions import MANIFEST, versions


@dataclass
class VersionInfo:
    kind: str  # dataset | checkpoint
    path: Path
    created: str
    size_bytes: int
    parents: list[str]
    summary: str


def _manifest(version: Path) -> dict:
    for path in (version / "meta" / MANIFEST, version / MANIFEST):
        if path.is_file():
            try:
                data = jsonsafe.loads(path.read_bytes())
            except jsonsafe.JSONInputError:
                return {"broken": True}
            return data if isinstance(data, dict) else {"broken": True}
    return {}


def _size(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def describe_version(kind: str, version: Path) -> VersionInfo:
    m = _manifest(version)
    if m.get("broken"):
        return VersionInfo(kind, version, "?", _size(version), [], "manifest unreadable")
    if kind == "dataset":
        if "operation" in m:
            parents = list(m.get("parents", []))
            generated = f" ({m['generated']} generated)" if "generated" in m else ""
            summary = f"{m['operation']}: {m.get('episodes', '?')} episodes{generated}, {m.get('replay_successes', '?')} successful"
        else:
            inputs = m.get("inputs", [])
            folders = sorted({str(Path(i["file"]).parent) for i in inputs})
            parents = [f"{len(inputs)} raw logs in {', '.join(folders)}"] if inputs else []
            summary = f"ingest: {m.get('episodes', '?')} episodes, {m.get('replay_successes', '?')} replayed successfully"
    else:
        parents = list(m.get("parents") or [p for p in (m.get("dataset"), m.get("skill")) if p])
        summary = m.get("summary") or f"{m.get('algorithm', 'policy')}: {m.get('steps', '?')} steps"
    return VersionInfo(kind, version, m.get("created", "?"), _size(version), parents, summary)


def stage_versions(stage: str) -> list[VersionInfo]:
    out = [describe_version("dataset", v) for v in versions(dataset_store(stage))]
    out += [describe_version("checkpoint", v) for v in versions(policy_store(stage))]
    return out

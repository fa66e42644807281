"""A version's manifest, typed, and the one way a new version is derived from its inputs.

Every version vrdemo writes (a dataset by `ingest`, `augment` or an edit; a policy by
training) says what it came from in the same fields: the operation, its parameters, the
parents (paths and fingerprints), the raw logs at the root of the lineage, and a
fingerprint of all that. `derive` is the sequence every writer follows: under the store's
lock, find the version with this fingerprint, else prepare the files and publish a new
version with its manifest written last.

On disk a manifest is one flat JSON object (`meta/vrdemo_manifest.json` for datasets,
beside LeRobot's files; `vrdemo_manifest.json` for policies): the fields below, then the
operation's own `details` at the same level, so readers of single keys keep working.
`manifest_version` 1 is this layout; a manifest without it (version 0) is read by
`Manifest.from_dict`, which infers the operation (ingest wrote none) and finds a policy's
parameters under `config` and its parents under `dataset` and `skill`.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from vrdemo import jsonsafe
from vrdemo.store.versions import MANIFEST, build_version, find_fingerprint, store_lock, write_manifest

MANIFEST_VERSION = 1
DATASET_OPERATIONS = ("ingest", "augment", "filter", "merge", "split", "trim", "convert")
POLICY_OPERATIONS = ("train",)
# The typed fields' keys on disk; everything else in the object is the operation's details.
_CORE = (
    "manifest_version",
    "fingerprint",
    "operation",
    "stage",
    "created",
    "code_version",
    "parameters",
    "parents",
    "parent_fingerprints",
    "inputs",
    "layout",
    "episodes",
    "replay_successes",
    "summary",
    "files",
)


class ManifestError(ValueError):
    """A manifest file that cannot be read as one."""


def fingerprint_of(payload: dict) -> str:
    """The fingerprint of a version's inputs and parameters: sha256 of their canonical JSON."""
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def utc_now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


@dataclass
class Manifest:
    """What a version came from. `details` holds what only its operation records (ingest's
    counts and warnings, augment's acceptance, a policy's steps and evaluation)."""

    operation: str
    fingerprint: str
    stage: str | None
    parameters: dict[str, Any]
    code_version: str | None = None
    parents: list[str] = field(default_factory=list)  # paths of the versions it was derived from
    parent_fingerprints: list[str | None] = field(default_factory=list)
    inputs: list[dict] = field(default_factory=list)  # the raw logs at the lineage's root
    layout: int | None = None  # a dataset's feature layout (store.lerobot_io.LAYOUT)
    episodes: int | None = None
    replay_successes: int | None = None
    summary: str | None = None
    created: str = field(default_factory=utc_now)
    details: dict[str, Any] = field(default_factory=dict)
    files: dict[str, str] = field(default_factory=dict)  # sha256 of every other file, set when written
    manifest_version: int = MANIFEST_VERSION

    def __post_init__(self) -> None:
        if self.operation not in DATASET_OPERATIONS + POLICY_OPERATIONS:
            raise ManifestError(f"unknown operation {self.operation!r}")
        clash = sorted(set(self.details) & set(_CORE))
        if clash:
            raise ManifestError(f"details may not hold the manifest's own fields: {clash}")

    @property
    def kind(self) -> str:
        return "checkpoint" if self.operation in POLICY_OPERATIONS else "dataset"

    @property
    def env_parameters(self) -> dict[str, Any]:
        """The env configs the dataset's episodes were replayed in (`hand_env`, `lift_env`):
        augment and convert record them as such, ingest inside its parameters."""
        recorded = self.details.get("env_parameters")
        return recorded if isinstance(recorded, dict) else self.parameters

    def get(self, key: str, default: Any = None) -> Any:
        """A field or a detail by its key on disk."""
        return self.to_dict().get(key, default)

    def to_dict(self) -> dict[str, Any]:
        core: dict[str, Any] = {
            "manifest_version": self.manifest_version,
            "fingerprint": self.fingerprint,
            "operation": self.operation,
            "stage": self.stage,
            "created": self.created,
            "code_version": self.code_version,
            "parameters": self.parameters,
            "parents": self.parents,
            "parent_fingerprints": self.parent_fingerprints,
            "inputs": self.inputs,
        }
        for key in ("layout", "episodes", "replay_successes", "summary"):
            if getattr(self, key) is not None:
                core[key] = getattr(self, key)
        out = {**core, **self.details}
        if self.files:
            out["files"] = self.files
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any], kind: str = "dataset") -> Manifest:
        """Any manifest vrdemo wrote, old ones included (see the module's docstring)."""
        if not isinstance(data.get("fingerprint"), str):
            raise ManifestError("not a vrdemo manifest (no fingerprint)")
        version = data.get("manifest_version", 0)
        operation = data.get("operation") or ("train" if kind == "checkpoint" else "ingest")
        parameters = data.get("parameters")
        if version == 0 and operation == "train":
            parameters = data.get("config")
        parents = data.get("parents")
        if parents is None:
            parents = (
                [p for p in (data.get("dataset"), data.get("skill")) if p] if operation == "train" else []
            )
        details = {k: v for k, v in data.items() if k not in _CORE}
        if version == 0 and operation == "train":
            details.pop("config", None)
        try:
            return cls(
                operation=operation,
                fingerprint=data["fingerprint"],
                stage=data.get("stage") or (data.get("config") or {}).get("stage"),
                parameters=parameters if isinstance(parameters, dict) else {},
                code_version=data.get("code_version"),
                parents=list(parents),
                parent_fingerprints=list(data.get("parent_fingerprints") or []),
                inputs=list(data.get("inputs") or []),
                layout=data.get("layout"),
                episodes=data.get("episodes"),
                replay_successes=data.get("replay_successes"),
                summary=data.get("summary"),
                created=data.get("created", "?"),
                details=details,
                files=dict(data.get("files") or {}),
                manifest_version=int(version),
            )
        except (TypeError, ValueError) as exc:
            raise ManifestError(str(exc)) from None


def manifest_file(version: Path, kind: str) -> Path:
    return version / "meta" / MANIFEST if kind == "dataset" else version / MANIFEST


def read(version: Path) -> Manifest | None:
    """The version's manifest; None where it has none. Raises ManifestError naming the file
    where one is there but unreadable."""
    for kind in ("dataset", "checkpoint"):
        path = manifest_file(version, kind)
        if path.is_file():
            try:
                data = jsonsafe.loads(path.read_bytes())
            except (OSError, jsonsafe.JSONInputError) as exc:
                raise ManifestError(f"{path}: {exc}") from None
            if not isinstance(data, dict):
                raise ManifestError(f"{path}: not a JSON object")
            try:
                return Manifest.from_dict(data, kind)
            except ManifestError as exc:
                raise ManifestError(f"{path}: {exc}") from None
    return None


def publish(root: Path, manifest: Manifest, write_files: Callable[[Path], None]) -> Path:
    """A new version of `root`: `write_files(folder)` fills a hidden folder, the manifest
    (with the sha256 of every file) is written last, and the folder is renamed into place."""

    def build(folder: Path) -> None:
        write_files(folder)
        write_manifest(folder, manifest.to_dict(), manifest_file(folder, manifest.kind))

    return build_version(root, build)


def derive(
    root: Path, fingerprint: str, prepare: Callable[[], tuple[Manifest, Callable[[Path], None]]]
) -> tuple[Path, bool]:
    """The version of `root` with this fingerprint, and True, if one exists; else the new one
    `prepare()` describes (its manifest, and what writes its files), and False. The store's
    lock is held throughout, so two identical derivations at once give one version."""
    with store_lock(root):
        existing = find_fingerprint(root, fingerprint)
        if existing is not None:
            return existing, True
        manifest, write_files = prepare()
        if manifest.fingerprint != fingerprint:
            raise ManifestError(
                f"{root}: prepared a manifest of fingerprint {manifest.fingerprint}, not {fingerprint}"
            )
        return publish(root, manifest, write_files), False

"""Versioned, immutable stores of datasets and checkpoints: `<root>/v1`, `<root>/v2`, ...

A version is built in a hidden folder beside its final place and renamed into
place in one step, so it appears whole or not at all; an interrupted build
leaves only a hidden `.building-*` folder, which the next build removes. Each
version carries a manifest with a fingerprint of its inputs and parameters;
building the same thing again finds the existing version instead of writing a
duplicate. Finished versions are made read-only.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import stat
import time
from pathlib import Path
from typing import Callable

VERSION = re.compile(r"^v(\d+)$")
MANIFEST = "vrdemo_manifest.json"
BUILDING_PREFIX = ".building-"


def versions(root: Path) -> list[Path]:
    """Existing versions, oldest first."""
    if not root.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in root.iterdir() if p.is_dir() and (m := VERSION.match(p.name))]
    return [p for _, p in sorted(found)]


def manifest_path(version: Path) -> Path:
    return version / "meta" / MANIFEST


def read_manifest(version: Path) -> dict:
    """A version's manifest: `meta/` for datasets (beside LeRobot's files), the root for checkpoints."""
    path = manifest_path(version)
    if not path.is_file():
        path = version / MANIFEST
    if not path.is_file():
        return {}
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return {}


def file_hashes(version: Path) -> dict[str, str]:
    """sha256 of every file of a version (paths relative to it), the manifest excepted."""
    out = {}
    for path in sorted(version.rglob("*")):
        if path.is_file() and path.name != MANIFEST:
            digest = hashlib.sha256()
            with open(path, "rb") as f:
                for block in iter(lambda: f.read(1 << 20), b""):
                    digest.update(block)
            out[path.relative_to(version).as_posix()] = digest.hexdigest()
    return out


def write_manifest(version: Path, manifest: dict) -> None:
    """Write the manifest last, with the hashes of every other file of the version."""
    data = dict(manifest, files=file_hashes(version))
    manifest_path(version).write_text(json.dumps(data, indent=1))


def find_fingerprint(root: Path, fingerprint: str) -> Path | None:
    for version in versions(root):
        if read_manifest(version).get("fingerprint") == fingerprint:
            return version
    return None


def clean_interrupted(root: Path) -> list[Path]:
    """Remove what interrupted builds left (their processes are gone)."""
    removed: list[Path] = []
    if not root.is_dir():
        return removed
    for p in root.iterdir():
        if p.name.startswith(BUILDING_PREFIX):
            pid = p.name[len(BUILDING_PREFIX) :].split("-")[0]
            if pid.isdigit() and _alive(int(pid)) and int(pid) != os.getpid():
                continue
            _make_writable(p)
            shutil.rmtree(p, ignore_errors=True)
            removed.append(p)
    return removed


def build_version(root: Path, build: Callable[[Path], None]) -> Path:
    """Run `build(folder)` on a fresh hidden folder, then rename it to the next vN."""
    root.mkdir(parents=True, exist_ok=True)
    clean_interrupted(root)
    aside = root / f"{BUILDING_PREFIX}{os.getpid()}-{time.time_ns()}"
    try:
        build(aside)
        while True:
            existing = versions(root)
            number = int(existing[-1].name[1:]) + 1 if existing else 1  # versions() matched ^v(\d+)$
            final = root / f"v{number}"
            try:
                os.rename(aside, final)  # fails if another build took vN first
                break
            except OSError:
                if not final.exists():
                    raise
    except BaseException:
        _make_writable(aside)
        shutil.rmtree(aside, ignore_errors=True)
        raise
    _make_read_only(final)
    return final


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _make_read_only(folder: Path) -> None:
    for path in folder.rglob("*"):
        if path.is_file():
            path.chmod(path.stat().st_mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))


def _make_writable(folder: Path) -> None:
    if not folder.exists():
        return
    for path in [folder, *folder.rglob("*")]:
        try:
            path.chmod(path.stat().st_mode | stat.S_IWUSR)
        except OSError:
            pass

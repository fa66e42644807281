"""Versioned, immutable stores of datasets and checkpoints: `<root>/v1`, `<root>/v2`, ...

A version is built in a hidden folder beside its final place and renamed into
place in one step, so it appears whole or not at all; an interrupted build
leaves only a hidden `.building-*` folder, which the next build removes. Each
version carries a manifest with a fingerprint of its inputs and parameters;
building the same thing again finds the existing version instead of writing a
duplicate. Finished versions are made read-only.

Builders of one store take its lock (`store_lock`, an exclusive flock on
`<root>/.lock`) around "find the version with this fingerprint, else build and
rename one into place", so two identical builds at once give one version and two
different ones give the next two. The manifest lists the sha256 of every other file
of the version; `manifest_problems` checks a version against it.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import os
import re
import shutil
import stat
import time
from pathlib import Path
from typing import Callable, Iterator

from vrdemo import jsonsafe

VERSION = re.compile(r"^v(\d+)$")
MANIFEST = "vrdemo_manifest.json"
BUILDING_PREFIX = ".building-"
LOCK_FILE = ".lock"
SHA256 = re.compile(r"^[0-9a-f]{64}$")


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
        data = jsonsafe.loads(path.read_bytes())
    except (OSError, jsonsafe.JSONInputError):
        return {}
    return data if isinstance(data, dict) else {}


def manifest_problems(version: Path) -> list[str]:
    """What is wrong with a dataset version's manifest (meta/), checked against its files; [] when it
    vouches for every file. A missing or unreadable manifest vouches for nothing: a problem."""
    path = manifest_path(version)
    rel = path.relative_to(version).as_posix()
    if not path.is_file():
        return [f"{rel}: missing (nothing vouches for this version's files)"]
    try:
        data = jsonsafe.loads(path.read_bytes())
    except jsonsafe.JSONInputError as exc:
        return [f"{rel}:{exc.line}: not valid JSON ({exc}); nothing vouches for this version's files"]
    files = data.get("files") if isinstance(data, dict) else None
    if not isinstance(data, dict) or not isinstance(data.get("fingerprint"), str):
        return [f"{rel}: not a vrdemo manifest (an object with a fingerprint and files)"]
    if not isinstance(files, dict) or not files:
        return [f"{rel}: lists no files (an object of path: sha256 is needed)"]
    bad = [name for name, digest in files.items() if not (isinstance(digest, str) and SHA256.match(digest))]
    if bad:
        return [f"{rel}: files: {bad[0]!r}: not a sha256 hex digest"]
    out = []
    actual = file_hashes(version)
    for name, digest in sorted(files.items()):
        if name not in actual:
            out.append(f"{name}: listed in the manifest but missing")
        elif actual[name] != digest:
            out.append(f"{name}: sha256 differs from the manifest (the file changed after it was written)")
    for name in sorted(set(actual) - set(files)):
        out.append(f"{name}: not in the manifest (added after the version was written)")
    return out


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


def write_manifest(version: Path, manifest: dict, path: Path | None = None) -> None:
    """Write the manifest last (at `path`, by default a dataset's place), with the hashes of every other file of the version."""
    data = dict(manifest, files=file_hashes(version))
    (path or manifest_path(version)).write_text(json.dumps(data, indent=1))


def find_fingerprint(root: Path, fingerprint: str) -> Path | None:
    for version in versions(root):
        if read_manifest(version).get("fingerprint") == fingerprint:
            return version
    return None


@contextlib.contextmanager
def store_lock(root: Path) -> Iterator[None]:
    """Hold the store's exclusive lock (blocking until another builder lets it go). A store that
    cannot be written (read-only) is taken unlocked: nobody can add a version to it."""
    root.mkdir(parents=True, exist_ok=True)
    try:
        fd = os.open(root / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        if exc.errno not in (errno.EACCES, errno.EPERM, errno.EROFS):
            raise
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing the file lets the lock go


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
    except BaseException as exc:
        if isinstance(exc, OSError) and exc.filename is None:
            exc.filename = str(aside)  # a library's write that names no file: the message names the store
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

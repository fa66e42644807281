"""Episodes flagged for removal, kept beside a dataset version (never inside it: versions are immutable).

`datasets/hand/v1` has its flags in `datasets/hand/v1.flags.json`:

    {"dataset": "/abs/path/datasets/hand/v1", "identity": "<manifest fingerprint or path>",
     "flags": {"3": {"reason": "the operator hesitated", "flagged": "2026-12-16T15:30:00Z"}}}

`vrdemo viz serve` writes them (aside, then renamed into place); `vrdemo edit filter
--flags FILE` drops the flagged episodes into a new version. A flag file names the version
it was made for; another version's is refused.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

from vrdemo import jsonsafe
from vrdemo.dataset.loading import Dataset, DatasetError

SUFFIX = ".flags.json"


def flags_path(ds: Dataset) -> Path:
    return ds.root.parent / f"{ds.root.name}{SUFFIX}"


def identity(ds: Dataset) -> str:
    """What a flag file is tied to: the version's fingerprint (vrdemo), else its resolved path."""
    return ds.manifest.get("fingerprint") or str(ds.root.resolve())


def read_flags(path: Path, ds: Dataset) -> dict[int, dict]:
    """The flags in `path` for `ds`: episode -> {reason, flagged}."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: no such flag file")
    try:
        data = jsonsafe.loads(path.read_bytes())
    except jsonsafe.JSONInputError as exc:
        raise DatasetError(
            f"{path}: not a flag file (not valid JSON: {exc.message}, line {exc.line or '?'})"
        ) from None
    if not isinstance(data, dict) or not isinstance(data.get("flags"), dict) or "identity" not in data:
        raise DatasetError(
            f"{path}: not a flag file (expected an object with 'dataset', 'identity' and 'flags')"
        )
    if data["identity"] != identity(ds):
        raise DatasetError(
            f"{path}: these flags are for another version ({data.get('dataset')}), not {ds.root}; "
            "episode numbers differ between versions, so they cannot be applied here"
        )
    known = {int(e) for e in ds.episodes["episode_index"]}
    flags = {}
    for key, value in data["flags"].items():
        try:
            episode = int(key)
        except ValueError:
            raise DatasetError(f"{path}: flag {key!r} is not an episode number") from None
        if episode not in known:
            raise DatasetError(
                f"{path}: flags episode {episode}, which {ds.root} does not have (0..{ds.num_episodes - 1})"
            )
        flags[episode] = value if isinstance(value, dict) else {"reason": str(value)}
    return flags


def write_flags(path: Path, ds: Dataset, flags: dict[int, dict]) -> None:
    """Write the flag file aside and rename it into place."""
    data = {
        "dataset": str(ds.root),
        "identity": identity(ds),
        "flags": {str(e): flags[e] for e in sorted(flags)},
    }
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=1)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def flag(flags: dict[int, dict], episode: int, reason: str) -> dict[int, dict]:
    """`flags` with `episode` flagged for `reason`, or unflagged when the reason is empty."""
    out = dict(flags)
    if reason.strip():
        out[episode] = {
            "reason": reason.strip()[:500],
            "flagged": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
    else:
        out.pop(episode, None)
    return out

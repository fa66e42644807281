"""Datasets of vrdemo's older feature layout (1) for the tests: the same episodes as a version that
vrdemo writes now, written the way vrdemo wrote them before layout 2 (lerobot's writer, the same meta)."""

from __future__ import annotations

import shutil
from pathlib import Path

from vrdemo.dataset.edit import rewrite_frames
from vrdemo.dataset.loading import open_dataset, stage_frames
from vrdemo.store.lerobot_io import EPISODES_FILE, features
from vrdemo.store.versions import read_manifest, write_manifest


def write_layout1(version: Path, out: Path) -> Path:
    """`version` (layout 2) again at `out` in layout 1: the whole observation in `observation.state`, the
    discrete commands in `action`, the operator's command in `action.continuous`; a manifest without
    `layout`, as layout-1 versions have."""
    ds = open_dataset(version)
    read = stage_frames(ds)
    columns = {
        "observation.state": read.observation,
        "action": read.discrete,
        "action.continuous": read.continuous,
    }
    rewrite_frames(ds, out, features(ds.stage, layout=1), columns)
    shutil.copy(version / "meta" / EPISODES_FILE, out / "meta" / EPISODES_FILE)
    manifest = read_manifest(version)
    manifest.pop("layout", None)
    manifest.pop("files", None)
    manifest.update(schema=1, fingerprint=f"layout1-{manifest['fingerprint']}")
    write_manifest(out, manifest)
    return out

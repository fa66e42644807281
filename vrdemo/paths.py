"""Where vrdemo finds its models and writes its versioned stores.

The project folder holds `envs/` (MuJoCo models, read-only data), `datasets/`
(shipped samples and the dataset store) and `policies/` (stage configs and the
checkpoint store). `VRDEMO_HOME` moves the stores elsewhere; the models always
come from the project's `envs/` (or `VRDEMO_ASSETS`).
"""

from __future__ import annotations

import os
from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parent.parent


def assets_dir() -> Path:
    """The folder of MJCF models (`envs/`)."""
    return Path(os.environ.get("VRDEMO_ASSETS", PROJECT_ROOT / "envs"))


def store_root() -> Path:
    """Root of the versioned stores: `$VRDEMO_HOME`, else the project folder."""
    return Path(os.environ.get("VRDEMO_HOME", PROJECT_ROOT))


def dataset_store(stage: str) -> Path:
    return store_root() / "datasets" / stage


def policy_store(stage: str) -> Path:
    return store_root() / "policies" / stage


def samples_dir(name: str) -> Path:
    """Shipped raw logs: `hand` (the human-like operator's), `hand-scripted` (the scripted operator's) or `lift`."""
    return PROJECT_ROOT / "datasets" / "samples" / name

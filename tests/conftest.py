import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ["HF_HUB_OFFLINE"] = "1"


@pytest.fixture(autouse=True)
def temporary_store(tmp_path, monkeypatch):
    """Every test writes its datasets and checkpoints under a temporary store root."""
    monkeypatch.setenv("VRDEMO_HOME", str(tmp_path / "store"))
    return tmp_path / "store"

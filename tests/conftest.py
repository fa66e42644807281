import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ["HF_HUB_OFFLINE"] = "1"


@pytest.fixture(autouse=True)
def temporary_store(tmp_path, monkeypatch):
    """Every test writes its datasets and checkpoints under a temporary store root."""
    monkeypatch.setenv("VRDEMO_HOME", str(tmp_path / "store"))
    return tmp_path / "store"


@pytest.fixture(autouse=True, scope="session")
def one_torch_thread():
    """The test workers share 2 cores with MuJoCo's threads; torch's own pool only contends."""
    import torch

    torch.set_num_threads(1)

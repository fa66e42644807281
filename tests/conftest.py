import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ["HF_HUB_OFFLINE"] = "1"
# Two test workers share 2 cores, and MuJoCo's rollout pool busy-waits between steps: a pool of 2 threads in
# each worker, or one left open by a test, starves the other. A batch steps on one thread unless a test asks.
os.environ.setdefault("VRDEMO_SIM_THREADS", "1")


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


def pytest_runtest_setup(item):
    """A test marked `corpus` fails, saying where it looked, when the corpus of real hands is not found (tests/corpus.py)."""
    if item.get_closest_marker("corpus") is not None:
        from corpus import require_real_hands

        require_real_hands()


@pytest.fixture(scope="session")
def real_hands():
    """The folder of the corpus of real hands (tests/corpus.py); for tests marked `corpus`."""
    from corpus import require_real_hands

    return require_real_hands()


@pytest.fixture(scope="module")
def hand_demos(tmp_path_factory):
    """The scripted operator's 15 hand samples, ingested once per test module, as the trainer reads them."""
    from vrdemo.ingest.pipeline import ingest
    from vrdemo.paths import samples_dir
    from vrdemo.policies.demos import load_demos

    root = tmp_path_factory.mktemp("demos")
    return load_demos(ingest([samples_dir("hand-scripted")], out=root / "hand").version, "hand")

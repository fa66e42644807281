"""LeRobot's own tools on vrdemo's datasets, as a LeRobot user runs them: `lerobot-train` with ACT and
Diffusion Policy, and `lerobot-dataset-viz`, on datasets `vrdemo ingest` made from the shipped samples,
nothing converted by hand (docs/datasets.md, "Training LeRobot's policies on vrdemo data")."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from safetensors import safe_open

from vrdemo.ingest.pipeline import ingest
from vrdemo.paths import samples_dir
from vrdemo.store.lerobot_io import repo_id

pytestmark = pytest.mark.slow  # each lerobot command starts in ~20 s on 2 cores
BIN = Path(sys.executable).parent
# Small networks, so that a few steps take seconds on a CPU; the commands are otherwise the documented ones.
SMALL = {
    "act": [
        "--policy.dim_model=32",
        "--policy.n_heads=2",
        "--policy.dim_feedforward=64",
        "--policy.n_encoder_layers=1",
        "--policy.n_decoder_layers=1",
        "--policy.latent_dim=8",
        "--policy.chunk_size=10",
        "--policy.n_action_steps=10",
    ],
    "diffusion": [
        "--policy.down_dims=[32,64]",
        "--policy.diffusion_step_embed_dim=16",
        "--policy.num_inference_steps=4",
    ],
}


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    root = tmp_path_factory.mktemp("lerobot")
    return {stage: ingest([samples_dir(stage)], out=root / stage).version for stage in ("hand", "lift")}


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, HF_HUB_OFFLINE="1", WANDB_MODE="disabled")
    done = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return done


@pytest.mark.parametrize(("policy", "stage"), [("act", "hand"), ("diffusion", "lift")])
def test_lerobot_train_runs_to_a_checkpoint(datasets, tmp_path, policy, stage):
    out = tmp_path / f"{policy}_{stage}"
    _run(
        [
            str(BIN / "lerobot-train"),
            f"--policy.type={policy}",
            "--policy.device=cpu",
            "--policy.push_to_hub=false",
            f"--dataset.repo_id={repo_id(stage)}",
            f"--dataset.root={datasets[stage]}",
            f"--output_dir={out}",
            "--steps=2",
            "--batch_size=4",
            "--num_workers=0",
            "--save_freq=2",
            "--log_freq=1",
            "--wandb.enable=false",
            *SMALL[policy],
        ],
        tmp_path,
    )
    model = out / "checkpoints" / "000002" / "pretrained_model"
    config = json.loads((model / "config.json").read_text())
    assert config["type"] == policy and config["device"] == "cpu"
    info = json.loads((datasets[stage] / "meta" / "info.json").read_text())["features"]
    assert config["input_features"] == {
        "observation.state": {"type": "STATE", "shape": info["observation.state"]["shape"]},
        "observation.environment_state": {
            "type": "ENV",
            "shape": info["observation.environment_state"]["shape"],
        },
    }
    assert config["output_features"]["action"] == {"type": "ACTION", "shape": info["action"]["shape"]}
    with safe_open(model / "model.safetensors", "pt") as weights:
        names = list(weights.keys())
        assert len(names) > 10 and all(weights.get_tensor(n).numel() > 0 for n in names[:5])
    train = json.loads((model / "train_config.json").read_text())
    assert train["dataset"]["root"] == str(datasets[stage]) and train["steps"] == 2
    assert (out / "checkpoints" / "000002" / "training_state" / "training_step.json").is_file()


def test_lerobot_dataset_viz_saves_a_recording(datasets, tmp_path):
    _run(
        [
            str(BIN / "lerobot-dataset-viz"),
            f"--repo-id={repo_id('hand')}",
            f"--root={datasets['hand']}",
            "--episode-index=0",
            "--mode=local",
            "--save=1",
            f"--output-dir={tmp_path / 'viz'}",
            "--num-workers=0",
        ],
        tmp_path,
    )
    (recording,) = (tmp_path / "viz").glob("*.rrd")
    data = recording.read_bytes()
    assert data[:4] == b"RRF2" and len(data) > 10_000  # rerun's file format
    assert b"/action" in data and b"/state" in data  # the entities lerobot logs each frame

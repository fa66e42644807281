import subprocess
import sys

import pytest
from typer.testing import CliRunner

import vrdemo
from vrdemo.cli import app

runner = CliRunner()


def test_version():
    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0
    assert result.stdout.strip() == f"vrdemo {vrdemo.__version__}"


def test_help_lists_commands():
    result = runner.invoke(app, ["--help"])
    assert result.exit_code == 0
    for command in ("bench", "demo", "render"):
        assert command in result.stdout


def test_console_script_runs():
    out = subprocess.run(
        [sys.executable, "-m", "vrdemo.cli", "--version"], capture_output=True, text=True, check=True
    )
    assert "vrdemo" in out.stdout


def test_store_root_follows_vrdemo_home(temporary_store):
    from vrdemo.paths import dataset_store, policy_store

    assert dataset_store("hand") == temporary_store / "datasets" / "hand"
    assert policy_store("lift") == temporary_store / "policies" / "lift"


def test_bench_env_rejects_unknown_stage():
    result = runner.invoke(app, ["bench", "env", "--stage", "nope"])
    assert result.exit_code == 2
    assert "nope" in result.stdout


@pytest.mark.slow
def test_render_lift_writes_pictures(tmp_path):
    result = runner.invoke(app, ["render", "--stage", "lift", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.stdout
    for name in ("lift_zones.png", "lift_grasps.png", "lift_zone_schematic.png"):
        assert (tmp_path / name).stat().st_size > 10_000


def test_render_rejects_unknown_stage(tmp_path):
    result = runner.invoke(app, ["render", "--stage", "arm", "--out", str(tmp_path)])
    assert result.exit_code == 2
    assert "arm" in result.stdout


def test_ingest_and_synth_reject_unknown_stages(tmp_path):
    assert runner.invoke(app, ["ingest", str(tmp_path), "--stage", "arm"]).exit_code == 2
    assert runner.invoke(app, ["synth", "--stage", "arm", "--out", str(tmp_path)]).exit_code == 2
    result = runner.invoke(app, ["ingest", str(tmp_path)])
    assert result.exit_code == 2 and "no raw logs" in result.stdout


@pytest.mark.slow
def test_bench_train_times_the_config_it_is_given(temporary_store):
    from vrdemo.ingest.pipeline import ingest
    from vrdemo.paths import PROJECT_ROOT, samples_dir

    data = ingest([samples_dir("hand")]).version
    old = PROJECT_ROOT / "policies" / "hand-before-mlagents.yaml"
    args = ["bench", "train", "--no-sb3", "--updates", "1", "--envs", "8", "--dataset", str(data)]
    for extra, critic in (([], "critic separate"), (["--config", str(old)], "critic shared")):
        result = runner.invoke(app, args + extra)
        said = " ".join(result.stdout.split())
        assert result.exit_code == 0, result.stdout
        assert critic in said and "steps/s" in said and "loop / env =" in said
    lift = runner.invoke(app, args + ["--config", str(PROJECT_ROOT / "policies" / "lift.yaml")])
    assert lift.exit_code == 2 and "lift.yaml: a config for the lift stage, not hand" in " ".join(
        lift.stdout.split()
    )


@pytest.mark.slow
def test_bench_train_on_the_lift_says_where_the_time_goes(temporary_store, tmp_path):
    import torch

    from vrdemo.ingest.pipeline import ingest
    from vrdemo.paths import samples_dir
    from vrdemo.policies.checkpoint import save_policy
    from vrdemo.policies.config import NetworkConfig
    from vrdemo.policies.networks import PolicyNet

    data = ingest([samples_dir("lift")], stage="lift").version
    args = ["bench", "train", "--stage", "lift", "--updates", "1", "--envs", "4", "--dataset", str(data)]
    refused = runner.invoke(app, args)
    assert refused.exit_code == 2 and "--skill" in " ".join(refused.stdout.split())
    torch.manual_seed(0)
    skill = tmp_path / "hand.pt"
    save_policy(skill, PolicyNet(38, (3,) * 8, NetworkConfig(), 1), "hand", 38, {"note": "untrained"})
    config = tmp_path / "small-lift.yaml"
    config.write_text(
        "stage: lift\nnetwork: {hidden_units: 32, num_layers: 1, lstm: false, critic: shared}\n"
        "ppo: {buffer_size: 256, time_horizon: 32, batch_size: 64, num_epoch: 1}\n"
        "bc: {samples_per_update: 64}\n"
    )
    result = runner.invoke(app, args + ["--skill", str(skill), "--config", str(config)], terminal_width=200)
    said = " ".join(result.stdout.split())
    assert result.exit_code == 0, result.stdout
    for part in (
        "rollout: physics",
        "rollout: ik",
        "rollout: skill",
        "rollout: policy",
        "update: ppo",
        "update: bc",
    ):
        assert part in said, part
    assert "loop / env =" in said and "target >= 0.50" in said and "with the scripted grasp skill" in said

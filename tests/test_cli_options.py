"""The CLI package's shared options: --set through the typed config, list options in both forms, --stage as a
choice of the registered stages, `vrdemo config --show`, docs/config.md in step with the dataclasses, `python -m vrdemo.cli`."""

import subprocess
import sys
from pathlib import Path

import pytest
import typer
import yaml
from typer.testing import CliRunner

from vrdemo.cli import app
from vrdemo.config import ConfigError, load_yaml, override, replace
from vrdemo.paths import PROJECT_ROOT
from vrdemo.policies.config import TrainConfig, load_train_config

runner = CliRunner()
ROOT = typer.main.get_command(app)


def show(*args: str) -> dict:
    result = runner.invoke(app, ["config", "--show", *args])
    assert result.exit_code == 0, result.output
    return yaml.safe_load(result.stdout)


def parsed(path: str, args: list[str]) -> dict:
    """The values a command's options parse to (nothing runs)."""
    command = ROOT
    for name in path.split():
        command = command.commands[name]
    return command.make_context(path, list(args)).params


# ------------------------------------------------------------------ --set
def test_set_overrides_typed_values_and_leaves_the_rest():
    cfg = show(
        "--stage",
        "hand",
        "--set",
        "ppo.learning_rate=3e-4",
        "--set",
        "network.lstm=false",
        "--set",
        "max_steps=2_000",
    )
    base = load_yaml(TrainConfig, PROJECT_ROOT / "policies" / "hand.yaml")
    assert cfg["ppo"]["learning_rate"] == 3e-4 and isinstance(cfg["ppo"]["learning_rate"], float)
    assert cfg["network"]["lstm"] is False and cfg["max_steps"] == 2000
    assert cfg["ppo"]["batch_size"] == base.ppo.batch_size and cfg["gail"]["strength"] == base.gail.strength
    # one --set followed by several KEY=VALUE is the same
    assert (
        show("--stage", "hand", "--set", "ppo.learning_rate=3e-4", "network.lstm=false", "max_steps=2_000")
        == cfg
    )


@pytest.mark.parametrize(
    "args, named",
    [
        (
            ["--set", "ppo.learning_rat=1e-3"],
            ["ppo.learning_rat", "learning_rate"],
        ),  # unknown key, the near one suggested
        (["--set", "network.lstm=maybe"], ["network.lstm", "true or false"]),  # bad value for the key's type
        (["--set", "ppo.num_epoch=2.5"], ["ppo.num_epoch", "integer"]),
        (
            ["--set", "ppo.batch_size=20000"],
            ["ppo.batch_size", "batch_size <= buffer_size"],
        ),  # invalid after the override
        (["--set", "ppo=1"], ["ppo is a section"]),
        (["--set", "learning_rate"], ["KEY=VALUE"]),
    ],
)
def test_set_refuses_bad_keys_and_values_naming_the_key(args, named):
    result = runner.invoke(app, ["config", "--show", "--stage", "hand", *args])
    assert result.exit_code == 2
    for text in named:
        assert text in result.output


def test_each_override_is_validated_as_it_is_applied():
    base = TrainConfig()
    with pytest.raises(ConfigError, match="buffer_size"):
        override(base, "ppo.buffer_size", "64")  # 64 < batch_size 128: refused at once
    smaller = override(override(base, "ppo.batch_size", "32"), "ppo.buffer_size", "64")
    assert (smaller.ppo.batch_size, smaller.ppo.buffer_size) == (32, 64)
    assert base.ppo.buffer_size == 16000  # the original is never changed


def test_values_are_parsed_by_the_key_type():
    from vrdemo.envs.hand.config import HandEnvConfig
    from vrdemo.envs.lift.config import LiftEnvConfig
    from vrdemo.evaluation.experiment_sweep import SweepConfig

    assert override(HandEnvConfig(), "objects", "[cube, sphere]").objects == ["cube", "sphere"]
    assert override(LiftEnvConfig(), "initial_target", "[0.4, 0, 0.5]").initial_target == [0.4, 0.0, 0.5]
    assert (
        override(SweepConfig(base="x.yaml", grid={"seed": [1]}), "base", "null").base is None
    )  # an optional key
    assert override(TrainConfig(), "network.lstm", "no").network.lstm is False
    for cfg, key, text, message in (
        (HandEnvConfig(), "objects", "[pyramid]", "unknown object type"),
        (HandEnvConfig(), "friction", "high", "a number"),
        (LiftEnvConfig(), "initial_target", "[0.4, x]", "a number"),
    ):
        with pytest.raises(ConfigError, match=message):
            override(cfg, key, text)


def test_the_named_options_are_overrides_like_set(monkeypatch):
    """train's --steps/--envs/--seed/--algorithm/--bc-strength give the config the old hand-wired code gave, now validated."""
    import vrdemo.cli.train as train_module

    seen = []
    monkeypatch.setattr(train_module, "_run_training", lambda cfg, *rest: seen.append(cfg))
    args = [
        "train",
        "--stage",
        "hand",
        "--steps",
        "16384",
        "--envs",
        "16",
        "--seed",
        "3",
        "--algorithm",
        "ppo+bc",
        "--bc-strength",
        "0.2",
    ]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    old = replace(
        load_yaml(TrainConfig, PROJECT_ROOT / "policies" / "hand.yaml"),
        max_steps=16384,
        num_envs=16,
        seed=3,
        algorithm="ppo+bc",
    )
    old.bc.strength = 0.2  # what cli.py did
    assert seen[-1] == old
    assert (
        runner.invoke(app, [*args, "--set", "ppo.learning_rate=3e-4", "--set", "max_steps=100"]).exit_code
        == 0
    )
    assert (
        seen[-1].ppo.learning_rate == 3e-4 and seen[-1].max_steps == 100
    )  # --set comes after the named options
    for bad, name in ((["--steps", "-1"], "--steps -1"), (["--algorithm", "sac"], "--algorithm sac")):
        result = runner.invoke(app, ["train", "--stage", "hand", *bad])
        assert result.exit_code == 2 and name in result.output


def test_finetune_and_demo_configs_come_from_the_registry_default():
    assert load_train_config("lift").stage == "lift"
    assert (
        load_train_config(
            "lift", PROJECT_ROOT / "policies" / "lift-many-demos.yaml", [("max_steps", 5)]
        ).max_steps
        == 5
    )
    with pytest.raises(ConfigError, match="not lift"):
        load_train_config("lift", PROJECT_ROOT / "policies" / "hand.yaml")
    with pytest.raises(ConfigError, match="not found"):
        load_train_config("hand", PROJECT_ROOT / "policies" / "absent.yaml")


def test_ingest_and_augment_take_set(tmp_path):
    result = runner.invoke(app, ["augment", str(tmp_path), "--set", "attempts=0"])
    assert (
        result.exit_code == 2
        and "--set attempts=0" in result.output
        and "attempts must be at least 1" in result.output
    )
    result = runner.invoke(app, ["ingest", str(tmp_path), "--set", "clock_jump=-1"])
    assert result.exit_code == 2 and "clock_jump must be positive" in result.output
    result = runner.invoke(app, ["ingest", str(tmp_path), "--set", "retarget.nope=1"])
    assert result.exit_code == 2 and "retarget.nope" in result.output
    result = runner.invoke(app, ["record", "--set", "clock_jump=0"])  # refused before any server starts
    assert result.exit_code == 2 and "clock_jump must be positive" in result.output


# ------------------------------------------------------------------ list options
@pytest.mark.parametrize(
    "path, fixed, option, values, key, expected",
    [
        ("eval", ["--policy", "p"], "--seeds", ["1241", "824", "3567"], "seeds", [1241, 824, 3567]),
        ("eval", ["--policy", "p"], "--objects", ["cube", "novel"], "objects", ["cube", "novel"]),
        ("edit filter", ["datasets/hand/v1"], "--episode", ["0", "3", "7"], "episode", [0, 3, 7]),
        ("edit filter", ["datasets/hand/v1"], "--task", ["top", "side"], "task", ["top", "side"]),
        ("experiment table1", [], "--only", ["PPO", "PPO+BC"], "only", ["PPO", "PPO+BC"]),
    ],
)
def test_list_options_take_values_both_ways(path, fixed, option, values, key, expected):
    spread = parsed(path, [*fixed, option, *values])
    repeated = parsed(path, [*fixed, *[part for v in values for part in (option, v)]])
    assert spread[key] == repeated[key] == expected


def test_list_options_stop_at_the_next_option_and_leave_the_arguments():
    params = parsed(
        "edit filter", ["--task", "top", "side", "datasets/lift/v3", "--episode", "1", "2", "--success"]
    )
    assert params["task"] == ["top", "side"] and str(params["dataset"]) == "datasets/lift/v3"
    assert params["episode"] == [1, 2] and params["success"] is True
    # a list of numbers takes numbers only, so the argument after it stays an argument
    params = parsed("viz report", ["--episode", "1", "2", "datasets/hand/v1"])
    assert params["episode"] == [1, 2] and str(params["dataset"]) == "datasets/hand/v1"
    assert parsed("eval", ["--policy", "p", "--seeds=1241", "824"])["seeds"] == [1241, 824]
    params = parsed("ingest", ["--set", "clock_jump=1", "raw_logs/"])
    assert params["set_"] == ["clock_jump=1"] and params["inputs"] == [Path("raw_logs")]


# ------------------------------------------------------------------ --stage, config --show, docs/config.md
def test_stage_is_a_choice_of_the_registered_stages():
    from vrdemo.envs import stages

    for command in (["train"], ["eval", "--policy", "p"], ["versions"], ["bench", "env"], ["record"]):
        result = runner.invoke(app, [*command, "--stage", "arm"])
        assert result.exit_code == 2 and "arm" in result.stdout and ", ".join(stages.names()) in result.stdout
    assert (
        "<" + "|".join(stages.names()) + ">"
        in runner.invoke(app, ["train", "--help"], terminal_width=200).stdout
    )


def test_finetune_refuses_a_stage_without_a_skill():
    result = runner.invoke(app, ["finetune", "--stage", "hand", "--skill", "x.pt"])
    assert result.exit_code == 2 and "vrdemo train --stage hand" in result.output


def test_config_show_reads_a_file_or_a_stage(tmp_path):
    assert show("--stage", "lift")["stage"] == "lift"
    assert show(str(PROJECT_ROOT / "policies" / "lift-many-demos.yaml"))["pretrain"]["epochs"] == 20
    path = tmp_path / "augment.yaml"
    path.write_text("per_demo: 4\n")
    assert show("--kind", "augment", str(path), "--set", "seed=9") == {
        **show("--kind", "augment"),
        "per_demo": 4,
        "seed": 9,
    }
    assert show("--kind", "env", "--stage", "lift", "--set", "tasks=[top]")["tasks"] == ["top"]
    for args, message in (
        (["--kind", "augment", "--stage", "hand"], "--stage applies"),
        ([str(tmp_path / "absent.yaml")], "not found"),
        ([], None),
    ):
        result = runner.invoke(app, ["config", *(["--show"] if message else []), *args])
        assert result.exit_code == 2 and (message or "--show") in result.output


def test_docs_config_md_is_generated_from_the_dataclasses():
    from vrdemo.cli.config import reference_page

    text = (PROJECT_ROOT / "docs" / "config.md").read_text()
    assert text == reference_page(), (
        "docs/config.md is out of date: vrdemo config --reference > docs/config.md"
    )
    assert (
        "| `ppo.learning_rate` | `0.0001` |" in text and "| `retarget." in text and "| `per_demo` |" in text
    )


def test_python_dash_m_runs_the_cli(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "vrdemo.cli", "config", "--show", "--stage", "hand", "--set", "seed=7"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert out.returncode == 0, out.stderr
    assert yaml.safe_load(out.stdout)["seed"] == 7
    out = subprocess.run(
        [sys.executable, "-m", "vrdemo.cli", "train", "--set", "nope=1"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert out.returncode == 2 and "nope" in out.stdout

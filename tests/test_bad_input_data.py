"""Bad input and faults on the data path: nothing non-finite or malformed gets in, validate trusts
nothing it cannot check, concurrent builds of a store agree, and a refusing disk is a message."""

import errno
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from vrdemo.cli import app
from vrdemo.config import ConfigError
from vrdemo.dataset.validate import validate
from vrdemo.paths import samples_dir
from vrdemo.readers import LogError, read_log
from vrdemo.store.versions import manifest_path

runner = CliRunner()
HAND = samples_dir("hand")
LIFT = samples_dir("lift")
PROJECT = Path(__file__).resolve().parents[1]


def _lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def _write(path: Path, lines: list) -> Path:
    path.write_text("".join((x if isinstance(x, str) else json.dumps(x)) + "\n" for x in lines))
    return path


def _one_line_error(result, *needles: str) -> str:
    """The command failed with exit 2 and one `error:` line holding every needle; no traceback."""
    assert result.exit_code == 2, result.stdout
    assert "Traceback" not in result.stdout and isinstance(result.exception, SystemExit), result.exception
    errors = [line for line in result.stdout.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, result.stdout
    for needle in needles:
        assert needle in errors[0], result.stdout
    return errors[0]


# ------------------------------------------------------------------ the lift stage's and session logs


@pytest.mark.parametrize(
    "case, expect",
    [
        ("boolean_pose", r":4: pose must be a number, got True"),
        ("boolean_trigger", r":3: trigger must be a number, got False"),
        ("huge_number", r":2: invalid JSON: a number beyond a double's range"),
        ("deep_nesting", r":5: invalid JSON: nested more than 64 levels deep"),
        ("version_true", r":1: unknown format version True"),
        ("infinite_calibration", r":1: invalid JSON: a number beyond a double's range"),
    ],
)
def test_controller_logs_refuse_what_hand_logs_refuse(tmp_path, case, expect):
    header, *frames = _lines(LIFT / "lift_top_00.jsonl")
    path = tmp_path / "lift.jsonl"
    if case == "boolean_pose":
        frames[2]["pose"][1] = True
    elif case == "boolean_trigger":
        frames[1]["trigger"] = False
    elif case == "huge_number":
        frames[0] = json.dumps(frames[0]).replace('"t": ', '"t": 1e999, "x": ', 1)
    elif case == "deep_nesting":
        frames.insert(3, "[" * 50_000)
    elif case == "version_true":
        header["version"] = True
    elif case == "infinite_calibration":
        header = '{"calibration": {"spread": [-1e999, 1e999]}, ' + json.dumps(header)[1:]
    _write(path, [header, *frames])
    with pytest.raises(LogError, match=expect) as error:
        read_log(path)
    assert error.value.path == str(path)


@pytest.mark.parametrize(
    "case, expect",
    [
        ("deep_nesting", "nested more than 64 levels deep"),
        ("huge_number", "a number beyond a double's range"),
        ("version_true", "unknown format version True"),
        ("boolean_scene", None),
    ],
)
def test_logcat_sidecar_headers_are_read_strictly(tmp_path, case, expect):
    log = next(LIFT.glob("*.logcat"))
    shutil.copy(log, tmp_path / log.name)
    side = tmp_path / (log.stem + ".header.json")
    header = json.loads(log.with_name(log.stem + ".header.json").read_text())
    if case == "deep_nesting":
        side.write_text(json.dumps(header)[:-1] + ', "x": ' + "[" * 50_000 + "}")
    elif case == "huge_number":
        side.write_text(json.dumps(header)[:-1] + ', "x": 1e999}')
    elif case == "version_true":
        side.write_text(json.dumps(dict(header, version=True)))
    else:
        side.write_text(json.dumps(dict(header, scene=dict(header["scene"], mass=True))))
    if expect is None:  # the header reads; the scene's boolean is refused where the scene is built
        result = runner.invoke(app, ["ingest", str(tmp_path / log.name), "--out", str(tmp_path / "out")])
        _one_line_error(result, side.name.replace(".header.json", ""), "expected a number, got True")
        return
    with pytest.raises(LogError, match=expect) as error:
        read_log(tmp_path / log.name)
    assert error.value.path == str(side)


@pytest.mark.parametrize(
    "lines, expect",
    [
        ('{"marker": "episode_start", "t": 1e999}', "a number beyond a double's range"),
        ('{"marker": "episode_start", "scene": ' + "[" * 50_000, "nested more than 64 levels deep"),
        ('{"marker": "episode_start", "t": NaN}', "NaN is not a number"),
    ],
)
def test_session_log_markers_are_read_strictly(tmp_path, lines, expect):
    header, *frames = _lines(HAND / "hand_human_cube_00.jsonl")
    path = _write(tmp_path / "session.jsonl", [header, lines, *frames, {"marker": "episode_end"}])
    with pytest.raises(LogError, match=rf":2: invalid JSON: {expect}"):
        read_log(path)


def test_a_session_frame_with_a_boolean_joint_is_refused_at_its_line(tmp_path):
    header, *frames = _lines(HAND / "hand_human_cube_00.jsonl")
    frames[5]["joints"][0][2] = False
    path = _write(
        tmp_path / "session.jsonl",
        [header, {"marker": "episode_start", "episode": "a"}, *frames, {"marker": "episode_end"}],
    )
    with pytest.raises(LogError, match=r":8: joint 0 must be a number, got False"):
        read_log(path)


# ------------------------------------------------------------------ calibration files


@pytest.mark.parametrize(
    "value, expect",
    [(".inf", "finite numbers"), (".nan", "finite numbers"), ("true", "finite numbers")],
)
def test_calibration_files_hold_finite_numbers(tmp_path, value, expect):
    from vrdemo.ingest.calibration import CALIBRATION_FORMAT, load_calibration, read_feature_ranges

    (tmp_path / "ann.yaml").write_text(
        f"format: {CALIBRATION_FORMAT}\noperator: ann\nhand: right\nranges:\n  spread: [0.0, {value}]\n"
    )
    with pytest.raises(ConfigError, match=rf"ann.yaml: ranges: spread: .*{expect}"):
        load_calibration(tmp_path, "ann", "right")
    (tmp_path / "ranges.yaml").write_text(f"spread: [0.0, {value}]\n")
    with pytest.raises(ConfigError, match=rf"ranges.yaml: spread: expected \[low, high\], two {expect}"):
        read_feature_ranges(tmp_path / "ranges.yaml")
    (tmp_path / "tagged.yaml").write_text("spread: !!python/object/apply:os.system ['true']\n")
    with pytest.raises(ConfigError, match="tagged.yaml: not YAML"):
        read_feature_ranges(tmp_path / "tagged.yaml")


def test_a_config_float_is_finite():
    from vrdemo.config import from_dict
    from vrdemo.ingest.pipeline import IngestConfig

    with pytest.raises(ConfigError, match="clock_jump: expected a finite number, got inf"):
        from_dict(IngestConfig, {"clock_jump": float("inf")})


# ------------------------------------------------------------------ datasets: written and validated


@pytest.fixture(scope="module")
def hand_dataset(tmp_path_factory):
    """A one-episode hand dataset, ingested once for the module; tests copy it before damaging it."""
    from vrdemo.ingest.pipeline import ingest

    root = tmp_path_factory.mktemp("store")
    return ingest([HAND / "hand_human_cube_00.jsonl"], out=root / "hand").version


def _copy(version: Path, to: Path) -> Path:
    shutil.copytree(version, to)
    for path in [to, *to.rglob("*")]:
        path.chmod(path.stat().st_mode | 0o200)
    return to


def test_validate_needs_the_manifest_and_every_file_it_lists(hand_dataset, tmp_path):
    assert validate(hand_dataset) == []
    corrupt = _copy(hand_dataset, tmp_path / "corrupt")
    manifest_path(corrupt).write_text('{"files": {')
    assert any("vrdemo_manifest.json:1: not valid JSON" in p for p in validate(corrupt))
    result = runner.invoke(app, ["validate", str(corrupt)])
    assert result.exit_code == 1 and "not valid JSON" in result.stdout
    no_files = _copy(hand_dataset, tmp_path / "no_files")
    manifest_path(no_files).write_text('{"fingerprint": "x", "files": {}}')
    assert any("lists no files" in p for p in validate(no_files))
    edited = _copy(hand_dataset, tmp_path / "edited")
    episodes = edited / "meta" / "vrdemo_episodes.jsonl"
    episodes.write_text(episodes.read_text().replace('"operator": "', '"operator": "x'))
    assert "meta/vrdemo_episodes.jsonl: sha256 differs from the manifest" in "\n".join(validate(edited))
    manifest_path(edited).unlink()
    problems = validate(edited)
    assert any("vrdemo_manifest.json: missing" in p for p in problems), problems
    result = runner.invoke(app, ["validate", str(edited)])
    assert result.exit_code == 1 and "missing" in result.stdout
    bare = _copy(hand_dataset, tmp_path / "bare")  # vrdemo's features, none of its meta files
    manifest_path(bare).unlink()
    (bare / "meta" / "vrdemo_episodes.jsonl").unlink()
    assert any("vrdemo_manifest.json: missing" in p for p in validate(bare))


def test_validate_fails_a_dataset_holding_a_non_finite_value(hand_dataset, tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    bad = _copy(hand_dataset, tmp_path / "nan")
    data = next((bad / "data").rglob("*.parquet"))
    table = pq.read_table(data)
    values = np.array(table.column("action").to_pylist(), np.float32)
    values[7, 2] = np.nan
    column = pa.array(list(values), type=table.schema.field("action").type)
    pq.write_table(table.set_column(table.column_names.index("action"), "action", column), data)
    problems = validate(bad)
    assert "episode 0, frame 7: action is not finite (NaN or infinity), in 1 frame(s)" in problems


def test_ingest_writes_no_non_finite_value(tmp_path, temporary_store, monkeypatch):
    import vrdemo.ingest.hand as hand_ingest

    real = hand_ingest.replay_hand

    def poisoned(demos, env):
        episodes = real(demos, env)
        episodes[0].continuous[3, 1] = np.inf
        return episodes

    monkeypatch.setattr(hand_ingest, "replay_hand", poisoned)
    log = HAND / "hand_human_cube_00.jsonl"
    result = runner.invoke(app, ["ingest", str(log)])
    _one_line_error(result, str(log), "action would hold NaN or infinity", "nothing written")
    store = temporary_store / "datasets" / "hand"
    assert not store.exists() or not [p for p in store.iterdir() if p.name != ".lock"]


# ------------------------------------------------------------------ a refusing disk


def _fails_with(monkeypatch, error):
    import vrdemo.ingest.pipeline as pipeline

    real = pipeline.write_dataset

    def write_then_fail(root, *args, **kwargs):
        real(root, *args, **kwargs)
        error.filename = str(root / "data" / "chunk-000" / "file-000.parquet")
        raise error

    monkeypatch.setattr(pipeline, "write_dataset", write_then_fail)


@pytest.mark.parametrize(
    "error, words",
    [
        (OSError(errno.ENOSPC, "No space left on device"), "no space left on the device"),
        (PermissionError(errno.EACCES, "Permission denied"), "permission denied"),
        (OSError(errno.EROFS, "Read-only file system"), "on a read-only file system"),
    ],
)
def test_a_refusing_disk_is_a_message_and_leaves_nothing(
    tmp_path, temporary_store, monkeypatch, error, words
):
    first = runner.invoke(app, ["ingest", str(HAND / "hand_human_cube_00.jsonl")])
    assert first.exit_code == 0, first.stdout
    store = temporary_store / "datasets" / "hand"
    before = sorted(p.name for p in store.iterdir())
    _fails_with(monkeypatch, error)
    result = runner.invoke(app, ["ingest", str(HAND / "hand_human_cube_01.jsonl")])
    _one_line_error(result, f"{store}: {words}", "the version being written there was removed")
    assert sorted(p.name for p in store.iterdir()) == before  # v1 and the lock; no half version
    assert validate(store / "v1") == []


def test_a_store_path_that_is_a_file_is_a_message(tmp_path, monkeypatch):
    (tmp_path / "home").write_text("not a folder")
    monkeypatch.setenv("VRDEMO_HOME", str(tmp_path / "home"))
    result = runner.invoke(app, ["ingest", str(HAND / "hand_human_cube_00.jsonl")])
    _one_line_error(result, str(tmp_path / "home") + ": a file stands where a folder is needed")
    result = runner.invoke(
        app, ["ingest", str(HAND / "hand_human_cube_00.jsonl"), "--out", str(tmp_path / "home")]
    )
    _one_line_error(result, "home", "exists already")


def test_a_read_only_store_still_finds_its_versions(tmp_path, temporary_store, monkeypatch):
    log = str(HAND / "hand_human_cube_00.jsonl")
    assert runner.invoke(app, ["ingest", log]).exit_code == 0
    (temporary_store / "datasets" / "hand" / ".lock").unlink()
    real_open = os.open

    def read_only(path, flags, *args):
        if str(path).endswith(".lock"):
            raise OSError(errno.EROFS, "Read-only file system", str(path))
        return real_open(path, flags, *args)

    monkeypatch.setattr(os, "open", read_only)
    result = runner.invoke(app, ["ingest", log])
    assert result.exit_code == 0 and "already holds these logs" in result.stdout, result.stdout


# ------------------------------------------------------------------ the store lock, two real processes


def _ingest_process(logs: list[Path], home: Path) -> subprocess.Popen:
    env = dict(os.environ, VRDEMO_HOME=str(home), PYTHONPATH=str(PROJECT), MUJOCO_GL="egl")
    return subprocess.Popen(
        [sys.executable, "-m", "vrdemo.cli", "ingest", *map(str, logs)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def _versions_after(jobs: list[list[Path]], home: Path) -> list[dict]:
    processes = [_ingest_process(logs, home) for logs in jobs]
    for p in processes:
        out, _ = p.communicate(timeout=300)
        assert p.returncode == 0, out
    store = home / "datasets" / "hand"
    return [json.loads(manifest_path(v).read_text()) for v in sorted(store.glob("v*"))]


@pytest.mark.slow
def test_concurrent_identical_ingests_give_one_version(tmp_path):
    logs = [HAND / "hand_human_cube_00.jsonl"]
    manifests = _versions_after([logs, logs], tmp_path / "home")
    assert len(manifests) == 1


@pytest.mark.slow
def test_concurrent_different_ingests_give_two_versions(tmp_path):
    jobs = [[HAND / "hand_human_cube_00.jsonl"], [HAND / "hand_human_cube_01.jsonl"]]
    manifests = _versions_after(jobs, tmp_path / "home")
    assert len(manifests) == 2 and manifests[0]["fingerprint"] != manifests[1]["fingerprint"]
    assert sorted(p.name for p in (tmp_path / "home" / "datasets" / "hand").glob("v*")) == ["v1", "v2"]


# ------------------------------------------------------------------ policy files and training states


@pytest.fixture()
def policy_file(tmp_path):
    from vrdemo.policies.checkpoint import save_policy
    from vrdemo.policies.config import NetworkConfig
    from vrdemo.policies.networks import PolicyNet

    torch.manual_seed(0)
    save_policy(tmp_path / "hand.pt", PolicyNet(38, (3,) * 8, NetworkConfig(), 1), "hand", 38, {})
    return tmp_path / "hand.pt"


def _malformed(path: Path, change) -> Path:
    data = torch.load(path, weights_only=True)
    change(data)
    out = path.with_name("bad.pt")
    torch.save(data, out)
    return out


def _first_weight(data):
    name = next(iter(data["state_dict"]))
    data["state_dict"][name] = torch.zeros(3, 3, 3)


MALFORMED = {
    "network: 5": (lambda d: d.update(network=5), "network must be the network config as JSON text, got 5"),
    "missing key": (lambda d: d.pop("state_dict"), "'state_dict' missing"),
    "wrong shape": (_first_weight, "its weights do not fit its network"),
    "boolean size": (lambda d: d.update(obs_dim=True), "obs_dim must be a positive integer, got True"),
    "network not JSON": (lambda d: d.update(network="[" * 50_000), "network is not JSON"),
    "NaN weight": (
        lambda d: d["state_dict"][next(iter(d["state_dict"]))].fill_(float("nan")),
        "is not finite",
    ),
}


@pytest.mark.parametrize("case", list(MALFORMED))
def test_malformed_policy_files_are_one_line_refusals(policy_file, tmp_path, temporary_store, case):
    change, expect = MALFORMED[case]
    bad = _malformed(policy_file, change)
    result = runner.invoke(app, ["eval", "--policy", str(bad), "--episodes", "1", "--seeds", "1"])
    _one_line_error(result, str(bad), "malformed policy file", expect)
    result = runner.invoke(app, ["finetune", "--skill", str(bad), "--steps", "0"])
    _one_line_error(result, str(bad), "malformed policy file", expect)


def _run_folder(tmp_path: Path, config_text: str) -> Path:
    run = tmp_path / "run"
    run.mkdir()
    (run / "checkpoint.pt").write_bytes(b"")
    (run / "config.yaml").write_text(config_text)
    return run


def test_a_yaml_tag_in_a_runs_config_is_refused_on_resume(tmp_path, temporary_store):
    run = _run_folder(tmp_path, "train: !!python/object/apply:os.system ['echo owned > owned.txt']\n")
    result = runner.invoke(app, ["train", "--resume", str(run)])
    _one_line_error(result, "config.yaml", "not a run's config", "python/object")
    assert not Path("owned.txt").exists()
    (tmp_path / "b").mkdir()
    result = runner.invoke(app, ["train", "--resume", str(_run_folder(tmp_path / "b", "- 1\n- 2\n"))])
    _one_line_error(result, "config.yaml", "a mapping with its train: section")


@pytest.mark.parametrize(
    "change, expect",
    [
        (lambda s: s.update(net=5), "net must be a mapping, got 5"),
        (lambda s: s.pop("torch_rng"), "'torch_rng' missing"),
        (lambda s: s["train"].update(steps=True), "train.steps must be a count, got True"),
        (lambda s: s["net"].update({"extra.weight": torch.zeros(2)}), "it does not fit this run"),
    ],
)
def test_malformed_training_states_are_one_line_refusals_on_resume(tmp_path, temporary_store, change, expect):
    import yaml

    from vrdemo.config import to_dict
    from vrdemo.policies.checkpoint import load_training_state, save_training_state
    from vrdemo.policies.config import load_train_config
    from vrdemo.policies.trainer import Trainer

    options = ["--steps", "64", "--envs", "2", "--algorithm", "ppo"]
    config = load_train_config(
        "hand",
        None,
        [("max_steps", 64, "--steps"), ("num_envs", 2, "--envs"), ("algorithm", "ppo", "--algorithm")],
    )
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text(
        yaml.safe_dump({"train": to_dict(config), "dataset": None, "skill": None})
    )
    trainer = Trainer(config, None)  # the state a run saves at its first checkpoint
    try:
        trainer.save(run / "checkpoint.pt")
    finally:
        trainer.close()
    state = load_training_state(run / "checkpoint.pt")
    change(state)
    save_training_state(run / "checkpoint.pt", state)
    result = runner.invoke(app, ["train", "--resume", str(run), *options])
    _one_line_error(result, "checkpoint.pt", "malformed training state", expect)


FULL_DISK_AT_STATS = """
import errno, sys
import lerobot.datasets.io_utils as io_utils
real = io_utils.write_json
def write_json(data, path):
    if path.name == "stats.json":  # the disk fills while lerobot saves the first episode's stats
        raise OSError(errno.ENOSPC, "No space left on device")
    return real(data, path)
io_utils.write_json = write_json
from vrdemo.cli import run
sys.argv = ["vrdemo", "ingest", sys.argv[1]]
run()
"""


@pytest.mark.slow
def test_a_full_disk_in_lerobots_writer_leaves_no_folder_after_exit(tmp_path):
    """lerobot flushes buffered metadata when its writers are collected (at exit, after the
    traceback is gone): an abandoned build must not come back as a hidden folder then."""
    env = dict(os.environ, VRDEMO_HOME=str(tmp_path / "home"), PYTHONPATH=str(PROJECT), MUJOCO_GL="egl")
    out = subprocess.run(
        [sys.executable, "-c", FULL_DISK_AT_STATS, str(HAND / "hand_human_cube_00.jsonl")],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    store = tmp_path / "home" / "datasets" / "hand"
    assert out.returncode == 2, out.stdout + out.stderr
    assert f"error: {store}: no space left on the device" in out.stdout and "Traceback" not in out.stderr
    assert [p.name for p in store.iterdir()] == [".lock"]

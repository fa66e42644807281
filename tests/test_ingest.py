import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from vrdemo.cli import app
from vrdemo.envs.actions import apply_actions, discretize
from vrdemo.envs.commands import stick_actions
from vrdemo.ingest.controller import ControllerConfig, controller_targets, tracking_from_robot
from vrdemo.ingest.human_hand import joints_in_hand_frame, place
from vrdemo.ingest.pipeline import ingest
from vrdemo.ingest.resample import resample
from vrdemo.ingest.retarget import HandRetargeter, hand_features
from vrdemo.paths import PROJECT_ROOT, samples_dir
from vrdemo.readers import LogError, read_log
from vrdemo.readers.skeletons import SKELETONS, canonical_positions, from_canonical
from vrdemo.store.lerobot_io import load_dataset, read_episode_meta
from vrdemo.store.versions import versions

runner = CliRunner()
HAND = samples_dir("hand-scripted")
LIFT = samples_dir("lift")


def test_discretization_rule_by_hand():
    # a = 0 if |theta - tau| < nu * dt, else 1 if theta > tau, else 2 (nu * dt = 0.04 here)
    theta = np.array([0.10, 0.0, 0.05, -0.05, 0.039, -0.039, 0.04, -0.04])
    tau = np.zeros(8)
    assert discretize(theta, tau, 0.04).tolist() == [1, 0, 1, 2, 0, 0, 1, 2]
    # eq. (1): tau + d * step, clipped to the limits
    lo, hi = np.zeros(8), np.full(8, 0.06)
    new = apply_actions(np.full(8, 0.03), np.array([1, 0, 1, 2, 0, 0, 1, 2]), 0.04, lo, hi)
    np.testing.assert_allclose(new, [0.06, 0.03, 0.06, 0.0, 0.03, 0.03, 0.06, 0.0])
    # controller: per coordinate of d = controller - target, dead band of one step (5 mm)
    d = discretize(np.array([0.507, 0.496, 0.5]), np.array([0.5, 0.5, 0.5]), 0.005)
    assert d.tolist() == [1, 0, 0]


def test_retargeting_inverts_and_ignores_skeleton_and_pose():
    rng = np.random.default_rng(0)
    retargeter = HandRetargeter(calibration={"index_mcp": (0.1, 1.2)})
    theta = rng.uniform(retargeter.robot_lo, retargeter.robot_hi, (20, 8))
    theta[:, 1] = theta[:, 0]  # both spreads follow the one human spread
    features = retargeter.features(theta)
    rotation = np.repeat(np.array([[[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]]), 20, axis=0)
    joints = place(joints_in_hand_frame(features, "right"), rotation, rng.normal(size=(20, 3)))
    for skeleton in SKELETONS:
        coords = "unity" if skeleton == "ovr24" else "openxr"
        layout = from_canonical(joints, skeleton, coords)
        assert layout.shape[1] == len(SKELETONS[skeleton])
        back = canonical_positions(layout, skeleton, coords)
        np.testing.assert_allclose(retargeter.theta(hand_features(back, "right")), theta, atol=1e-9)
    left = joints_in_hand_frame(features, "left")
    np.testing.assert_allclose(retargeter.theta(hand_features(left, "left")), theta, atol=1e-9)


def test_controller_mapping_round_trip_and_stick():
    cfg = ControllerConfig(heading=0.3)
    origin, start = np.array([0.1, 1.0, -0.3]), np.array([0.42, 0.0, 0.48])
    targets = start + np.random.default_rng(1).normal(scale=0.1, size=(5, 3))
    np.testing.assert_allclose(
        controller_targets(tracking_from_robot(targets, origin, start, cfg), origin, start, cfg), targets
    )
    # moving the controller forward (-z in the tracking frame) moves the target forward (+x) at heading 0
    fwd = controller_targets(origin + [0, 0, -0.1], origin, start, ControllerConfig())
    np.testing.assert_allclose(fwd, start + [0.1, 0, 0], atol=1e-12)
    pitch, yaw = stick_actions(np.array([[0.0, 0.9], [0.0, -0.9], [-0.9, 0.0], [0.9, 0.2], [0.3, 0.3]]), 0.5)
    assert pitch.tolist() == [1, 2, 0, 0, 0] and yaw.tolist() == [0, 0, 1, 2, 0]


def test_every_sample_format_reads():
    skeletons = {read_log(p).header.skeleton for p in HAND.glob("*.jsonl")}
    assert skeletons == {"openxr26", "webxr25", "ovr24"}
    formats = {read_log(p).format for p in LIFT.glob("*") if not p.name.endswith(".header.json")}
    assert formats == {"vrdemo-jsonl", "oculus-reader-logcat"}


def test_logcat_without_device_time_uses_the_prefix(tmp_path):
    src = next(LIFT.glob("*.logcat"))
    lines = src.read_text().splitlines()
    # the older variant: no extra '&' fields; and one frame with two extra unknown fields
    old = [line.rsplit("&ts:", 1)[0] for line in lines]
    old[5] = old[5] + "&foo&bar:1"
    path = tmp_path / "old.logcat"
    path.write_text("\n".join(old) + "\n")
    shutil.copy(src.with_name(src.stem + ".header.json"), tmp_path / "old.header.json")
    log, new = read_log(path), read_log(src)
    assert len(log.stream.t) == len(new.stream.t)
    np.testing.assert_allclose(np.diff(log.stream.t), np.diff(new.stream.t), atol=0.0011)  # ms clock
    np.testing.assert_allclose(log.stream.position, new.stream.position)


def test_a_controller_stream_is_refused_for_a_stage_that_tracks_hands(tmp_path):
    """An oculus_reader stream holds controller frames; which stage takes those is the stage's
    (its operator_input), so the reader reads any stage's and ingest refuses the mismatch."""
    src = next(LIFT.glob("*.logcat"))
    shutil.copy(src, tmp_path / "x.logcat")
    header = json.loads(src.with_name(src.stem + ".header.json").read_text())
    (tmp_path / "x.header.json").write_text(json.dumps(dict(header, stage="hand")))
    log = read_log(tmp_path / "x.logcat")
    assert log.header.stage == "hand" and log.header.input == "controller"
    with pytest.raises(LogError, match="x.logcat.*the hand stage needs a hand-tracking log"):
        ingest([tmp_path / "x.logcat"], out=tmp_path / "store")


def test_resampling_holds_through_dropouts_and_closes_clock_jumps():
    t = np.array([0.0, 0.014, 0.028, 0.042, 0.056, 0.15, 0.164, 5.0, 5.014])
    tracked = np.array([True, True, True, False, True, True, True, True, True])
    out = resample(t, tracked, 0.02, decisions=None, clock_jump=0.5)
    assert out.counts["clock_jumps"] == 1 and out.counts["untracked"] == 1
    # decision times 0, 0.02, ... on the closed-up clock: the frame at 5.0 follows 0.164 by one interval
    assert (
        out.index[0] == 0 and out.index[1] == 1 and out.index[3] == 4
    )  # t=0.06 -> frame at 0.056 (0.042 untracked)
    assert out.held[5] and out.held[6]  # 0.10, 0.12: the last frame is 0.056, a dropout
    assert not out.held[8]  # 0.16: the frame at 0.15 is fresh


def _write(path: Path, lines: list) -> Path:
    path.write_text("".join((line if isinstance(line, str) else json.dumps(line)) + "\n" for line in lines))
    return path


def _sample_lines(name="hand_cube_00.jsonl"):
    return [json.loads(line) for line in (HAND / name).read_text().splitlines()]


@pytest.mark.parametrize(
    "case, expect",
    [
        ("empty", "empty file"),
        ("invalid_json", r":3: invalid JSON"),
        ("unknown_version", r":1: unknown format version 7"),
        ("missing_field", r":1: header: missing field 'scene'"),
        ("nan", r":2: invalid JSON: NaN is not a number"),
        ("infinite_calibration", r":1: invalid JSON: a number beyond a double's range"),
        ("deep_nesting", r":3: invalid JSON: nested more than 64 levels deep"),
        ("version_true", r":1: unknown format version True"),
        ("boolean_joint", r":5: joint 2 must be a number, got True"),
        ("boolean_time", r":4: t must be a number, got False"),
        (
            "boolean_calibration",
            r":1: header: calibration: spread: expected \[low, high\], two finite numbers",
        ),
        ("boolean_scene", r":1: header: the scene cannot be built: .*expected a number, got True"),
        ("not_unit", r":4: joint 3: quaternion is not unit length"),
        ("joint_count", r":2: frame has 24 joints; the .* skeleton the header declares has (25|26)"),
        ("backwards", r":30: timestamps go backwards"),
        ("bad_scene", r":1: header: the scene cannot be built: .*pyramid"),
        ("not_a_log", r":1: not a raw log"),
        ("binary", r"not a text file"),
        ("unsafe_name", r":1: header: operator '\.\./\.\./escape' is not a safe name"),
    ],
)
def test_bad_input_is_named_and_nothing_is_written(tmp_path, temporary_store, case, expect):
    lines = _sample_lines()
    header, frames = lines[0], lines[1:]
    path = tmp_path / "bad.jsonl"
    if case == "empty":
        path.write_text("")
    elif case == "invalid_json":
        _write(path, [header, frames[0], '{"t": 1.0, "joints": [[0, 0'] + frames[1:5])
    elif case == "infinite_calibration":
        spread = '"calibration": {"spread": [-1e999, 1e999]}, '
        _write(path, ["{" + spread + json.dumps(header)[1:]] + frames)
    elif case == "deep_nesting":
        _write(path, [header, frames[0], "[" * 50_000] + frames[1:])
    elif case == "version_true":
        _write(path, [dict(header, version=True)] + frames)
    elif case == "boolean_joint":
        frames[3]["joints"][2][0] = True
        _write(path, [header] + frames)
    elif case == "boolean_time":
        frames[2]["t"] = False
        _write(path, [header] + frames)
    elif case == "boolean_calibration":
        _write(path, [dict(header, calibration={"spread": [False, True]})] + frames)
    elif case == "boolean_scene":
        _write(path, [dict(header, scene=dict(header["scene"], mass=True))] + frames)
    elif case == "unknown_version":
        _write(path, [dict(header, version=7)] + frames)
    elif case == "missing_field":
        _write(path, [{k: v for k, v in header.items() if k != "scene"}] + frames)
    elif case == "nan":
        _write(path, [header, json.dumps(frames[0]).replace(str(frames[0]["t"]), "NaN", 1)] + frames[1:])
    elif case == "not_unit":
        frames[2]["joints"][3][3:] = [0.5, 0.5, 0.5, 0.9]
        _write(path, [header] + frames)
    elif case == "joint_count":
        frames[0]["joints"] = frames[0]["joints"][:24]
        _write(path, [header] + frames)
    elif case == "backwards":
        frames[28]["t"] = frames[0]["t"] - 1.0
        _write(path, [header] + frames)
    elif case == "bad_scene":
        _write(path, [dict(header, scene=dict(header["scene"], kind="pyramid"))] + frames)
    elif case == "not_a_log":
        path = tmp_path / "notes.txt"
        path.write_text("shopping list\nmilk\n")
    elif case == "binary":
        path = tmp_path / "blob.log"
        path.write_bytes(bytes(range(256)) * 10)
    elif case == "unsafe_name":
        _write(path, [dict(header, operator="../../escape")] + frames)
    result = runner.invoke(app, ["ingest", str(path)])
    assert result.exit_code == 2, result.stdout
    import re

    flat = result.stdout
    assert str(path.name) in flat and re.search(expect, flat), flat
    assert not (temporary_store / "datasets").exists() or not any((temporary_store / "datasets").rglob("v*"))
    assert not list(tmp_path.parent.rglob("escape*"))


def test_truncated_last_line_is_a_warning(tmp_path):
    text = (HAND / "hand_cube_00.jsonl").read_text()
    path = tmp_path / "cut.jsonl"
    path.write_text(text[: len(text) - 200])  # part of the last frame, no newline
    log = read_log(path)
    assert log.warnings and "truncated last line" in log.warnings[0]
    assert len(log.stream.t) == len(text.splitlines()) - 2


def test_mixed_stages_are_refused(tmp_path):
    shutil.copy(HAND / "hand_cube_00.jsonl", tmp_path)
    shutil.copy(LIFT / "lift_top_00.jsonl", tmp_path)
    with pytest.raises(LogError, match="mix stages"):
        ingest([tmp_path])


def test_duplicates_and_reordered_frames_are_handled(tmp_path):
    lines = _sample_lines()
    header, frames = lines[0], lines[1:]
    frames.insert(10, frames[9])  # a duplicate
    frames[20], frames[21] = frames[21], frames[20]  # arrived out of order
    path = _write(tmp_path / "messy.jsonl", [header] + frames)
    log = read_log(path)
    assert log.counts == {"duplicates": 1, "reordered": 1}
    assert np.all(np.diff(log.stream.t) > 0)
    clean = read_log(HAND / "hand_cube_00.jsonl")
    np.testing.assert_array_equal(log.stream.t, clean.stream.t)


def test_ingest_sample_is_versioned_idempotent_and_loads_with_lerobot(tmp_path, temporary_store):
    logs = tmp_path / "raw"
    logs.mkdir()
    for name in ("hand_cube_00.jsonl", "hand_sphere_01.jsonl", "hand_cylinder_02.jsonl"):
        shutil.copy(HAND / name, logs)
    report = ingest([logs])
    assert report.version == temporary_store / "datasets" / "hand" / "v1" and report.episodes == 3
    again = ingest([logs])
    assert again.reused and again.version == report.version
    assert versions(temporary_store / "datasets" / "hand") == [report.version]
    ds = load_dataset(report.version)
    assert ds.num_episodes == 3 and len(ds) == 3 * 80
    assert ds.meta.fps == 50
    frame = ds[81]
    assert frame["action.discrete"].dtype.is_floating_point is False and frame["action"].shape == (8,)
    assert frame["observation.state"].shape == (19,) and frame["observation.environment_state"].shape == (19,)
    assert abs(float(frame["timestamp"]) - 1 / 50) < 1e-6  # frame_index / fps
    # the frames equal what the replay produced
    from vrdemo.ingest.pipeline import IngestConfig, demonstrations
    from vrdemo.ingest.replay import replay_hand

    cfg = IngestConfig()
    episodes = replay_hand(
        demonstrations([read_log(p) for p in sorted(logs.iterdir())], "hand", cfg), cfg.hand_env
    )
    meta = read_episode_meta(report.version)
    by_file = {m["source_file"]: m["episode_index"] for m in meta}
    for ep in episodes:
        index = by_file[ep.demo.log.path.name]
        rows = [ds[index * 80 + k] for k in (0, 40, 79)]
        for row, k in zip(rows, (0, 40, 79)):
            state = np.concatenate(
                [row["observation.state"].numpy(), row["observation.environment_state"].numpy()]
            )
            np.testing.assert_allclose(state, ep.obs[k], atol=1e-6)  # the hand's state names come first
            np.testing.assert_array_equal(row["action.discrete"].numpy(), ep.action[k])
            np.testing.assert_allclose(row["action"].numpy(), ep.continuous[k], atol=1e-6)
        assert bool(rows[-1]["next.done"]) and bool(rows[-1]["next.success"]) == ep.success
    assert {m["source_sha256"] for m in meta} == {read_log(p).sha256 for p in logs.iterdir()}
    # a different parameter makes a new version; the old one is left as it was
    manifest = (report.version / "meta" / "vrdemo_manifest.json").read_bytes()
    from vrdemo.config import from_dict

    other = ingest([logs], config=from_dict(IngestConfig, {"clock_jump": 0.4}))
    assert (
        other.version.name == "v2"
        and (report.version / "meta" / "vrdemo_manifest.json").read_bytes() == manifest
    )


@pytest.mark.slow
def test_shipped_samples_replay_successfully(temporary_store):
    for stage in ("hand", "lift"):
        report = ingest([samples_dir(stage)])
        assert report.episodes == {"hand": 15, "lift": 30}[stage]
        assert report.successes / report.episodes >= 0.95, (stage, report.failed)
        meta = read_episode_meta(report.version)
        if stage == "lift":
            assert sorted({m["task"] for m in meta}) == ["side", "top"]
        else:
            assert sorted({m["object"] for m in meta}) == ["cube", "cylinder", "sphere"]


KILL_SCRIPT = """
import sys, time
from pathlib import Path
import vrdemo.store.lerobot_io as io
original = io.write_dataset
def slow(root, *args, **kwargs):
    original(root, *args, **kwargs)
    print("WRITTEN", flush=True)
    time.sleep(60)
io.write_dataset = slow
import vrdemo.ingest.pipeline as p
p.write_dataset = slow
p.ingest([Path(sys.argv[1])])
"""


@pytest.mark.slow
def test_killed_ingest_leaves_nothing_and_reruns(tmp_path, temporary_store):
    logs = tmp_path / "raw"
    logs.mkdir()
    shutil.copy(HAND / "hand_cube_00.jsonl", logs)
    env = dict(os.environ, VRDEMO_HOME=str(temporary_store), HF_HUB_OFFLINE="1")
    proc = subprocess.Popen(
        [sys.executable, "-c", KILL_SCRIPT, str(logs)],
        stdout=subprocess.PIPE,
        env=env,
        cwd=PROJECT_ROOT,
        text=True,
    )
    try:
        assert proc.stdout.readline().strip() == "WRITTEN"  # the dataset is built, not yet moved into place
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    root = temporary_store / "datasets" / "hand"
    assert versions(root) == []  # nothing half-written is visible
    assert any(p.name.startswith(".building-") for p in root.iterdir())
    report = ingest([logs])
    assert report.version.name == "v1" and report.episodes == 1
    assert not any(p.name.startswith(".building-") for p in root.iterdir())


def test_out_writes_outside_the_store(tmp_path, temporary_store):
    logs = tmp_path / "raw"
    logs.mkdir()
    shutil.copy(LIFT / "lift_top_00.jsonl", logs)
    result = runner.invoke(app, ["ingest", str(logs), "--out", str(tmp_path / "elsewhere")])
    assert result.exit_code == 0, result.stdout
    assert (tmp_path / "elsewhere" / "v1" / "meta" / "info.json").is_file()
    assert not (temporary_store / "datasets").exists()


def test_synth_is_deterministic(tmp_path):
    from vrdemo.synth.hand import synth_hand_logs

    a = synth_hand_logs(tmp_path / "a", per_object=1, seed=3, batch_size=6)
    b = synth_hand_logs(tmp_path / "b", per_object=1, seed=3, batch_size=6)
    assert [p.name for p in a] == [p.name for p in b]
    for x, y in zip(a, b):
        assert x.read_bytes() == y.read_bytes()


def test_synth_logcat_clock_never_writes_second_60():
    from vrdemo.synth.lift import logcat_clock

    assert logcat_clock(59.9996) == "00:01:00.000"
    assert logcat_clock(3599.9999) == "01:00:00.000"
    assert logcat_clock(4962.8170) == "01:22:42.817"


def test_a_relaxed_hands_curl_closes_no_finger_with_the_relaxed_bands():
    """Anatomical features of a relaxed hand (fingers curled, thumb not opposed; the corpus's Handy.js `rest`
    reads so) close F1-F3 past 20% without the bands and stay below it with them, the defaults; a pinch, a
    fist and a hook grip (index curled, thumb away) close as before, or nearly."""
    from vrdemo.config import ConfigError
    from vrdemo.ingest.retarget import ROBOT_JOINTS, ROBOT_RANGES, RetargetConfig

    span = np.array([ROBOT_RANGES[j][1] - ROBOT_RANGES[j][0] for j in ROBOT_JOINTS])
    prox = [ROBOT_JOINTS.index(j) for j in ("f1_prox", "f2_prox", "f3_prox")]
    # spread, index_closure, middle_closure, index_curl, middle_curl, thumb_opposition, thumb_curl
    relaxed = [0.3, 1.41, 1.48, 0.76, 0.96, 0.14, 0.65]
    pinch = [0.29, 1.51, 3.93, 0.4, 2.65, 0.8, 0.59]
    fist = [0.28, 3.9, 3.91, 3.02, 2.84, 0.57, 1.46]
    hook = [0.5, 2.58, 0.64, 2.37, 0.76, -0.67, 0.66]
    features = np.array([relaxed, pinch, fist, hook])
    no_bands = RetargetConfig(relaxed_closure=0.0, relaxed_opposition=0.0)
    plain = HandRetargeter(no_bands, method="anatomical").theta(features) / span
    banded = HandRetargeter(RetargetConfig(), method="anatomical").theta(features) / span
    assert (plain[0, prox] > 0.25).all() and (banded[0, prox] <= 0.2).all()
    np.testing.assert_allclose(banded[1:3], plain[1:3])  # the thumb opposed, the fingers closed: no band
    assert banded[3, prox[0]] >= 0.6 and banded[3, prox[0]] < plain[3, prox[0]]
    # the joint-angle mapping has no such features: the bands leave it as it was
    np.testing.assert_array_equal(
        HandRetargeter(RetargetConfig()).theta(features), HandRetargeter(no_bands).theta(features)
    )
    for bad, message in (
        ({"relaxed_closure": -0.1}, "relaxed_closure must not be negative"),
        ({"grasp_intent": (0.4, 0.15)}, r"grasp_intent must rise, got \[0.4, 0.15\]"),
    ):
        with pytest.raises(ConfigError, match=message):
            RetargetConfig(**bad).validate()

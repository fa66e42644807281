"""Operator calibration (`vrdemo calibrate`, vrdemo/ingest/calibration.py).

The default tests calibrate the anatomical hand model's poses (tests/model_hands.py:
model poses, not real hands); the round trip runs again on a real person's captured
poses from the corpus of real hands (marked `corpus`, tests/corpus.py).
"""

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from model_hands import calibration_pose_logs
from vrdemo.cli import app
from vrdemo.config import ConfigError
from vrdemo.ingest.calibration import calibrate, load_calibration, write_calibration
from vrdemo.ingest.demonstration import hand_theta
from vrdemo.ingest.retarget import ROBOT_JOINTS, RetargetConfig
from vrdemo.readers import read_log

# the corpus' captured poses that are the calibration poses (ASL 4: the thumb folded across the palm)
REAL_POSES = {"flat": "flat", "fist": "asl s", "spread": "flare", "pinch": "pinch", "thumb_across": "asl 4"}
F1 = ROBOT_JOINTS.index("f1_prox")


def real_pose_logs(corpus: Path, folder: Path, side: str = "right") -> list[Path]:
    """One log per calibration pose, each the corpus frame of that captured pose (Stewart Smith's hand)."""
    lines = (corpus / f"handyjs_{side}_poses.jsonl").read_text().splitlines()
    header = json.loads(lines[0])
    names = header["poses"]
    paths = []
    for pose, captured in REAL_POSES.items():
        frame = json.loads(lines[1 + names.index(captured)])
        h = dict(header, calibration_pose=pose, poses=[captured], episode=f"calibration_{pose}")
        path = folder / f"{side}_{pose}.jsonl"
        path.write_text(
            json.dumps(h)
            + "\n"
            + json.dumps(dict(frame, t=0.0))
            + "\n"
            + json.dumps(dict(frame, t=0.014))
            + "\n"
        )
        paths.append(path)
    return paths


def check_round_trip(paths: list[Path], folder: Path, operator: str) -> None:
    """Calibrate, write, load, and ingest the poses with the calibration applied by name."""
    logs = [read_log(p) for p in paths]
    calibration = calibrate(logs, operator)
    path = write_calibration(folder / "calibrations", calibration)
    assert path.name == f"{operator}.yaml"
    ranges = load_calibration(folder / "calibrations", operator, "right")
    assert ranges == {k: tuple(v) for k, v in calibration["ranges"].items()}
    # ingest applies it by name: the operator's flat hand maps to open, their fist to closed
    config = RetargetConfig(
        method="anatomical", operator_calibration=operator, calibration_dir=str(folder / "calibrations")
    )
    by_pose = {log.header.extra["calibration_pose"]: hand_theta(log, config)[0][0] for log in logs}
    assert by_pose["flat"][F1] == pytest.approx(0.0, abs=1e-3)
    assert by_pose["fist"][F1] == pytest.approx(2.44, abs=1e-3)
    # and differs from the typical operator's ranges
    plain = hand_theta(logs[1], RetargetConfig(method="anatomical"))[0][0]
    assert not np.allclose(plain, by_pose["fist"])


def test_calibration_round_trip(tmp_path):
    check_round_trip(calibration_pose_logs(tmp_path), tmp_path, "model_hand")


@pytest.mark.corpus
def test_calibration_round_trip_on_real_poses(tmp_path, real_hands):
    check_round_trip(real_pose_logs(real_hands, tmp_path), tmp_path, "stewdio")


def test_calibrate_command_writes_the_file(tmp_path):
    result = CliRunner().invoke(
        app,
        [
            "calibrate",
            *map(str, calibration_pose_logs(tmp_path)),
            "--operator",
            "model_hand",
            "--out",
            str(tmp_path / "cal"),
        ],
    )
    assert result.exit_code == 0, result.output
    assert (tmp_path / "cal" / "model_hand.yaml").is_file() and "index_closure" in result.output


@pytest.mark.parametrize(
    "swap, expect",
    [
        ({"fist": "flat"}, "the fist is not closed"),
        ({"spread": "flat"}, "spread spans"),
    ],
)
def test_implausible_calibrations_are_refused(tmp_path, swap, expect):
    logs = [read_log(p) for p in calibration_pose_logs(tmp_path, swap=swap)]
    with pytest.raises(ConfigError, match=expect):
        calibrate(logs, "model_hand")


def test_wrong_hand_is_refused(tmp_path):
    (tmp_path / "r").mkdir()
    (tmp_path / "l").mkdir()
    right, left = calibration_pose_logs(tmp_path / "r"), calibration_pose_logs(tmp_path / "l", "left")
    mixed = [read_log(p) for p in right[:2] + left[2:]]
    with pytest.raises(ConfigError, match="different hands"):
        calibrate(mixed, "model_hand")
    write_calibration(tmp_path / "cal", calibrate([read_log(p) for p in right], "model_hand"))
    with pytest.raises(ConfigError, match="calibrated on the right hand, the log tracks the left hand"):
        load_calibration(tmp_path / "cal", "model_hand", "left")
    result = CliRunner().invoke(
        app,
        [
            "calibrate",
            *map(str, right[:2] + left[2:]),
            "--operator",
            "model_hand",
            "--out",
            str(tmp_path / "x"),
        ],
    )
    assert result.exit_code == 2 and "different hands" in result.output


def test_a_missing_calibration_is_named(tmp_path):
    log = read_log(calibration_pose_logs(tmp_path)[0])
    config = RetargetConfig(operator_calibration="nobody", calibration_dir=str(tmp_path))
    with pytest.raises(ConfigError, match="no calibration for operator 'nobody'"):
        hand_theta(log, config)


def test_record_calibrate_walks_the_poses_and_writes_the_calibration(tmp_path):
    from vrdemo.record.config import RecordConfig
    from vrdemo.record.session import RecordSession

    config = RecordConfig(
        stage="hand",
        out=str(tmp_path / "raw"),
        operator="model_hand",
        calibrate=True,
        calibration_dir=str(tmp_path / "calibrations"),
        token="",
    )
    session = RecordSession(config)
    frames = {
        json.loads(p.read_text().splitlines()[0])["calibration_pose"]: json.loads(
            p.read_text().splitlines()[1]
        )
        for p in calibration_pose_logs(tmp_path)
    }
    try:
        for k, pose in enumerate(("flat", "fist", "spread", "pinch", "thumb_across")):
            assert session.episode_name == f"calibrate-{pose}-model_hand"  # what the page shows the operator
            session.control("start")
            step = 0
            while session.state == "recording" and step < 400:
                session.frame(dict(frames[pose], t=round(10.0 + step / 72, 6)))
                step += 1
            assert session.state == "done"
            outcome = session.last_outcome["calibration"]
            assert ("path" in outcome) == (k == 4), outcome
            session.control("next")
    finally:
        session.close()
    written = load_calibration(tmp_path / "calibrations", "model_hand", "right")
    from_logs = calibrate(
        [read_log(p) for p in sorted((tmp_path / "calibrations" / "model_hand").glob("*.jsonl"))],
        "model_hand",
    )
    assert written == {k: tuple(v) for k, v in from_logs["ranges"].items()}
    assert not (tmp_path / "raw").exists() or not list(
        (tmp_path / "raw").rglob("*.jsonl")
    )  # no demonstrations among them

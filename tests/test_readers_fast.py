"""The readers' array checks read what the frame-by-frame checks read, and refuse what they refused, at the same line."""

import json
import shutil

import numpy as np
import pytest

from vrdemo.paths import samples_dir
from vrdemo.readers import LogError, find_logs, read_log
from vrdemo.readers.jsonl import hand_stream, parse_hand_frame


@pytest.mark.parametrize(
    "name", ["hand_cube_00.jsonl", "hand_cube_01.jsonl", "hand_cube_03.jsonl"]
)  # webxr25, openxr26, ovr24
def test_array_checks_read_what_frame_checks_read(name):
    path = samples_dir("hand-scripted") / name
    log = read_log(path)
    records = [json.loads(line) for line in path.read_text().splitlines()]
    parsed = [parse_hand_frame(r, log.header.skeleton, path, i + 2) for i, r in enumerate(records[1:])]
    slow = hand_stream(parsed, list(range(2, len(records) + 1)))
    order = np.argsort(slow.t, kind="stable")
    assert np.array_equal(log.stream.t, slow.t[order]) and np.array_equal(
        log.stream.positions, slow.positions[order]
    )
    assert np.array_equal(log.stream.quats, slow.quats[order]) and np.array_equal(
        log.stream.tracked, slow.tracked[order]
    )


def test_per_joint_tracking_flags_and_integer_times_take_the_array_path(tmp_path, monkeypatch):
    records = [
        json.loads(line)
        for line in (samples_dir("hand-scripted") / "hand_cube_00.jsonl").read_text().splitlines()
    ]
    records[3]["tracked"] = [True] * 24 + [False]
    shift = np.ceil(records[4]["t"]) - records[4]["t"]
    for r in records[1:]:
        r["t"] += shift
    records[4]["t"] = int(round(records[4]["t"]))  # an integer time is a number too
    path = tmp_path / "flags.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in records))
    import vrdemo.readers.jsonl as jsonl

    monkeypatch.setattr(
        jsonl, "parse_hand_frame", lambda *a: pytest.fail("fell back to the frame-by-frame path")
    )
    log = read_log(path)
    assert (
        not log.stream.tracked[np.flatnonzero(log.stream.lines == 4)[0]]
        and log.stream.tracked[np.flatnonzero(log.stream.lines == 3)[0]]
    )
    assert log.stream.t[np.flatnonzero(log.stream.lines == 5)[0]] == records[4]["t"]


def _logcat(tmp_path, change):
    src = next(p for p in find_logs(samples_dir("lift")) if p.suffix == ".logcat")
    lines = src.read_text().splitlines(keepends=True)
    path = tmp_path / src.name
    path.write_text("".join(change(lines)))
    shutil.copy(src.with_name(src.stem + ".header.json"), tmp_path / (src.stem + ".header.json"))
    return path, lines


def _skew(line):
    head, rest = line.split("r:", 1)
    numbers = rest.split(" |l:", 1)
    values = numbers[0].split()
    values[0] = "2.00000"  # the rotation part's first entry: no longer a rotation
    return head + "r:" + " ".join(values) + " |l:" + numbers[1]


def test_logcat_refusals_name_the_first_bad_line(tmp_path):
    def earlier_rotation_then_later_garbage(lines):
        out = list(lines)
        out[5] = _skew(out[5])
        out[9] = out[9].replace("r:", "r:x ", 1)
        return out

    path, lines = _logcat(tmp_path, earlier_rotation_then_later_garbage)
    with pytest.raises(LogError, match=r":6: the right controller's transform is not a rotation"):
        read_log(path)
    path, _ = _logcat(
        tmp_path, lambda lines: [*lines[:5], lines[5].replace("r:", "r:x ", 1), _skew(lines[7]), *lines[8:]]
    )
    with pytest.raises(LogError, match=r":6: controller 'r': expected 16 numbers"):
        read_log(path)


def test_logcat_truncated_last_line_that_is_not_a_rotation_is_a_warning(tmp_path):
    path, lines = _logcat(tmp_path, lambda lines: [*lines[:-1], _skew(lines[-1]).rstrip("\n")])
    log = read_log(path)
    assert len(log.stream.t) == sum(1 for line in lines if "wE9ryARX" in line) - 1
    assert any("truncated last line ignored" in w for w in log.warnings)

"""A session log (episode_start / episode_end markers) splits into its episodes at ingest."""

import json

import numpy as np
import pytest

from vrdemo.bench.ingest_bench import realistic_logs, session_log
from vrdemo.dataset.loading import open_dataset
from vrdemo.ingest.pipeline import ingest
from vrdemo.paths import samples_dir
from vrdemo.readers import LogError, read_log

SOURCES = ["hand_cube_00.jsonl", "hand_cylinder_03.jsonl", "hand_sphere_00.jsonl"]  # one skeleton (webxr25)


def _lines(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def _write(path, records):
    path.write_text("".join(json.dumps(r) + "\n" for r in records))
    return path


def test_a_session_splits_into_the_episodes_it_marks(tmp_path):
    sources = [samples_dir("hand-scripted") / name for name in SOURCES]
    path, episodes = session_log(tmp_path / "session.jsonl", 1, sources)
    assert episodes == 1
    path, episodes = session_log(
        tmp_path / "session.jsonl", sum(len(_lines(p)) - 1 for p in sources) + 3 * 36, sources
    )
    assert episodes == 3
    log = read_log(path)
    assert [e.header.episode for e in log.episodes] == [f"{n[:-6]}-{i:04d}" for i, n in enumerate(SOURCES)]
    assert [len(e.stream.t) for e in log.episodes] == [len(_lines(p)) - 1 for p in sources]
    assert (
        len(log.stream.t) == sum(len(e.stream.t) for e in log.episodes) + 3 * 36
    )  # the rest between episodes
    session = ingest([path], out=tmp_path / "session_ds")
    single = ingest(sources, out=tmp_path / "single_ds")
    a, b = open_dataset(session.version), open_dataset(single.version)
    assert a.num_episodes == b.num_episodes == 3 and session.frames_in == len(log.stream.t)
    # the same decisions as the separate logs
    assert np.array_equal(a.frames["action.discrete"], b.frames["action.discrete"])
    for key in ("observation.state", "observation.environment_state"):
        assert np.allclose(a.frames[key], b.frames[key], atol=1e-6)
    assert [m["scene"] == n["scene"] for m, n in zip(a.vrdemo_episodes, b.vrdemo_episodes)] == [True] * 3
    assert [m["session"]["episode"] for m in a.vrdemo_episodes] == [0, 1, 2]
    assert len(a.manifest["inputs"]) == 1 and a.manifest["inputs"][0]["file"] == str(path)


def test_markers_carry_scene_name_and_live_outcome(tmp_path):
    records = _lines(samples_dir("hand-scripted") / SOURCES[0])
    header, frames = records[0], records[1:]
    scene = dict(header["scene"], friction=0.7)
    start = {"marker": "episode_start", "t": frames[0]["t"], "episode": "first", "scene": scene}
    end = {"marker": "episode_end", "t": frames[-1]["t"], "live_outcome": {"success": False, "decisions": 80}}
    unended = {"marker": "episode_start", "t": frames[-1]["t"] + 0.01}
    log = read_log(
        _write(
            tmp_path / "s.jsonl",
            [header, start, *frames, end, unended, frames[-1] | {"t": frames[-1]["t"] + 0.02}],
        )
    )
    (episode,) = log.episodes
    assert episode.header.episode == "first" and episode.header.scene["friction"] == 0.7
    assert episode.header.extra["live_outcome"]["success"] is False and episode.header.extra["session"][
        "lines"
    ] == [2, len(frames) + 3]
    assert any("has no episode_end" in w and "left out" in w for w in log.warnings)
    report = ingest([tmp_path / "s.jsonl"], out=tmp_path / "ds")
    meta = open_dataset(report.version).vrdemo_episodes[0]
    assert (
        report.episodes == 1 and meta["scene"]["friction"] == 0.7 and meta["live_outcome"]["success"] is False
    )
    mismatch = any("saw this episode failed live" in w and "#first" in w for w in report.warnings)
    assert mismatch == (report.successes == 1)


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda f: [{"marker": "episode_end", "t": 0.0}] + f, "episode_end without an episode_start"),
        (
            lambda f: [{"marker": "episode_start", "t": 0.0}, {"marker": "episode_start", "t": 0.1}] + f,
            "still open",
        ),
        (lambda f: [{"marker": "pause", "t": 0.0}] + f, "marker must be one of episode_start, episode_end"),
        (lambda f: [{"marker": "episode_start", "t": 0.0, "episode": "../x"}] + f, "not a safe name"),
        (lambda f: [{"marker": "episode_start", "t": 0.0, "scene": 3}] + f, "scene must be an object"),
        (
            lambda f: [{"marker": "episode_start", "t": 0.0}, {"marker": "episode_end", "t": 0.0}] + f,
            "holds no frames",
        ),
    ],
)
def test_bad_markers_are_named(tmp_path, change, message):
    records = _lines(samples_dir("hand-scripted") / SOURCES[0])
    with pytest.raises(LogError, match=message) as info:
        read_log(_write(tmp_path / "bad.jsonl", [records[0], *change(records[1:])]))
    assert str(tmp_path / "bad.jsonl") in str(info.value)


def test_realistic_logs_hold_the_last_pose(tmp_path):
    paths = realistic_logs(tmp_path, seconds=3.0)
    log = read_log(paths[0])
    assert log.stream.t[-1] - log.stream.t[0] >= 3.0
    assert np.allclose(log.stream.positions[-1], log.stream.positions[-2])

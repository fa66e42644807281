"""The shipped hand samples: the human-like operator's (datasets/samples/hand) and the scripted one's (hand-scripted)."""

import pytest
from typer.testing import CliRunner

from vrdemo.cli import app
from vrdemo.paths import samples_dir
from vrdemo.readers import read_log
from vrdemo.synth.hand import HUMAN_DEVICE


def test_the_shipped_hand_samples_are_the_human_like_operators(temporary_store):
    from vrdemo.ingest.pipeline import ingest
    from vrdemo.store.lerobot_io import read_episode_meta

    logs = [read_log(p) for p in sorted(samples_dir("hand").glob("*.jsonl"))]
    assert len(logs) == 15
    assert {log.header.device for log in logs} == {HUMAN_DEVICE}
    assert len({log.header.operator for log in logs}) >= 3  # several people, each with a hand of their own
    assert {log.header.skeleton for log in logs} == {"openxr26", "webxr25", "ovr24"}
    kinds = [log.header.scene["kind"] for log in logs]
    assert {k: kinds.count(k) for k in set(kinds)} == {"cube": 5, "cylinder": 5, "sphere": 5}
    report = ingest([samples_dir("hand")])
    meta = read_episode_meta(report.version)
    assert {m["retarget_method"] for m in meta} == {"anatomical"}  # never mapping 1, which did not make them
    assert report.episodes == report.successes == 15 and not report.failed


@pytest.mark.slow
def test_synth_writes_the_shipped_samples_byte_for_byte(tmp_path):
    for args, folder in ((["--operator", "human"], "hand"), (["--operator", "scripted"], "hand-scripted")):
        result = CliRunner().invoke(app, ["synth", "--stage", "hand", "--out", str(tmp_path), *args])
        assert result.exit_code == 0, result.output
        shipped = sorted(samples_dir(folder).glob("*.jsonl"))
        written = sorted((tmp_path / folder).glob("*.jsonl"))
        assert [p.name for p in written] == [p.name for p in shipped]
        assert all(a.read_bytes() == b.read_bytes() for a, b in zip(written, shipped)), folder
    assert (tmp_path / "hand").exists() and not (tmp_path / "hand-scripted" / "hand").exists()

import json
import re
import shutil
import subprocess

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from vrdemo.cli import app
from vrdemo.dataset.edit import filter_dataset, merge_datasets, split_dataset
from vrdemo.dataset.loading import DatasetError, open_dataset
from vrdemo.dataset.summary import summarize
from vrdemo.dataset.validate import validate
from vrdemo.ingest.pipeline import ingest
from vrdemo.paths import samples_dir
from vrdemo.store.versions import file_hashes

runner = CliRunner()


@pytest.fixture(scope="module")
def samples(tmp_path_factory):
    """The shipped samples, ingested once for this module."""
    root = tmp_path_factory.mktemp("ingested")
    return {stage: ingest([samples_dir(stage)], out=root / stage).version for stage in ("hand", "lift")}


def _copy(src, dst):
    shutil.copytree(src, dst)
    for p in dst.rglob("*"):
        p.chmod(p.stat().st_mode | 0o200)
    return dst


def _rewrite_data(root, change):
    path = next((root / "data").rglob("*.parquet"))
    table = pq.read_table(path)
    data = table.to_pydict()
    change(data)
    pq.write_table(pa.Table.from_pydict(data, schema=table.schema), path)


def test_inspect_summarises_both_stages(samples):
    hand = summarize(open_dataset(samples["hand"]))
    assert (
        hand["stage"] == "hand" and hand["episodes"] == 15 and hand["frames"] == 15 * 80 and hand["fps"] == 50
    )
    assert hand["success"]["by_object"] == {
        k: {"episodes": 5, "successes": 5} for k in ("cube", "cylinder", "sphere")
    }
    for shares in hand["actions"]["branches"].values():
        assert abs(sum(shares.values()) - 1) < 1e-9
    assert hand["tracking"]["held_decisions"] > 0 and hand["lineage"]["source_logs"] == 15
    result = runner.invoke(app, ["inspect", str(samples["lift"]), "--json"])
    assert result.exit_code == 0
    lift = json.loads(result.stdout)
    assert lift["tasks"] == {"side grasp and lift the cylinder": 15, "top grasp and lift the cylinder": 15}
    assert set(lift["actions"]["branches"]) == {
        "target.x",
        "target.y",
        "target.z",
        "wrist.pitch",
        "wrist.yaw",
        "grasp",
    }
    table = runner.invoke(app, ["inspect", str(samples["hand"])])
    assert table.exit_code == 0 and "15/15 (100%)" in table.stdout


@pytest.mark.slow
def test_toolkit_reads_other_lerobot_datasets(tmp_path):
    """A LeRobot v3.0 dataset that is not vrdemo's: continuous actions, no vrdemo metadata."""
    from vrdemo.store.lerobot_io import lerobot_dataset_class, quiet_lerobot

    LeRobotDataset = lerobot_dataset_class()
    features = {
        "observation.state": {"dtype": "float32", "shape": (4,), "names": None},
        "action": {"dtype": "float32", "shape": (2,), "names": ["vx", "vy"]},
    }
    with quiet_lerobot():
        ds = LeRobotDataset.create(
            "someone/pusher", fps=30, features=features, root=tmp_path / "other", use_videos=False
        )
        rng = np.random.default_rng(0)
        for _ in range(2):
            for _ in range(20):
                ds.add_frame(
                    {
                        "observation.state": rng.normal(size=4).astype(np.float32),
                        "action": rng.normal(size=2).astype(np.float32),
                        "task": "push",
                    }
                )
            ds.save_episode()
        ds.finalize()
    s = summarize(open_dataset(tmp_path / "other"))
    assert s["stage"] is None and s["episodes"] == 2 and s["actions"]["kind"] == "continuous"
    assert set(s["actions"]["dimensions"]) == {"vx", "vy"} and s["success"] == {} and s["lineage"] == {}
    assert validate(tmp_path / "other") == []
    report = runner.invoke(app, ["viz", str(tmp_path / "other"), "--out", str(tmp_path / "r")])
    assert report.exit_code == 0, report.stdout
    assert (tmp_path / "r" / "dataset_other_report.html").stat().st_size > 10_000


@pytest.mark.slow
def test_validate_accepts_samples_and_names_damage(samples, tmp_path):
    for path in samples.values():
        result = runner.invoke(app, ["validate", str(path)])
        assert result.exit_code == 0 and "valid" in result.stdout
    bad = _copy(samples["hand"], tmp_path / "bad")

    def damage(data):
        data["action.discrete"][85][2] = 7  # episode 1, frame 5
        data["timestamp"][170] = 9.0  # episode 2, frame 10

    _rewrite_data(bad, damage)
    problems = validate(bad)
    joined = "\n".join(problems)
    assert "episode 1, frame 5: action branch 2 is 7, outside 0..2" in joined
    assert "episode 2, frame 10: timestamp 9.000000, expected frame_index / fps = 0.200000" in joined
    assert re.search(r"data/chunk-000/file-000.parquet: sha256 differs from the manifest", joined)
    result = runner.invoke(app, ["validate", str(bad)])
    assert result.exit_code == 1


def test_validate_catches_broken_structure(samples, tmp_path):
    bad = _copy(samples["lift"], tmp_path / "gaps")

    def damage(data):
        data["frame_index"][300] = 99
        data["index"][10] = 5000

    _rewrite_data(bad, damage)
    joined = "\n".join(validate(bad))
    assert "frame 10: index 11, expected 10 (indices must run 0..6711 without gaps)" in joined
    assert re.search(r"episode \d+, frame \d+: frame_index 99", joined)


@pytest.mark.parametrize(
    "damage, message",
    [
        ("truncated_parquet", r"damaged parquet file"),
        ("missing_info", r"not a LeRobot dataset \(meta/info.json missing\)"),
        ("old_format", r"LeRobot format 'v2.1'; vrdemo reads v3.0"),
        ("missing_tasks", r"meta/tasks.parquet missing"),
        ("not_a_dataset", r"not a folder"),
    ],
)
def test_bad_datasets_get_a_clear_message(samples, tmp_path, damage, message):
    path = _copy(samples["hand"], tmp_path / "d")
    if damage == "truncated_parquet":
        data = next((path / "data").rglob("*.parquet"))
        data.write_bytes(data.read_bytes()[: data.stat().st_size // 2])
    elif damage == "missing_info":
        (path / "meta" / "info.json").unlink()
    elif damage == "old_format":
        info = json.loads((path / "meta" / "info.json").read_text())
        (path / "meta" / "info.json").write_text(json.dumps(dict(info, codebase_version="v2.1")))
    elif damage == "missing_tasks":
        (path / "meta" / "tasks.parquet").unlink()
    elif damage == "not_a_dataset":
        path = path / "meta" / "info.json"
    for command in (["inspect"], ["validate"], ["viz", "--out", str(tmp_path / "r")]):
        result = runner.invoke(app, [*command, str(path)])
        assert result.exit_code == 2, (command, result.stdout)
        assert re.search(message, result.stdout), (command, result.stdout)
        assert "Traceback" not in result.stdout


def _browser():
    return shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")


@pytest.mark.slow
def test_report_opens_in_a_headless_browser(samples, tmp_path):
    result = runner.invoke(
        app, ["viz", str(samples["hand"]), "--episode", "0", "--episode", "7", "--out", str(tmp_path)]
    )
    assert result.exit_code == 0, result.stdout
    report = tmp_path / "hand_v1_report.html"
    text = report.read_text()
    assert "Episode 0" in text and "Episode 7" in text and "Episode 3" not in text
    assert "http://" not in text and "https://" not in text  # self-contained: nothing to fetch
    browser = _browser()
    if browser is None:
        pytest.skip("no chromium on this machine and the set-up could not install one (make system-deps)")
    dom = subprocess.run(
        [
            browser,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--virtual-time-budget=5000",
            "--dump-dom",
            report.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    ).stdout
    found = re.search(r'data-images="(\d+)" data-images-ok="(\d+)"', dom)
    assert found, dom[:500]
    total, ok = map(int, found.groups())
    assert total >= 5 and ok == total


@pytest.mark.slow
def test_report_video_replays_the_episode(samples, tmp_path):
    import base64
    import io

    import av

    from vrdemo.dataset.report import write_report

    report = write_report(samples["hand"], tmp_path, episodes=[3], video=True)
    clip = re.search(r'<video controls width="400" src="data:video/mp4;base64,([^"]+)"', report.read_text())
    assert clip
    with av.open(io.BytesIO(base64.b64decode(clip.group(1)))) as container:
        frames = sum(1 for _ in container.decode(video=0))
    assert frames == 81  # 80 decisions and the end


@pytest.mark.slow
def test_edits_make_new_versions_and_keep_the_inputs(samples, tmp_path, temporary_store):
    before = {k: file_hashes(v) for k, v in samples.items()}
    cubes, reused = filter_dataset(samples["hand"], objects=["cube"])
    assert not reused and cubes == temporary_store / "datasets" / "hand" / "v1"
    ds = open_dataset(cubes)
    assert ds.num_episodes == 5 and {m["object"] for m in ds.vrdemo_episodes} == {"cube"}
    assert [m["episode_index"] for m in ds.vrdemo_episodes] == list(range(5))
    assert ds.manifest["operation"] == "filter" and ds.manifest["parents"] == [str(samples["hand"])]
    assert validate(cubes) == []
    assert filter_dataset(samples["hand"], objects=["cube"]) == (
        cubes,
        True,
    )  # the same edit finds its version
    parts = split_dataset(samples["hand"], 0.2, seed=1)
    train, val = open_dataset(parts["train"][0]), open_dataset(parts["val"][0])
    assert (train.num_episodes, val.num_episodes) == (12, 3)
    assert not {m["source_file"] for m in train.vrdemo_episodes} & {
        m["source_file"] for m in val.vrdemo_episodes
    }
    assert validate(parts["train"][0]) == [] and validate(parts["val"][0]) == []
    merged, _ = merge_datasets([parts["train"][0], parts["val"][0]])
    assert open_dataset(merged).num_episodes == 15 and validate(merged) == []
    with pytest.raises(DatasetError, match="features differ"):
        merge_datasets([samples["hand"], samples["lift"]])
    assert {k: file_hashes(v) for k, v in samples.items()} == before  # inputs untouched
    result = runner.invoke(app, ["versions", "--stage", "hand"])
    assert result.exit_code == 0 and "filter" in result.stdout and "merge" in result.stdout


def test_merge_refuses_another_fps(samples, tmp_path):
    other = _copy(samples["hand"], tmp_path / "fps")
    info = json.loads((other / "meta" / "info.json").read_text())
    (other / "meta" / "info.json").write_text(json.dumps(dict(info, fps=30)))
    result = runner.invoke(
        app, ["edit", "merge", str(samples["hand"]), str(other), "--out", str(tmp_path / "m")]
    )
    assert result.exit_code == 2 and "fps 30" in result.stdout

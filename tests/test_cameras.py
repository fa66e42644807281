"""Cameras: MuJoCo cameras rendered at every frame into LeRobot video features, decoded back
through LeRobotDataset, carried by augment, shown by the report and `viz serve`, saved by
lerobot-dataset-viz; without them the dataset is what it was."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from vrdemo.augment import AugmentConfig, augment
from vrdemo.cli import app
from vrdemo.config import ConfigError, to_dict
from vrdemo.dataset.loading import open_dataset, stage_frames
from vrdemo.dataset.report import camera_clip, write_report
from vrdemo.envs import stages
from vrdemo.envs.render import CameraConfig, EpisodeCameras
from vrdemo.ingest.pipeline import IngestConfig, ingest, parameters
from vrdemo.paths import samples_dir
from vrdemo.store.lerobot_io import features, load_dataset

runner = CliRunner()
SIZE = 96


def _logs(count: int) -> list[Path]:
    return sorted(samples_dir("hand").glob("*.jsonl"))[:count]


@pytest.fixture(scope="module")
def with_cameras(tmp_path_factory):
    config = IngestConfig(cameras=CameraConfig(["front", "side"], SIZE, SIZE))
    return ingest(_logs(2), out=tmp_path_factory.mktemp("cameras"), config=config).version


def _decoded(ds, index: int, camera: str) -> np.ndarray:
    """A frame as LeRobotDataset decodes it (C, H, W floats in 0..1), as (H, W, 3) in 0..1."""
    return ds[index][f"observation.images.{camera}"].numpy().transpose(1, 2, 0)


def test_frames_decode_through_lerobot_and_match_a_direct_render(with_cameras):
    info = json.loads((with_cameras / "meta" / "info.json").read_text())
    for camera in ("front", "side"):
        spec = info["features"][f"observation.images.{camera}"]
        assert spec["dtype"] == "video" and spec["shape"] == [SIZE, SIZE, 3]
        assert spec["names"] == ["height", "width", "channels"]
    ds = load_dataset(with_cameras)
    ours = open_dataset(with_cameras)
    assert len(ds) == ours.num_frames == 160
    frames = stage_frames(ours, ours.episode_frames(1))
    rig = EpisodeCameras(stages.get("hand"), CameraConfig(["front", "side"], SIZE, SIZE))
    try:
        rendered = list(rig.frames_of(ours.vrdemo_episodes[1]["scene"], frames.discrete, frames.observation))
    finally:
        rig.close()
    start = int(ours.episode_slice(1).start)
    for k in (0, 40, 79):  # first, grasping, last frame of the second episode (in the middle of the file)
        for camera, other in (("front", "side"), ("side", "front")):
            decoded = _decoded(ds, start + k, camera)
            assert decoded.shape == (SIZE, SIZE, 3) and decoded.mean() > 0.05  # not black
            direct = rendered[k][camera] / 255.0
            error = np.abs(decoded - direct).mean()
            assert error < 0.03, (camera, k, error)  # AV1 at crf 30
            assert np.abs(decoded - rendered[k][other] / 255.0).mean() > 3 * error
    # the hand moved between the first and the last frame, and the video shows it
    assert np.abs(_decoded(ds, start, "front") - _decoded(ds, start + 79, "front")).mean() > 0.01


def test_an_unknown_camera_is_refused_naming_the_valid_ones(tmp_path):
    result = runner.invoke(app, ["ingest", str(_logs(1)[0]), "--out", str(tmp_path), "--cameras", "top"])
    assert result.exit_code == 2
    assert "unknown camera 'top' for the hand stage; its cameras: side, front" in result.stdout
    assert not any(tmp_path.iterdir())
    lift = runner.invoke(
        app, ["ingest", str(samples_dir("lift")), "--out", str(tmp_path), "--cameras", "front,hand"]
    )
    assert lift.exit_code == 2 and "its cameras: overview, side, front, wrist" in lift.stdout
    record = runner.invoke(app, ["record", "--stage", "lift", "--cameras", "top", "--out", str(tmp_path)])
    assert record.exit_code == 2 and "unknown camera 'top' for the lift stage" in record.stdout
    odd = runner.invoke(app, ["ingest", str(_logs(1)[0]), "--cameras", "front", "--set", "cameras.width=97"])
    assert odd.exit_code == 2 and "cameras.width must be even" in odd.stdout
    with pytest.raises(ConfigError, match="named twice"):
        CameraConfig(["front", "front"]).validate()


def test_without_cameras_nothing_is_rendered_and_the_parameters_are_unchanged(tmp_path):
    plain = ingest(_logs(1), out=tmp_path).version
    info = json.loads((plain / "meta" / "info.json").read_text())
    assert set(info["features"]) - {
        "timestamp",
        "frame_index",
        "episode_index",
        "index",
        "task_index",
    } == set(features("hand"))
    assert info["video_path"] is None and not (plain / "videos").exists()
    assert "cameras" not in parameters(IngestConfig())
    assert parameters(IngestConfig()) == {k: v for k, v in to_dict(IngestConfig()).items() if k != "cameras"}
    manifest = json.loads((plain / "meta" / "vrdemo_manifest.json").read_text())
    assert "cameras" not in manifest["parameters"]
    named = IngestConfig(cameras=CameraConfig(["front"]))
    assert parameters(named)["cameras"] == {"names": ["front"], "width": 128, "height": 128, "shadows": False}


def test_augment_gives_its_episodes_the_source_cameras(with_cameras, tmp_path):
    report = augment(with_cameras, AugmentConfig(per_demo=1, batch_size=4), out=tmp_path)
    assert report.generated >= 1
    info = json.loads((report.version / "meta" / "info.json").read_text())
    source = json.loads((with_cameras / "meta" / "info.json").read_text())
    videos = {k: v for k, v in info["features"].items() if v["dtype"] == "video"}
    assert videos == {k: v for k, v in source["features"].items() if v["dtype"] == "video"}
    ds = load_dataset(report.version)
    last = _decoded(ds, len(ds) - 1, "front")  # a generated episode's last frame
    assert last.shape == (SIZE, SIZE, 3) and last.mean() > 0.05


def test_augment_refuses_an_unknown_camera(with_cameras, tmp_path):
    result = runner.invoke(app, ["augment", str(with_cameras), "--out", str(tmp_path), "--cameras", "wrist"])
    assert result.exit_code == 2 and "unknown camera 'wrist' for the hand stage" in result.stdout
    assert not any(tmp_path.iterdir())  # refused before the store is touched, its lock file included


def _mp4_frames(data: bytes) -> np.ndarray:
    """An MP4's frames as (T, H, W, 3) uint8."""
    import io

    import av

    with av.open(io.BytesIO(data)) as container:
        return np.stack([f.to_ndarray(format="rgb24") for f in container.decode(video=0)])


def test_the_report_and_viz_serve_show_the_camera_video(with_cameras, tmp_path):
    import asyncio

    from aiohttp.test_utils import TestClient, TestServer

    from vrdemo.dataset.serve import VizServer

    page = write_report(with_cameras, tmp_path, episodes=[0]).read_text()
    assert page.count("data:video/mp4;base64,") == 2 and "camera front" in page and "camera side" in page
    clip = _mp4_frames(camera_clip(open_dataset(with_cameras), 1, "front"))
    assert clip.shape == (80, SIZE, SIZE, 3)  # the episode's frames, no more

    async def check():
        server = VizServer(with_cameras, token="t" * 24)
        async with TestClient(TestServer(server.app())) as client:
            server.guard.serve_at("http", client.port, ["127.0.0.1"])  # the Host the test client names
            headers = {"X-Vrdemo-Token": "t" * 24}
            info = await (await client.get("/api/dataset", headers=headers)).json()
            assert info["cameras"] == ["front", "side"]
            video = await client.get("/api/episodes/1/video/front", headers=headers)
            assert video.status == 200 and video.content_type == "video/mp4"
            # The same episode's frames; not byte-equal files: decoding and encoding again may differ by a level.
            served = _mp4_frames(await video.read())
            assert served.shape == clip.shape and np.abs(served.astype(int) - clip).mean() < 1.0
            missing = await client.get("/api/episodes/1/video/top", headers=headers)
            assert missing.status == 404 and "no camera 'top'" in await missing.text()

    asyncio.run(check())


@pytest.mark.slow
def test_lerobot_dataset_viz_saves_a_recording_of_the_cameras(with_cameras, tmp_path):
    viz = Path(sys.executable).with_name("lerobot-dataset-viz")
    command = [str(viz)] if viz.exists() else [shutil.which("lerobot-dataset-viz") or "lerobot-dataset-viz"]
    result = subprocess.run(
        command
        + ["--repo-id", "vrdemo/hand", "--root", str(with_cameras), "--episode-index", "0"]
        + ["--mode", "local", "--save", "1", "--output-dir", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
        env={**__import__("os").environ, "HF_HUB_OFFLINE": "1"},
    )
    assert result.returncode == 0, result.stderr[-2000:]
    recordings = list(tmp_path.glob("*.rrd"))
    assert len(recordings) == 1 and recordings[0].stat().st_size > 50_000  # 2 x 80 images in it


@pytest.mark.slow
def test_the_viz_page_plays_the_camera_videos(with_cameras):
    from test_viz_serve import VizThread
    from vrdemo.dataset.serve import BUNDLE
    from vrdemo.record.browser import Browser, find_chromium

    assert BUNDLE.is_file(), "the web app is not built: make web"
    if find_chromium() is None:
        pytest.skip("no chromium on this machine and the set-up could not install one (make system-deps)")
    with VizThread(with_cameras) as running, Browser() as browser:
        browser.open(running.server.url(running.port))
        browser.wait_for("window.vizdemo && window.vizdemo.loaded", 60)
        browser.evaluate("document.querySelector('#rows tr[data-episode=\"1\"]').click(), true")
        browser.wait_for(
            "[...document.querySelectorAll('#cameras video')].filter(v => v.readyState >= 1).length === 2",
            120,
        )
        shown = browser.evaluate(
            "JSON.stringify([...document.querySelectorAll('#cameras video')].map(v => [v.dataset.camera, v.videoWidth, v.videoHeight, v.duration]))"
        )
    assert [tuple(v[:3]) for v in json.loads(shown)] == [("front", SIZE, SIZE), ("side", SIZE, SIZE)]
    assert all(abs(v[3] - 80 / 50) < 0.1 for v in json.loads(shown))  # the episode's 80 frames at 50 fps


@pytest.mark.slow
def test_a_lift_episode_gets_its_overview_and_wrist_videos(tmp_path):
    log = sorted(samples_dir("lift").glob("*.jsonl"))[0]
    config = IngestConfig(cameras=CameraConfig(["overview", "wrist"], 32, 32))
    # the grasp skill's, the lift's and the force test's frames stepped again too: the observations checked
    version = ingest([log], out=tmp_path, config=config).version
    ds = load_dataset(version)
    first, last = ds[0], ds[len(ds) - 1]
    for camera in ("overview", "wrist"):
        key = f"observation.images.{camera}"
        assert last[key].shape == (3, 32, 32) and float(last[key].mean()) > 0.05
        assert float((first[key] - last[key]).abs().mean()) > 0.01  # the arm moved

"""`vrdemo record`: the live engine, the WebSocket protocol, bad input, and a headless browser."""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from vrdemo.ingest.pipeline import IngestConfig, ingest
from vrdemo.ingest.retarget import RetargetConfig
from vrdemo.paths import samples_dir
from vrdemo.readers import find_logs, read_log
from vrdemo.record.config import RecordConfig
from vrdemo.record.feed import ServerThread, feed, log_frames
from vrdemo.record.live import LiveEpisode, new_batch
from vrdemo.record.server import RecordServer
from vrdemo.store.lerobot_io import load_dataset

HAND_LOG = samples_dir("hand-scripted") / "hand_cube_02.jsonl"  # a webxr25 sample, as the Quest Browser sends
LIFT_LOG = samples_dir("lift") / "lift_top_00.jsonl"


def _actions(version: Path) -> np.ndarray:
    return np.stack([np.asarray(a) for a in load_dataset(version).hf_dataset["action.discrete"]])


def _scene_file(tmp_path: Path, log: Path) -> str:
    header, _ = log_frames(log)
    path = tmp_path / f"{log.stem}_scene.json"
    path.write_text(json.dumps([header["scene"]]))
    return str(path)


@pytest.mark.parametrize(
    "log", [HAND_LOG, pytest.param(LIFT_LOG, marks=pytest.mark.slow)], ids=["hand", "lift"]
)
def test_live_episode_is_what_ingest_replays(log, tmp_path):
    """The live engine steps exactly the decisions ingest's replay of its log steps."""
    header, frames = log_frames(log)
    stage = header["stage"]
    config = IngestConfig()
    fields = {
        k: v
        for k, v in header.items()
        if k not in ("format", "version", "scene", "stage", "skeleton", "coordinates")
    }
    fields.update(coordinates="openxr", **({"skeleton": "webxr25"} if stage == "hand" else {}))
    episode = LiveEpisode(stage, new_batch(stage, config), header["scene"], fields, config)
    k = 0
    while episode.outcome is None:  # a headset keeps sending after the demonstration's last frame
        frame = dict(frames[min(k, len(frames) - 1)])
        if k >= len(frames):
            frame["t"] = frames[-1]["t"] + (k - len(frames) + 1) / 72
        episode.add_frame(frame)
        k += 1
        assert k < 5000
    assert episode.outcome.success  # the scripted operator's demonstrations succeed
    written = episode.write(tmp_path / "raw")
    assert json.loads(written.read_text().splitlines()[0])["live_outcome"]["success"] is True
    report = ingest([written.parent], out=tmp_path / "ds")
    assert report.successes == 1 and report.warnings == []
    replayed = _actions(report.version)
    live = np.stack(episode.actions)
    assert replayed.shape == live.shape and np.array_equal(replayed, live)


def test_stale_and_repeated_frames_are_dropped_and_counted(tmp_path):
    header, frames = log_frames(HAND_LOG)
    config = IngestConfig()
    fields = {
        "input": "hand_tracking",
        "device": "test",
        "operator": "t",
        "hand": "right",
        "skeleton": "webxr25",
        "episode": "e1",
    }
    episode = LiveEpisode("hand", new_batch("hand", config), header["scene"], fields, config)
    for frame in frames[:10]:
        episode.add_frame(frame)
    episode.add_frame(frames[5])  # late
    episode.add_frame(frames[9])  # repeated
    assert episode.stale == 2 and len(episode.records) == 10
    assert episode.decided == int((frames[9]["t"] - frames[0]["t"]) / 0.02 + 1e-9) + 1


@pytest.mark.parametrize(
    "log", [HAND_LOG, pytest.param(LIFT_LOG, marks=pytest.mark.slow)], ids=["hand", "lift"]
)
def test_protocol_client_gets_a_log_that_ingests_to_the_same_actions(log, tmp_path):
    header, frames = log_frames(log)
    frames = _in_order(frames)
    stage = header["stage"]
    config = RecordConfig(
        stage=stage,
        out=str(tmp_path / "raw"),
        scenes=_scene_file(tmp_path, log),
        operator="tester",
        calibration={k: tuple(v) for k, v in header.get("calibration", {}).items()},
    )
    with ServerThread(config) as running:
        result = asyncio.run(feed(running.ws_url, frames, stage, pace=None))
        assert running.server.stats.dropped_backlog == 0
    assert result.outcome is not None and result.outcome["success"]
    assert result.scene["stage"] == stage and len(result.scene["geoms"]) > 10
    recorded = find_logs(tmp_path / "raw")
    assert len(recorded) == 1
    log_read = read_log(recorded[0])
    assert log_read.header.operator == "tester" and log_read.header.scene == header["scene"]
    assert (log_read.header.skeleton == "webxr25") == (stage == "hand")
    # the recorded log names the retargeting its live robot used (the samples' own is mapping 1): read the original so too
    method = log_read.header.extra.get("retarget_method", "auto")
    original = ingest(
        [log], out=tmp_path / "original", config=IngestConfig(retarget=RetargetConfig(method=method))
    )
    again = ingest(recorded, out=tmp_path / "recorded")
    assert again.successes == original.successes == 1
    a, b = _actions(original.version), _actions(again.version)
    n = min(len(a), len(b))  # the recording goes on past the log's end while the lift skill and test run
    assert n >= len(a) - 1 and np.array_equal(a[:n], b[:n])
    if stage == "hand":
        assert log_read.header.calibration == header["calibration"]


def _in_order(frames: list[dict]) -> list[dict]:
    """The frames as a browser sends them over TCP: in time order, once each (the samples carry the
    reordered and repeated frames of other transports, which the reader sorts and ingest counts)."""
    latest = {}
    for frame in frames:
        latest[frame["t"]] = frame  # the reader keeps the last of equal timestamps
    return [latest[t] for t in sorted(latest)]


def _hello(ws, stage="hand", role="operator"):
    """The welcome, after the scene and state every client gets first; notices go to welcome["notices"]."""
    ws.send(json.dumps({"type": "hello", "stage": stage, "role": role}))
    messages = [json.loads(ws.recv(timeout=10)) for _ in range(3)]
    while messages[-1]["type"] != "state":
        messages.append(json.loads(ws.recv(timeout=10)))
    kinds = [m["type"] for m in messages if m["type"] != "notice"]
    assert kinds == ["welcome", "scene", "state"]
    return dict(messages[0], notices=[m["message"] for m in messages if m["type"] == "notice"])


def _until(ws, predicate, limit=50):
    for _ in range(limit):
        message = json.loads(ws.recv(timeout=10))
        if predicate(message):
            return message
    raise AssertionError("no such message")


def test_bad_messages_get_notices_and_the_connection_stays(tmp_path):
    _, frames = log_frames(HAND_LOG)
    config = RecordConfig(stage="hand", out=str(tmp_path / "raw"), max_message_bytes=8192)
    with ServerThread(config) as running, connect(running.ws_url) as ws:
        assert running.server.config.host == "127.0.0.1"
        assert _hello(ws)["role"] == "operator"
        ws.send("{not json")
        assert "not JSON" in _until(ws, lambda m: m["type"] == "notice")["message"]
        ws.send(json.dumps({"type": "frame", "padding": "x" * 9000}))
        assert "over the limit of 8192" in _until(ws, lambda m: m["type"] == "notice")["message"]
        ws.send(json.dumps([1, 2]))
        assert "JSON object with a 'type'" in _until(ws, lambda m: m["type"] == "notice")["message"]
        ws.send(json.dumps({"type": "teleport"}))
        assert "unknown message type" in _until(ws, lambda m: m["type"] == "notice")["message"]
        ws.send(json.dumps({"type": "control", "action": "start"}))
        _until(ws, lambda m: m["type"] == "notice" and m["message"].startswith("recording"))
        bad = dict(frames[0], joints=frames[0]["joints"][:24], type="frame")
        ws.send(json.dumps(bad))
        assert "24 joints" in _until(ws, lambda m: m["type"] == "notice")["message"]
        nan = json.dumps(dict(frames[0], type="frame")).replace(str(frames[0]["joints"][3][0]), "NaN", 1)
        ws.send(nan)  # not JSON: the strict decoder takes no NaN
        assert "message 8: not JSON" in _until(ws, lambda m: m["type"] == "notice")["message"]
        ws.send(json.dumps(dict(frames[0], type="frame")))  # a good frame still works
        state = _until(ws, lambda m: m["type"] == "state" and m.get("input_t") == frames[0]["t"])
        assert state["state"] == "recording"
        assert running.server.stats.refused >= 5


def test_stage_mismatch_is_refused(tmp_path):
    with (
        ServerThread(RecordConfig(stage="lift", out=str(tmp_path / "raw"))) as running,
        connect(running.ws_url) as ws,
    ):
        ws.send(json.dumps({"type": "hello", "stage": "hand"}))
        notice = json.loads(ws.recv(timeout=10))
        assert (
            notice["level"] == "error"
            and "records the lift stage" in notice["message"]
            and "--stage hand" in notice["message"]
        )
        with pytest.raises(Exception):
            ws.recv(timeout=10)
        assert ws.close_code == 4001


def _refused(url: str, **options) -> int:
    """The HTTP status a WebSocket handshake is refused with (it must be refused)."""
    with pytest.raises(InvalidStatus) as refused:
        connect(url, open_timeout=10, **options)
    return refused.value.response.status_code


def _server_log(caplog) -> str:
    """What the server's side logged: the test's own clients (websockets, the DevTools link) log their requests."""
    return "\n".join(r.getMessage() for r in caplog.records if not r.name.startswith("websockets"))


def _status(url: str) -> int:
    try:
        with urllib.request.urlopen(url, timeout=10) as response:
            return response.status
    except urllib.error.HTTPError as exc:
        return exc.code


def test_a_foreign_page_is_refused_at_the_handshake_and_records_nothing(tmp_path, caplog):
    """Issue 21's attack: a page of another origin opens /ws (with the token even) to say hello as the operator."""
    out = tmp_path / "raw"
    with ServerThread(RecordConfig(stage="hand", out=str(out))) as running:
        bare = running.ws_url.split("?")[0]
        with caplog.at_level(logging.WARNING, logger="vrdemo.record"):
            assert _refused(running.ws_url, origin="http://evil.example") == 403
            assert _refused(bare, origin="http://evil.example") == 403
            assert (
                _refused(running.ws_url, origin=f"http://localhost:{running.port + 1}") == 403
            )  # another local app
            assert _refused(running.ws_url, origin="null") == 403  # a sandboxed frame, a file:// page
        assert "origin 'http://evil.example'" in caplog.text and "/ws" in caplog.text
        server = running.server
        assert server.guard.refused["origin"] == 4 and server.channels == [] and server.operator is None
        assert server.stats.frames == 0 and server.session.state == "idle"
        with connect(
            running.ws_url, origin=f"http://localhost:{running.port}"
        ) as ws:  # its own page still drives
            assert _hello(ws)["role"] == "operator"
    assert [p for p in out.rglob("*") if p.is_file()] == []  # no episode, not even a discarded one


def test_no_token_or_a_wrong_token_is_refused(tmp_path, caplog):
    with ServerThread(RecordConfig(stage="hand", out=str(tmp_path / "raw"))) as running:
        token = running.server.guard.token
        wrong = ("A" if token[0] != "A" else "B") + token[1:]
        bare = running.ws_url.split("?")[0]
        own = f"http://127.0.0.1:{running.port}"
        with caplog.at_level(logging.DEBUG):
            assert _refused(bare, origin=own) == 401
            assert _refused(f"{bare}?token={wrong}", origin=own) == 401
            assert _refused(f"{bare}?token=", origin=own) == 401
            pages = {
                path: _status(running.url + path)
                for path in [
                    "/",
                    f"/?token={wrong}",
                    "/status.json",
                    f"/status.json?token={wrong}",
                    f"/?token={token}",
                    f"/status.json?token={token}",
                    "/app.js",
                ]
            }
        assert list(pages.values()) == [401, 401, 401, 401, 200, 200, 200], (
            pages
        )  # the built script holds no secret
        assert running.server.guard.refused["token"] == 7
        assert running.server.channels == [] and running.server.operator is None
    logged = _server_log(caplog)
    assert "a wrong token" in logged and "no token" in logged
    assert wrong not in logged and token not in logged


def test_record_command_prints_the_token_in_its_urls_and_never_logs_it(tmp_path):
    import os
    import re
    import signal
    import socket
    import subprocess
    import sys
    from urllib.parse import parse_qs, urlsplit

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    out = tmp_path / "raw"
    command = [sys.executable, "-m", "vrdemo.cli", "record", "--port", str(port), "--out", str(out)]
    process = subprocess.Popen(
        command,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
    )
    try:
        printed = ""
        for line in process.stdout:
            printed += line
            if "Ctrl-C stops" in line:
                break
        urls = re.findall(r"http://localhost:\d+/\?\S+", printed)
        assert len(urls) == 3, printed  # USB, this computer, the emulated headset
        token = parse_qs(urlsplit(urls[0]).query)["token"][0]
        assert len(token) == 32 and all(parse_qs(urlsplit(u).query)["token"] == [token] for u in urls)
        assert parse_qs(urlsplit(urls[2]).query)["emulate"] == ["quest3"]
        assert _status(urls[2]) == 200
        own = f"http://localhost:{port}"
        with connect(f"ws://127.0.0.1:{port}/ws?token={token}", origin=own) as ws:
            assert _hello(ws)["role"] == "operator"
        assert _refused(f"ws://127.0.0.1:{port}/ws?token={token}", origin="http://evil.example") == 403
        assert _refused(f"ws://127.0.0.1:{port}/ws?token=x{token}", origin=own) == 401
    finally:
        process.send_signal(signal.SIGINT)
        rest, errors = process.communicate(timeout=60)
    assert process.returncode == 0, errors
    assert "origin 'http://evil.example'" in errors and "a wrong token" in errors  # the server's log output
    assert token not in errors and token not in rest


def test_second_client_watches_and_a_disconnect_mid_episode_pauses_it_for_the_next_operator(tmp_path):
    """The operator's connection ends mid-episode: the episode is kept, paused; the next operator
    (a reloaded page: its clock starts again) goes on with it, and the log is whole."""
    frames = _in_order(log_frames(HAND_LOG)[1])
    out = tmp_path / "raw"
    config = RecordConfig(stage="hand", out=str(out), scenes=_scene_file(tmp_path, HAND_LOG))
    with ServerThread(config) as running:
        with connect(running.ws_url) as second:
            with connect(running.ws_url) as operator:
                _hello(operator)
                welcome = _hello(second)  # it holds the token: it may watch
                assert welcome["role"] == "spectator" and any(
                    "you are watching" in n for n in welcome["notices"]
                )
                assert (
                    _refused(running.ws_url.split("?")[0]) == 401
                )  # without the token it may not even watch
                assert running.server.operator is not None and len(running.server.channels) == 2
                second.send(json.dumps({"type": "control", "action": "start"}))
                assert (
                    "spectators cannot"
                    in _until(second, lambda m: m["type"] == "notice" and "spectator" in m["message"])[
                        "message"
                    ]
                )
                operator.send(json.dumps({"type": "control", "action": "start"}))
                for frame in frames[:30]:  # each answered before the next: none waits, none is dropped
                    operator.send(json.dumps(dict(frame, type="frame")))
                    _until(operator, lambda m: m["type"] == "state" and m.get("input_t") == frame["t"])
                # the spectator sees the same episode running
                assert (
                    _until(second, lambda m: m["type"] == "state" and m["state"] == "recording")["decision"]
                    >= 0
                )
            paused = _until(second, lambda m: m["type"] == "notice" and "paused" in m["message"])
            assert "it disconnected" in paused["message"]
            assert running.server.session.state == "recording" and not (out / "discarded").exists()
            status = json.loads(
                urllib.request.urlopen(running.page_url("127.0.0.1").replace("/?", "/status.json?")).read()
            )
            assert status["paused"] and status["frames_recorded"] == 30
            # a reloaded page: WebXR's clock starts again near 0
            rest = [dict(f, t=round(f["t"] - frames[30]["t"] + 0.5, 6)) for f in frames[30:]]
            result = asyncio.run(feed(running.ws_url, rest, "hand", pace=None, start=False))
            assert any(n["message"].startswith("resuming") for n in result.notices)
            assert result.outcome is not None
    logs = find_logs(out)
    assert len(logs) == 1 and not (out / "discarded").exists()
    log = read_log(logs[0])
    assert np.all(np.diff(log.stream.t) > 0) and len(log.stream.t) > 30  # one clock, running on
    report = ingest(logs, out=tmp_path / "ds")
    assert report.episodes == 1 and report.warnings == []  # ingest replays what the operator saw


def test_input_backlog_drops_oldest_frames_never_controls(tmp_path):
    server = RecordServer(RecordConfig(stage="hand", out=str(tmp_path), input_backlog=4))

    class Fake:
        pass

    channel = Fake()
    server.operator = channel
    server._receive(channel, {"type": "control", "action": "start"})
    for i in range(10):
        server._receive(channel, {"type": "frame", "t": float(i)})
    server._receive(channel, {"type": "control", "action": "discard"})
    kinds = [item.kind for item in server.queue]
    assert kinds == ["control", "frame", "frame", "frame", "frame", "control"]
    assert [item.data["t"] for item in server.queue if item.kind == "frame"] == [6.0, 7.0, 8.0, 9.0]
    assert server.stats.dropped_backlog == 6
    server.session.close()


@pytest.mark.slow
def test_emulated_quest_records_a_grasp_in_headless_chromium(tmp_path, caplog):
    from PIL import Image

    from vrdemo.record.browser import Browser, find_chromium
    from vrdemo.record.server import WEB_ROOT

    assert (WEB_ROOT / "dist" / "emulate.js").is_file(), "the web app is not built: make web"
    if find_chromium() is None:
        pytest.skip("no chromium on this machine and the set-up could not install one (make system-deps)")
    out = tmp_path / "raw"
    caplog.set_level(logging.DEBUG)
    with ServerThread(RecordConfig(stage="hand", out=str(out))) as running, Browser() as browser:
        token = running.server.guard.token
        page = running.page_url("localhost", emulate="quest3")  # as `vrdemo record` prints it
        assert f"?token={token}&emulate=quest3" in page
        browser.open(page)
        assert browser.wait_for("window.vrdemo && window.vrdemo.ready.then(() => true)", 60)
        assert browser.evaluate("window.vrdemo.enterVR().then(() => window.vrdemo.xr)")
        browser.wait_for("window.vrdemo.framesSent > 5", 60)
        # the free (left) hand's pinch starts the episode, as on a headset
        browser.evaluate("vrdemoEmulator.hands.left.setPinchValueImmediate(1), true")
        # a starved test process may look first after the 1.6 s episode has run to its end
        browser.wait_for("['recording', 'done'].includes(window.vrdemo.state.state)", 30)
        browser.evaluate("vrdemoEmulator.hands.left.setPinchValueImmediate(0), true")
        # close the driving hand over half a second
        browser.evaluate(
            "(async () => { for (let i = 0; i <= 10; i++) { vrdemoEmulator.hands.right.setPinchValueImmediate(i / 10);"
            " await new Promise(r => setTimeout(r, 50)); } return true; })()"
        )
        shot = browser.screenshot(tmp_path / "record.png")
        outcome = json.loads(
            browser.wait_for(
                "window.vrdemo.state.state === 'done' && JSON.stringify(window.vrdemo.state.outcome)", 60
            )
        )
        assert outcome["decisions"] == 80
    logs = find_logs(out)
    assert len(logs) == 1 and read_log(logs[0]).header.skeleton == "webxr25"
    frames = log_frames(logs[0])[1]
    # how many frames a starved headless browser renders varies; the episode needs only its 1.6 s covered
    assert (
        frames[-1]["t"] - frames[0]["t"] >= 1.58 - 1e-6
        and len(frames[0]["joints"]) == 25
        and len(frames[0]["radii"]) == 25
    )
    report = ingest(logs, out=tmp_path / "ds")
    assert report.episodes == 1 and report.warnings == []  # the replay ends as the operator saw it
    assert bool(report.successes) == outcome["success"]
    image = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    background = np.array([0x2A, 0x2F, 0x36])
    drawn = np.abs(image - background).sum(axis=2) > 30
    assert drawn.mean() > 0.05  # the robot hand, the object, the ghost hands and the table are drawn
    written = [p.read_text() for p in out.rglob("*") if p.is_file()]
    assert written and not any(token in text for text in written)  # the session's key is not in the data
    logged = _server_log(caplog)
    assert logged and token not in logged


@pytest.mark.parametrize(
    "args, message",
    [
        (["--operator", "../alice"], "not a safe name"),
        (["--stage", "arm"], "stage must be one of hand, lift"),
        (["--hand", "middle"], "hand must be left or right"),
        (["--scenes", "missing.json"], "no such scene list"),
        (["--lan", "--no-token"], "needs a session token"),
        (["--host", "0.0.0.0", "--no-token"], "needs a session token"),
        (["--token", "too-short"], "at least 16 characters"),
        (["--allow-origin", "evil.example"], "is not an origin"),
        (["--calibrate", "--session-log"], "drop --session-log"),
        (["--max-message-bytes", "100"], "max_message_bytes must be at least 4096"),
        (["--idle-timeout", "0"], "idle_timeout_s must lie in (0, 86400]"),
    ],
)
def test_record_command_refuses_bad_settings(args, message, tmp_path):
    from typer.testing import CliRunner

    from vrdemo.cli import app

    result = CliRunner().invoke(app, ["record", "--out", str(tmp_path / "raw"), *args])
    assert result.exit_code == 2 and message in result.stdout, result.stdout
    assert not (tmp_path / "raw").exists()


def test_scene_list_from_a_folder_of_logs_is_recorded_in_order(tmp_path):
    from vrdemo.record.session import RecordSession

    session = RecordSession(RecordConfig(stage="lift", out=str(tmp_path), scenes=str(samples_dir("lift"))))
    first = read_log(find_logs(samples_dir("lift"))[0]).header.scene
    assert session.scene == first
    assert session.control("next") == "scene 1" and session.scene != first
    assert session.control("toggle").startswith("recording") and session.state == "recording"
    assert "discarded by the operator" in session.control("toggle") and session.state == "idle"
    assert session.discarded == []  # no frame yet: nothing to keep
    session.close()


@contextlib.contextmanager
def _other_site(folder: Path):
    """A page on another local port: another origin, as any web page in the operator's browser is."""
    import functools
    import http.server
    import threading

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args) -> None:
            pass

    (folder / "other.html").write_text("<!doctype html><title>another site</title>")
    with http.server.ThreadingHTTPServer(
        ("127.0.0.1", 0), functools.partial(Quiet, directory=str(folder))
    ) as site:
        threading.Thread(target=site.serve_forever, daemon=True).start()
        try:
            yield f"http://127.0.0.1:{site.server_address[1]}/other.html"
        finally:
            site.shutdown()


@pytest.mark.slow
def test_emulated_quest_controllers_drive_the_lift_stage(tmp_path):
    from vrdemo.record.browser import Browser, find_chromium

    if find_chromium() is None:
        pytest.skip("no chromium on this machine and the set-up could not install one (make system-deps)")
    out = tmp_path / "raw"
    with ServerThread(RecordConfig(stage="lift", out=str(out))) as running, Browser() as browser:
        browser.open(running.page_url(emulate="quest3", input="controller"))
        assert (
            browser.wait_for("window.vrdemo && window.vrdemo.ready.then(() => window.vrdemo.stage)", 60)
            == "lift"
        )
        browser.evaluate("window.vrdemo.enterVR().then(() => true)")
        browser.wait_for("window.vrdemo.framesSent > 5", 60)
        pad = "vrdemoEmulator.controllers.right"
        browser.evaluate(f"{pad}.updateButtonValue('b-button', 1), true")  # B starts
        browser.wait_for("window.vrdemo.state.state === 'recording'", 30)
        browser.evaluate(
            f"{pad}.updateButtonValue('b-button', 0), {pad}.updateButtonValue('a-button', 1), true"
        )  # A: grasp now
        outcome = json.loads(
            browser.wait_for(
                "window.vrdemo.state.state === 'done' && JSON.stringify(window.vrdemo.state.outcome)", 90
            )
        )
        # another site's page, in a real browser, holding the token even: refused at the handshake
        with _other_site(tmp_path) as other:
            browser.open(other)
            browser.wait_for(f"location.href === {json.dumps(other)}", 10)
            opened = browser.evaluate(
                f"new Promise((done) => {{ const ws = new WebSocket({json.dumps(running.ws_url)});"
                " ws.onopen = () => done('open'); ws.onerror = () => done('refused'); })"
            )
        assert opened == "refused" and running.server.guard.refused["origin"] == 1
    assert (
        outcome["activated"] and not outcome["correct_activation"]
    )  # activated at the start pose, far from the cylinder
    logs = find_logs(out)
    assert len(logs) == 1
    log = read_log(logs[0])
    assert log.header.input == "controller" and log.stream.buttons["primary"].any()
    report = ingest(logs, out=tmp_path / "ds")
    assert report.episodes == 1 and report.successes == 0 and report.warnings == []


def test_a_log_that_cannot_be_written_is_reported_and_the_server_keeps_serving(tmp_path):
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("a file where the output folder should be")
    header, frames = log_frames(HAND_LOG)
    config = RecordConfig(stage="hand", out=str(blocker), scenes=_scene_file(tmp_path, HAND_LOG))
    with ServerThread(config) as running:
        result = asyncio.run(feed(running.ws_url, frames, "hand", pace=None, timeout=20))
        errors = [n["message"] for n in result.notices if n["level"] == "error"]
        assert errors and "could not process a frame" in errors[0]
        with connect(running.ws_url) as ws:  # still answering
            assert _hello(ws)["role"] == "operator"
    assert blocker.read_text().startswith("a file")


def _record_a_session(config: RecordConfig, first: list[dict], second: list[dict], again: list[dict]) -> dict:
    """Scene 0: `first`; scene 1: an episode discarded after 20 frames, then `second`, then (retry)
    `again`; scene 2: `first` again, its clock restarted (as when the page is reloaded)."""
    seen = {}
    with ServerThread(config) as running:
        seen["token"] = running.server.guard.token

        def control(action: str, answer: str) -> None:
            for _ in range(100):  # the last client's leaving is processed: the next one drives
                if running.server.operator is None:
                    break
                asyncio.run(asyncio.sleep(0.05))
            with connect(running.ws_url) as ws:
                assert _hello(ws)["role"] == "operator"
                ws.send(json.dumps({"type": "control", "action": action}))
                _until(ws, lambda m: m["type"] == "notice" and m["message"].startswith(answer))
                if action == "start":
                    for frame in second[:20]:
                        ws.send(json.dumps(dict(frame, type="frame")))
                    ws.send(json.dumps({"type": "control", "action": "discard"}))
                    _until(
                        ws,
                        lambda m: (
                            m["type"] == "notice" and m["message"].startswith("discarded by the operator")
                        ),
                    )

        outcomes = [asyncio.run(feed(running.ws_url, first, "hand", pace=None)).outcome]
        seen["after_first"] = {p.name: read_log(p) for p in find_logs(config.out_path)}
        seen["aside"] = [p.name for p in config.out_path.iterdir() if p.name.endswith(".part")]
        control("next", "scene 1")
        control("start", "recording")
        outcomes.append(asyncio.run(feed(running.ws_url, second, "hand", pace=None)).outcome)
        control("retry", "same scene again")
        outcomes.append(asyncio.run(feed(running.ws_url, again, "hand", pace=None)).outcome)
        control("next", "scene 2")
        outcomes.append(asyncio.run(feed(running.ws_url, first, "hand", pace=None)).outcome)
        seen["outcomes"] = outcomes
        seen["saved"] = list(running.server.session.saved)
    return seen


@pytest.mark.slow
def test_a_session_log_holds_the_kept_episodes_and_ingests_as_the_per_episode_logs(tmp_path):
    first = _in_order(log_frames(HAND_LOG)[1])
    other = samples_dir("hand-scripted") / "hand_cylinder_03.jsonl"
    second = _in_order(log_frames(other)[1])
    shift = first[-1]["t"] + 10.0 - second[0]["t"]  # the session's clock runs on
    second, again = ([dict(f, t=round(f["t"] + s, 6)) for f in second] for s in (shift, shift + 10.0))
    scenes = tmp_path / "scenes.json"
    scenes.write_text(
        json.dumps(
            [
                log_frames(HAND_LOG)[0]["scene"],
                log_frames(other)[0]["scene"],
                log_frames(HAND_LOG)[0]["scene"],
            ]
        )
    )
    runs = {}
    for session_log in (False, True):
        out = tmp_path / ("session" if session_log else "episodes")
        config = RecordConfig(
            stage="hand", out=str(out), scenes=str(scenes), operator="tester", session_log=session_log
        )
        runs[session_log] = _record_a_session(config, first, second, again)
        assert all(o is not None for o in runs[session_log]["outcomes"])
        assert (
            len(list((out / "discarded").glob("*.jsonl.discarded"))) == 1
        )  # kept aside, as without a session log
        assert runs[session_log]["aside"] == []
        assert not any(
            runs[session_log]["token"] in p.read_text() for p in out.rglob("*") if p.is_file()
        )  # the key is not in the data
    single, session = find_logs(tmp_path / "episodes"), find_logs(tmp_path / "session")
    stamp = session[0].name.split("-")[1] + "-" + session[0].name.split("-")[2]
    assert len(single) == 3 and [p.name for p in session] == [
        f"hand-{stamp}-session-tester.jsonl",
        f"hand-{stamp}-session2-tester.jsonl",
    ]
    assert [len(read_log(p).episodes) for p in session] == [
        2,
        1,
    ]  # the clock went back: the third episode starts the next log
    assert runs[True]["saved"] == [session[0], session[0], session[0], session[1]]
    logs = [read_log(p) for p in session]
    episodes = [e for log in logs for e in log.episodes]
    names = [e.header.episode.split("-", 3)[3] for e in episodes]  # the names less the session's start time
    assert names == [p.stem.split("-", 3)[3] for p in single] == ["000-tester", "001-tester", "002-tester"]
    assert [len(e.stream.t) for e in episodes] == [len(read_log(p).stream.t) for p in single]
    assert (
        episodes[1].stream.t[0] == again[0]["t"]
    )  # the retry replaced the scene's first take, as its own log is replaced
    kept = [o for i, o in enumerate(runs[False]["outcomes"]) if i != 1]
    outcomes = [{k: v for k, v in o.items() if k not in ("episode", "path")} for o in kept]
    assert [e.header.extra["live_outcome"] for e in episodes] == outcomes
    # after the first episode the session log on disk was already whole, that one episode in it
    (partial,) = runs[True]["after_first"].values()
    assert [e.header.episode for e in partial.episodes] == [
        episodes[0].header.episode
    ] and partial.warnings == []
    from vrdemo.dataset.loading import open_dataset

    a = open_dataset(ingest(session, out=tmp_path / "session_ds").version)
    b = open_dataset(ingest(single, out=tmp_path / "single_ds").version)
    assert a.num_episodes == b.num_episodes == 3
    assert np.array_equal(a.frames["action.discrete"], b.frames["action.discrete"])  # the same decisions
    assert np.array_equal(a.frames["episode_index"], b.frames["episode_index"])
    assert [m["scene"] for m in a.vrdemo_episodes] == [m["scene"] for m in b.vrdemo_episodes]
    assert [m["session"]["episode"] for m in a.vrdemo_episodes] == [0, 1, 0]

"""`vrdemo record` against what a broken headset or a hostile page can send: over-size and deep
messages, keys the server owns, floods, idle and slow connections, a rebound Host, random input."""

from __future__ import annotations

import asyncio
import json
import math
import socket
import time
import urllib.request

import orjson
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from hostile import get_with_host, json_values
from vrdemo.ingest.pipeline import ingest
from vrdemo.paths import samples_dir
from vrdemo.readers import find_logs, read_log
from vrdemo.record.config import RecordConfig
from vrdemo.record.feed import ServerThread, feed, log_frames
from vrdemo.record.server import MAX_PENDING_NOTICES, Channel, MessageRefused, parse_message

HAND_LOG = samples_dir("hand-scripted") / "hand_cube_00.jsonl"


def _frames() -> list[dict]:
    """The sample's frames in time order, once each, as a browser sends them."""
    latest = {f["t"]: f for f in log_frames(HAND_LOG)[1]}
    return [latest[t] for t in sorted(latest)]


def _config(tmp_path, **options) -> RecordConfig:
    header = log_frames(HAND_LOG)[0]
    scenes = tmp_path / "scenes.json"
    scenes.write_text(json.dumps([header["scene"]] * 3))
    return RecordConfig(stage="hand", out=str(tmp_path / "raw"), scenes=str(scenes), **options)


def _hello(ws, role="operator") -> None:
    ws.send(json.dumps({"type": "hello", "stage": "hand", "role": role}))
    _until(ws, lambda m: m["type"] == "state")


def _until(ws, predicate, limit=200) -> dict:
    for _ in range(limit):
        message = json.loads(ws.recv(timeout=20))
        if predicate(message):
            return message
    raise AssertionError("no such message")


def _notice(ws) -> str:
    return _until(ws, lambda m: m["type"] == "notice")["message"]


def _send_frame(ws, frame: dict) -> dict:
    """Send one frame; the state that answers it."""
    ws.send(json.dumps(dict(frame, type="frame")))
    return _until(ws, lambda m: m["type"] == "state" and m.get("input_t") == frame["t"])


def _status(running) -> dict:
    url = f"{running.url}/status.json?token={running.server.guard.token}"
    with urllib.request.urlopen(url, timeout=20) as response:
        return json.loads(response.read())


def _finish(running, frames: list[dict]) -> dict:
    """A new operator connection goes on with the running episode until it ends; its outcome."""
    result = asyncio.run(feed(running.ws_url, frames, "hand", pace=None, start=False))
    assert result.outcome is not None, result.notices
    return result.outcome


def test_over_limit_deep_and_non_finite_messages_get_notices_and_the_episode_goes_on(tmp_path):
    """Issue 35, cases 2 and 7: 300 KiB and 10 MB messages (today: closed, 1009 and 1006), 60 KB
    of '[' (today: dropped), NaN and 1e999: a notice each, the connection and the episode stay.
    A message beyond max_transport_bytes closes the connection unread; the episode waits for the
    next operator, who finishes it."""
    frames = _frames()
    with ServerThread(_config(tmp_path)) as running:
        with connect(running.ws_url, max_size=None) as ws:
            _hello(ws)
            ws.send(json.dumps({"type": "control", "action": "start"}))
            for frame in frames[:20]:
                _send_frame(ws, frame)
            ws.send(json.dumps(dict(frames[20], type="frame", padding="x" * 300 * 1024)))
            assert "over the limit of 65536; ignored" in _notice(ws)
            ws.send("y" * 10_000_000)
            assert "10000000 bytes is over the limit" in _notice(ws)
            ws.send("[" * 60_000)
            assert "nested more than 64 levels deep" in _notice(ws)
            text = json.dumps(dict(frames[20], type="frame"))
            ws.send(text.replace(str(frames[20]["t"]), "1e999", 1))
            assert "not JSON" in _notice(ws)
            ws.send(text.replace(str(frames[20]["joints"][0][0]), "NaN", 1))
            assert "not JSON" in _notice(ws)
            for frame in frames[20:30]:  # the same connection, the same episode
                assert _send_frame(ws, frame)["state"] == "recording"
            status = _status(running)
            assert status["frames_recorded"] == 30 and status["refused"] == 5
            ws.send("z" * (16 * 1024 * 1024 + 1))  # beyond the transport's limit: closed unread
            with pytest.raises(ConnectionClosed):
                for _ in range(50):
                    ws.recv(timeout=20)
            assert ws.close_code == 1009
        for _ in range(100):
            if _status(running)["paused"]:
                break
            time.sleep(0.05)
        assert _status(running)["paused"] and running.server.session.state == "recording"
        outcome = _finish(running, frames[30:])
    logs = find_logs(tmp_path / "raw")
    assert len(logs) == 1 and not (tmp_path / "raw" / "discarded").exists()
    assert outcome["path"] == str(logs[0])
    report = ingest(logs, out=tmp_path / "ds")
    assert report.episodes == 1 and report.warnings == []


def test_a_frame_carrying_a_key_the_server_owns_is_refused_and_the_session_log_ingests(tmp_path):
    """Issue 35, case 8: a frame with "marker": "episode_end" (or a header's "format") was written
    verbatim and broke the ingest of the server's own session log."""
    frames = _frames()
    with ServerThread(_config(tmp_path, session_log=True)) as running:
        with connect(running.ws_url) as ws:
            _hello(ws)
            ws.send(json.dumps({"type": "control", "action": "start"}))
            for frame in frames[:10]:
                _send_frame(ws, frame)
            ws.send(json.dumps(dict(frames[10], type="frame", marker="episode_end")))
            assert "may not carry 'marker'" in _notice(ws)
            ws.send(json.dumps(dict(frames[10], type="frame", format="vrdemo.raw_log", version=1)))
            assert "may not carry 'format', 'version'" in _notice(ws)
        _finish(running, frames[10:])
    (log,) = find_logs(tmp_path / "raw")
    lines = [json.loads(line) for line in log.read_text().splitlines()[1:]]
    assert [m["marker"] for m in lines if "marker" in m] == ["episode_start", "episode_end"]
    assert len(read_log(log).episodes) == 1
    report = ingest([log], out=tmp_path / "ds")
    assert report.episodes == 1 and report.warnings == []


def test_an_idle_operator_is_closed_with_a_notice_and_the_episode_waits(tmp_path):
    frames = _frames()
    with ServerThread(_config(tmp_path, idle_timeout_s=1.0)) as running:
        with connect(running.ws_url) as operator, connect(running.ws_url) as spectator:
            _hello(operator)
            _hello(spectator, role="spectator")
            operator.send(json.dumps({"type": "control", "action": "start"}))
            for frame in frames[:10]:
                _send_frame(operator, frame)
            assert "no message for 1 s" in _notice(operator)
            with pytest.raises(ConnectionClosed):
                for _ in range(50):
                    operator.recv(timeout=20)
            assert operator.close_code == 4002
            paused = _until(spectator, lambda m: m["type"] == "notice" and "paused" in m["message"])
            assert "sent nothing for 1 s" in paused["message"]
            time.sleep(1.5)
            spectator.ping().wait(5)  # a spectator only watches: it is never idle
            assert _status(running)["paused"] and _status(running)["frames_recorded"] == 10
        _finish(running, frames[10:])
    assert len(find_logs(tmp_path / "raw")) == 1 and not (tmp_path / "raw" / "discarded").exists()


def test_slow_connections_are_closed_and_the_server_keeps_answering(tmp_path):
    """Slow-loris: connections that send their request head a byte at a time are closed."""
    with ServerThread(_config(tmp_path, request_timeout_s=1.0)) as running:
        head = f"GET /status.json HTTP/1.1\r\nHost: 127.0.0.1:{running.port}\r\nX-Slow: ".encode()
        slow = [socket.create_connection(("127.0.0.1", running.port), timeout=10) for _ in range(20)]
        closed: set[int] = set()
        start = time.monotonic()
        for i in range(len(head) * 2):
            for k, s in enumerate(slow):
                if k in closed:
                    continue
                try:
                    s.send(head[i % len(head) : i % len(head) + 1])
                except OSError:
                    closed.add(k)
            assert _status(running)["clients"] == 0  # still answering
            s_ready = [s for k, s in enumerate(slow) if k not in closed]
            for k, s in enumerate(slow):
                if k in closed:
                    continue
                s.setblocking(False)
                try:
                    if s.recv(1) == b"":
                        closed.add(k)
                except BlockingIOError:
                    pass
                except OSError:
                    closed.add(k)
            if len(closed) == len(slow) or not s_ready:
                break
            time.sleep(0.1)
        elapsed = time.monotonic() - start
        for s in slow:
            s.close()
    assert len(closed) == 20, f"{len(closed)} of 20 closed after {elapsed:.1f} s"


@pytest.mark.parametrize("token", ["", None], ids=["no-token", "token"])
def test_a_rebound_host_is_refused_in_every_mode(token, tmp_path):
    """Issue 35, case 9: a DNS-rebound page (Host: evil.example:PORT, no Origin) read /status.json
    and / of a --no-token server."""
    with ServerThread(_config(tmp_path, token=token)) as running:
        port, key = running.port, running.server.guard.token
        query = f"?token={key}" if key else ""
        evil = f"evil.example:{port}"
        assert [get_with_host(port, path + query, evil) for path in ("/", "/status.json", "/app.js")] == [
            421
        ] * 3
        upgrade = {
            "Upgrade": "websocket",
            "Connection": "Upgrade",
            "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ==",
            "Sec-WebSocket-Version": "13",
        }
        assert get_with_host(port, "/ws" + query, evil, upgrade) == 421
        own = [
            get_with_host(port, "/status.json" + query, f"{name}:{port}")
            for name in ("localhost", "127.0.0.1")
        ]
        assert own == [200, 200]
        assert (
            get_with_host(port, "/status.json" + query, "localhost:1") == 421
        )  # another port: another server
        assert running.server.guard.refused["host"] == 5


def test_unsent_notices_are_bounded():
    class Socket:
        pass

    channel = Channel(Socket(), "operator")  # type: ignore[arg-type]
    for i in range(200):
        channel.put({"type": "notice", "level": "warning", "message": f"notice {i}"})
        channel.put({"type": "state", "state": "idle", "i": i})
    kinds = [kind for kind, _, _ in channel.pending]
    assert kinds.count("notice") == MAX_PENDING_NOTICES and kinds.count("state") == 1
    assert channel.notices_dropped == 200 - MAX_PENDING_NOTICES


# ------------------------------------------------------------------ property-based
FRAME = dict(_frames()[0], type="frame")


@st.composite
def mutated_frames(draw) -> str:
    """A frame message, broken in one of the ways a headset or a page might break it."""
    how = draw(st.sampled_from(["value", "key", "bytes", "nest", "any"]))
    frame = json.loads(json.dumps(FRAME))
    if how == "value":
        key = draw(st.sampled_from(sorted(frame)))
        if key != "type" and isinstance(frame[key], list) and frame[key] and draw(st.booleans()):
            index = draw(st.integers(0, len(frame[key]) - 1))
            frame[key][index] = draw(json_values())
        else:
            frame[key] = draw(json_values())
    elif how == "key":
        frame[draw(st.sampled_from(["marker", "format", "version", "extra", "t", "joints"]))] = draw(
            json_values()
        )
    elif how == "nest":
        depth = draw(st.integers(1, 3000))
        return "[" * depth + "]" * draw(st.integers(0, depth))
    elif how == "any":
        return json.dumps(draw(json_values()))
    text = json.dumps(frame)
    if how == "bytes":
        chars = list(text)
        for _ in range(draw(st.integers(1, 5))):
            position = draw(st.integers(0, len(chars) - 1))
            chars[position] = draw(st.sampled_from(list('[]{}",:0e.-x\\ NaI')))
        text = "".join(chars)
    return text


def _finite(value) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, dict):
        return all(_finite(v) for v in value.values())
    if isinstance(value, list):
        return all(_finite(v) for v in value)
    return True


@settings(max_examples=400, deadline=None)
@given(message=mutated_frames() | st.binary(max_size=300) | st.text(max_size=300))
def test_the_message_parser_accepts_or_refuses_cleanly(message):
    try:
        data = parse_message(message, 65536)
    except MessageRefused as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    assert isinstance(data, dict) and isinstance(data["type"], str) and _finite(data)
    assert data["type"] != "frame" or not {"marker", "format", "version"} & set(data)


def test_random_and_mutated_messages_over_the_socket_never_drop_the_connection(tmp_path):
    """Each message is either taken or refused with a notice: the connection stays, no error
    escapes the server, and nothing non-finite reaches the episode."""
    frames = _frames()
    with ServerThread(_config(tmp_path)) as running, connect(running.ws_url) as ws:
        _hello(ws)
        ws.send(json.dumps({"type": "control", "action": "start"}))
        _send_frame(ws, frames[0])
        clock = iter(range(1, 10**6))

        @settings(
            max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
        )
        @given(message=mutated_frames())
        def check(message):
            try:  # a frame later than the last, so that a good one is taken
                data = json.loads(message)
                if isinstance(data, dict) and isinstance(data.get("t"), float):
                    data["t"] = frames[0]["t"] + next(clock) * 0.005
                    message = json.dumps(data)
            except (ValueError, RecursionError):
                pass
            ws.send(message)
            ws.send(json.dumps({"type": "control", "action": "probe"}))  # answered after the message
            seen = []
            while True:
                answer = json.loads(ws.recv(timeout=20))
                seen.append(answer)
                if answer["type"] == "notice" and "unknown control 'probe'" in answer["message"]:
                    break
            errors = [m["message"] for m in seen if m["type"] == "notice" and m["level"] == "error"]
            assert errors == [], errors

        check()
        episode = running.server.session.episode
        records = [orjson.loads(r) for r in episode.records] if episode is not None else []
        assert _finite(records) and all("marker" not in r and "format" not in r for r in records)
        status = _status(running)
        assert status["operator"] and status["clients"] == 1

"""A headless operator: feeds a raw log's frames to a `vrdemo record` server over its WebSocket.

What the protocol test and `vrdemo bench record` use in place of a headset: the
log's frame records go out as they are (at the log's own pace, or as fast as the
server answers), and after the last one the final frame is repeated with the
clock running on until the episode ends, as a headset keeps sending while the
operator watches the skill and the force test.
"""

from __future__ import annotations

import asyncio
import json
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import aiohttp

from vrdemo.record.config import RecordConfig
from vrdemo.record.server import RecordServer, start_server
from vrdemo.record.session import RecordSession
from vrdemo.webguard import url_with_token


@dataclass
class FeedResult:
    outcome: dict | None
    sent: int
    round_trip_ms: list = field(default_factory=list)  # frame sent -> the state that answers it received
    server_ms: list = field(default_factory=list)
    notices: list = field(default_factory=list)
    scene: dict | None = None


def log_frames(path: str | Path) -> tuple[dict, list[dict]]:
    lines = Path(path).read_text().splitlines()
    return json.loads(lines[0]), [json.loads(line) for line in lines[1:] if line.strip()]


async def feed(
    url: str,
    frames: list[dict],
    stage: str,
    pace: float | None = 1.0,
    timeout: float = 60.0,
    start: bool = True,
) -> FeedResult:
    """Send `frames` as one episode; `pace` 1.0 is real time, None waits for each answer instead."""
    result = FeedResult(None, 0)
    sent_at: dict[float, float] = {}
    done = asyncio.Event()
    answered = asyncio.Event()
    async with aiohttp.ClientSession() as http, http.ws_connect(url, max_msg_size=0) as ws:
        await ws.send_json(
            {"type": "hello", "stage": stage, "role": "operator", "device": "vrdemo feed (headless operator)"}
        )

        async def listen():
            async for msg in ws:
                data = json.loads(msg.data)
                if data["type"] == "scene":
                    result.scene = data
                elif data["type"] == "notice":
                    result.notices.append(data)
                elif data["type"] == "state":
                    t = data.get("input_t")
                    if t in sent_at:
                        result.round_trip_ms.append((time.perf_counter() - sent_at.pop(t)) * 1000)
                        result.server_ms.append(data["server_ms"])
                        answered.set()
                    if data["state"] == "done" and data.get("outcome"):
                        result.outcome = data["outcome"]
                        done.set()
                    elif (
                        data["state"] == "idle"
                        and result.sent
                        and not done.is_set()
                        and any(
                            "discard" in n["message"] or "disconnect" in n["message"] for n in result.notices
                        )
                    ):
                        done.set()

        listener = asyncio.create_task(listen())
        if start:
            await ws.send_json({"type": "control", "action": "start"})
        deadline = time.perf_counter() + timeout
        interval = (frames[-1]["t"] - frames[0]["t"]) / max(len(frames) - 1, 1)
        t0, wall0 = frames[0]["t"], time.perf_counter()
        k = 0
        while not done.is_set() and time.perf_counter() < deadline:
            frame = dict(frames[min(k, len(frames) - 1)])
            if k >= len(frames):
                frame["t"] = round(frames[-1]["t"] + (k - len(frames) + 1) * interval, 6)
            if pace is not None:
                delay = wall0 + (frame["t"] - t0) / pace - time.perf_counter()
                if delay > 0:
                    await asyncio.sleep(delay)
            answered.clear()
            sent_at[frame["t"]] = time.perf_counter()
            await ws.send_str(json.dumps(dict(frame, type="frame"), separators=(",", ":")))
            result.sent += 1
            k += 1
            if pace is None:
                try:
                    await asyncio.wait_for(answered.wait(), 5.0)
                except asyncio.TimeoutError:
                    pass
        await asyncio.sleep(0.05)
        listener.cancel()
    return result


class ServerThread:
    """A record server on a free localhost port in a background thread (tests, bench)."""

    def __init__(self, config: RecordConfig, ingest_config=None):
        self.config = config
        self.ingest_config = (
            ingest_config  # what the live robot follows (IngestConfig); the defaults when None
        )
        self.server: RecordServer | None = None
        self.port = 0
        self._loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._error: BaseException | None = None

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        try:
            session = RecordSession(self.config, self.ingest_config) if self.ingest_config else None
            self.server = RecordServer(self.config, session)
            self._runner, self.port = self._loop.run_until_complete(start_server(self.server, "127.0.0.1", 0))
        except BaseException as exc:  # noqa: BLE001 - handed to the caller
            self._error = exc
            self._ready.set()
            return
        self._ready.set()
        self._loop.run_forever()
        self._loop.run_until_complete(self._runner.cleanup())

    def __enter__(self) -> "ServerThread":
        self._thread.start()
        self._ready.wait(60)
        if self._error is not None:
            raise self._error
        return self

    def __exit__(self, *exc) -> None:
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(30)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def page_url(self, host: str = "127.0.0.1", **params: str) -> str:
        """The page's URL as `vrdemo record` prints it (with the token); `params` join its query."""
        assert self.server is not None, "the server thread is not started"
        return self.server.page_url(host, self.port, **params)

    @property
    def ws_url(self) -> str:
        assert self.server is not None, "the server thread is not started"
        return url_with_token(f"ws://127.0.0.1:{self.port}/ws", self.server.guard.token)

"""`vrdemo record`'s server: the WebXR page, and a WebSocket that drives the live env.

Protocol (JSON text messages, version 1; docs/record.md):

  client -> server  {"type": "hello", "stage": "hand", "role": "operator" | "spectator", "device": "..."}
                    {"type": "frame", ...a raw-log frame record (docs/raw-log-format.md)}
                    {"type": "control", "action": "toggle" | "start" | "discard" | "next" | "retry"}
  server -> client  {"type": "welcome", "role": ..., "stage": ..., "protocol": 1}
                    {"type": "scene", geoms, anchor, xr_from_robot, ...}   once per scene
                    {"type": "state", status, poses, input_t, server_ms, ...}  after input is processed
                    {"type": "notice", "level": "info" | "warning" | "error", "message": "..."}

Only the server's own page may connect, and only with the session token (vrdemo.webguard):
a WebSocket handshake from another origin gets 403, one without the token 401, before any
message. The first authenticated operator drives; later clients watch (spectators).
Frames wait in a short queue; beyond `input_backlog` the oldest are dropped and counted,
and each client gets only the newest state (an unsent one is replaced), so neither input
nor output queues without bound. Controls are never dropped and keep their order.
"""

from __future__ import annotations

import asyncio
import json
import logging
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

from aiohttp import WSMsgType, web

from vrdemo.readers import LogError
from vrdemo.record.config import RecordConfig
from vrdemo.record.session import RecordSession
from vrdemo.webguard import Guard, local_hosts, new_token, url_with_token

PROTOCOL = 1
WEB_ROOT = Path(__file__).parent / "web"
SCRIPTS = (
    "app.js",
    "emulate.js",
)  # the built bundle: served without the token (no secret in it); the origin is still checked
PUBLIC = {f"/{name}" for name in SCRIPTS} | {
    "/favicon.ico"
}  # a browser asks for the icon without the query: a quiet 404


@dataclass
class Item:
    kind: str  # frame | control
    data: dict
    received: float


@dataclass
class Channel:
    """One connected client and its latest unsent message (latest wins)."""

    ws: web.WebSocketResponse
    role: str
    pending: list = field(default_factory=list)  # (type, text, received): at most one state; others in order
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    sender: asyncio.Task | None = None

    def put(self, message: dict, received: float | None = None, text: str | None = None) -> None:
        kind = message.get("type")
        if kind == "state":
            self.pending = [m for m in self.pending if m[0] != "state"]
        self.pending.append((kind, text or json.dumps(message, separators=(",", ":")), received))
        self.wake.set()


@dataclass
class Stats:
    frames: int = 0
    dropped_backlog: int = 0
    refused: int = 0
    latency_ms: list = field(default_factory=list)  # frame received -> its state handed to the socket
    processing_ms: list = field(default_factory=list)  # frame received -> its state built


class RecordServer:
    def __init__(self, config: RecordConfig, session: RecordSession | None = None):
        self.config = config
        self.session = session or RecordSession(config)
        self.channels: list[Channel] = []
        self.operator: Channel | None = None
        self.queue: deque[Item] = deque()
        self.work = asyncio.Event()
        self.stats = Stats()
        self._processor: asyncio.Task | None = None
        token = new_token() if config.token is None else (config.token or None)
        self.guard = Guard(token=token, public=PUBLIC, logger="vrdemo.record")
        self.scheme = "http"

    def page_url(self, host: str, port: int, **params: str) -> str:
        """The page's address, with the token: what the command prints and the browser opens."""
        return url_with_token(f"{self.scheme}://{host}:{port}/", self.guard.token, **params)

    # ------------------------------------------------------------------ app
    def app(self) -> web.Application:
        app = web.Application()
        self.guard.install(app)
        app.router.add_get("/", self.index)
        app.router.add_get("/ws", self.websocket)
        app.router.add_get("/status.json", self.status)
        app.router.add_get("/{name:(app|emulate)\\.js}", self.script)
        app.on_startup.append(self._start)
        app.on_shutdown.append(self._stop)
        return app

    async def _start(self, app) -> None:
        self._processor = asyncio.create_task(self._process())

    async def _stop(self, app) -> None:
        for channel in list(self.channels):
            await channel.ws.close()
        if self._processor is not None:
            self._processor.cancel()
        self.session.close()

    async def index(self, request: web.Request) -> web.Response:
        # the token is in this page's URL: keep it out of caches and of any Referer
        return web.FileResponse(
            WEB_ROOT / "index.html", headers={"Cache-Control": "no-store", "Referrer-Policy": "no-referrer"}
        )

    async def script(self, request: web.Request) -> web.StreamResponse:
        path = WEB_ROOT / "dist" / request.match_info["name"]
        if not path.is_file():
            message = f"// vrdemo record: the web app is not built ({path} is missing). Run `make web` (Node.js 20 + npm).\n"
            return web.Response(
                text=message + f"document.body.innerText = {json.dumps(message)};",
                content_type="application/javascript",
                status=503,
            )
        return web.FileResponse(path, headers={"Cache-Control": "no-cache"})

    async def status(self, request: web.Request) -> web.Response:
        s = self.session
        return web.json_response(
            {
                "stage": s.stage,
                "state": s.state,
                "episode": s.episode_name,
                "saved": [str(p) for p in s.saved],
                "discarded": [str(p) for p in s.discarded],
                "frames": self.stats.frames,
                "dropped_backlog": self.stats.dropped_backlog,
                "refused": self.stats.refused,
                "operator": self.operator is not None,
                "clients": len(self.channels),
            }
        )

    # ------------------------------------------------------------ websocket
    async def websocket(self, request: web.Request) -> web.WebSocketResponse:
        ws = web.WebSocketResponse(max_msg_size=4 * self.config.max_message_bytes, heartbeat=20)
        await ws.prepare(request)
        channel: Channel | None = None
        try:
            async for msg in ws:
                if msg.type != WSMsgType.TEXT:
                    if msg.type == WSMsgType.BINARY:
                        await ws.send_json(
                            _notice("warning", "binary messages are not part of the protocol; send JSON text")
                        )
                    continue
                if len(msg.data) > self.config.max_message_bytes:
                    self.stats.refused += 1
                    await ws.send_json(
                        _notice(
                            "warning",
                            f"a message of {len(msg.data)} bytes is over the limit of {self.config.max_message_bytes}; ignored",
                        )
                    )
                    continue
                try:
                    data = json.loads(msg.data)
                except json.JSONDecodeError as exc:
                    self.stats.refused += 1
                    await ws.send_json(
                        _notice(
                            "warning", f"a message is not JSON ({exc.msg} at column {exc.colno}); ignored"
                        )
                    )
                    continue
                if not isinstance(data, dict) or not isinstance(data.get("type"), str):
                    self.stats.refused += 1
                    await ws.send_json(
                        _notice("warning", "a message must be a JSON object with a 'type'; ignored")
                    )
                    continue
                if channel is None:
                    channel = await self._hello(ws, data)
                    if channel is None:
                        break
                    continue
                self._receive(channel, data)
        finally:
            if channel is not None:
                await self._leave(channel)
        return ws

    async def _hello(self, ws: web.WebSocketResponse, data: dict) -> Channel | None:
        if data["type"] != "hello":
            await ws.send_json(
                _notice("error", 'the first message must be a hello: {"type": "hello", "stage": ...}')
            )
            await ws.close(code=4000, message=b"hello expected")
            return None
        stage = data.get("stage", self.session.stage)
        if stage != self.session.stage:
            await ws.send_json(
                _notice(
                    "error",
                    f"this server records the {self.session.stage} stage, the page asked for {stage!r}; "
                    f"restart with `vrdemo record --stage {stage}` or open the right page",
                )
            )
            await ws.close(code=4001, message=b"stage mismatch")
            return None
        role = "spectator" if data.get("role") == "spectator" or self.operator is not None else "operator"
        channel = Channel(ws, role)
        channel.sender = asyncio.create_task(self._send(channel))
        self.channels.append(channel)
        channel.put(
            {
                "type": "welcome",
                "role": role,
                "stage": self.session.stage,
                "protocol": PROTOCOL,
                "operator": self.config.operator,
                "hand": self.config.hand,
            }
        )
        if role == "operator":
            self.operator = channel
            device = str(data.get("device") or "")[:120]
            if device:
                self.session.device = device
        elif data.get("role") != "spectator":
            channel.put(
                _notice(
                    "warning",
                    "another operator is connected: you are watching (spectator); your input is ignored",
                )
            )
        channel.put(self.session.scene_message())
        channel.put(self.session.state_message())
        return channel

    def _receive(self, channel: Channel, data: dict) -> None:
        kind = data["type"]
        if kind not in ("frame", "control"):
            channel.put(_notice("warning", f"unknown message type {kind!r}; ignored"))
            return
        if channel is not self.operator:
            self.stats.refused += 1
            channel.put(_notice("warning", "spectators cannot send frames or controls"))
            return
        self.queue.append(Item(kind, data, time.perf_counter()))
        frames = sum(1 for item in self.queue if item.kind == "frame")
        while frames > self.config.input_backlog:
            oldest = next(item for item in self.queue if item.kind == "frame")
            self.queue.remove(oldest)
            self.stats.dropped_backlog += 1
            frames -= 1
        self.work.set()

    async def _leave(self, channel: Channel) -> None:
        if channel in self.channels:
            self.channels.remove(channel)
        if channel.sender is not None:
            channel.sender.cancel()
        if channel is self.operator:
            self.operator = None
            self.queue.clear()
            if self.session.state == "recording":
                message = self.session.abandon("the client disconnected mid-episode")
                self._broadcast(_notice("warning", message))
                self._broadcast(self.session.scene_message())
                self._broadcast(self.session.state_message())

    # ------------------------------------------------------------ processing
    async def _process(self) -> None:
        while True:
            await self.work.wait()
            self.work.clear()
            last_frame: Item | None = None
            scene_before = (self.session.scene_index, self.session.state)
            while self.queue:
                item = self.queue.popleft()
                try:
                    if item.kind == "frame":
                        last_frame = item
                        self._frame(item)
                    else:
                        self._control(item)
                except Exception as exc:  # noqa: BLE001 - e.g. the disk is full: say so, keep serving
                    logging.getLogger("vrdemo.record").exception("processing a %s failed", item.kind)
                    self._broadcast(
                        _notice(
                            "error",
                            f"the server could not process a {item.kind}: {type(exc).__name__}: {exc}",
                        )
                    )
            if self.operator is None and last_frame is None:
                continue
            if (
                self.session.scene_index,
                self.session.state,
            ) != scene_before and self.session.state == "idle":
                self._broadcast(self.session.scene_message())
            state = self.session.state_message()
            if last_frame is not None:
                state["input_t"] = last_frame.data.get("t")
                state["server_ms"] = round((time.perf_counter() - last_frame.received) * 1000, 2)
                self.stats.processing_ms.append(state["server_ms"])
            self._broadcast(state, last_frame.received if last_frame is not None else None)
            await asyncio.sleep(0)

    def _frame(self, item: Item) -> None:
        self.stats.frames += 1
        record = {k: v for k, v in item.data.items() if k != "type"}
        try:
            before = self.session.state
            self.session.frame(record)
            if before == "recording" and self.session.state == "done":
                outcome = self.session.last_outcome or {}
                word = "success" if outcome.get("success") else "failed"
                self._broadcast(
                    _notice("info", f"episode {outcome.get('episode')}: {word}; saved {outcome.get('path')}")
                )
        except LogError as exc:
            self.stats.refused += 1
            if self.operator is not None:
                self.operator.put(_notice("warning", f"frame ignored: {exc.problem}"))

    def _control(self, item: Item) -> None:
        try:
            message = self.session.control(str(item.data.get("action")))
        except ValueError as exc:
            message = str(exc)
        self._broadcast(_notice("info", message))

    def _broadcast(self, message: dict, received: float | None = None) -> None:
        text = json.dumps(message, separators=(",", ":"))
        for channel in self.channels:
            channel.put(message, received, text)

    async def _send(self, channel: Channel) -> None:
        try:
            while True:
                await channel.wake.wait()
                channel.wake.clear()
                while channel.pending:
                    _, text, received = channel.pending.pop(0)
                    await channel.ws.send_str(text)
                    if received is not None and channel is self.operator:
                        self.stats.latency_ms.append((time.perf_counter() - received) * 1000)
        except (ConnectionResetError, asyncio.CancelledError):
            return


def _notice(level: str, message: str) -> dict:
    return {"type": "notice", "level": level, "message": message}


async def start_server(
    server: RecordServer, host: str, port: int, ssl_context=None
) -> tuple[web.AppRunner, int]:
    """Start serving (port 0 picks a free one); returns the runner and the port. Pages are
    allowed from the origins the server is reached by on that port (and config.allow_origins)."""
    runner = web.AppRunner(server.app(), access_log=None)
    await runner.setup()
    site = web.TCPSite(runner, host, port, ssl_context=ssl_context)
    await site.start()
    bound = site._server.sockets[0].getsockname()[1]
    server.scheme = "https" if ssl_context is not None else "http"
    server.guard.serve_at(server.scheme, bound, local_hosts(host), extra=server.config.allow_origins)
    return runner, bound

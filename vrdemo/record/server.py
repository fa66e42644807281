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

What a client sends is data from a page that may be broken or hostile (docs/record.md):
every message goes through `parse_message` (the strict decoder, vrdemo.jsonsafe: finite
numbers, bounded nesting; the size limit; no key the server writes into a log itself), and
a refusal is a notice naming the message's number; the connection and the episode stay.
The socket's reader only parses and queues: the env and the log writer run in one worker
thread, so the event loop (the page, /status.json, the other clients) never waits on a
MuJoCo step or a file. Frames wait in a short queue; beyond `input_backlog` the oldest are
dropped and counted; controls are never dropped and keep their order (beyond
`MAX_QUEUED_CONTROLS` the reader stops reading the socket until the worker catches up).
Each client gets only the newest state (an unsent one is replaced) and at most
`MAX_PENDING_NOTICES` unsent notices, so neither input nor output queues without bound.
An operator who disconnects mid-episode (or is closed as idle, or sent a message over
`max_transport_bytes`) leaves the episode paused, never discarded: the next operator resumes it.
"""

from __future__ import annotations

import asyncio
import json
import logging
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, cast

from aiohttp import WSMsgType, web

from vrdemo import jsonsafe
from vrdemo.readers import LogError
from vrdemo.record.config import RecordConfig
from vrdemo.record.session import RecordSession
from vrdemo.webguard import Guard, app_runner, local_hosts, new_token, url_with_token

PROTOCOL = 1
WEB_ROOT = Path(__file__).parent / "web"
SCRIPTS = (
    "app.js",
    "emulate.js",
)  # the built bundle: served without the token (no secret in it); the origin is still checked
PUBLIC = {f"/{name}" for name in SCRIPTS} | {
    "/favicon.ico"
}  # a browser asks for the icon without the query: a quiet 404
# Keys the server itself writes into a raw log: a frame carrying one could pass for a session
# log's episode marker or a header, and break the ingest of the server's own log.
SERVER_KEYS = ("marker", "format", "version")
MAX_QUEUED_CONTROLS = 64
MAX_PENDING_NOTICES = 32
KEPT_TIMINGS = 20_000  # latency samples kept for the bench (the newest)
IDLE_CLOSE = 4002
YIELD_EVERY_S = 0.002  # a reader with messages buffered hands the loop on at least this often


class MessageRefused(ValueError):
    """A message the protocol does not take; the text says why (the caller adds its number)."""


def parse_message(raw: bytes | str, limit: int) -> dict:
    """One client message: a JSON object with a string `type`, at most `limit` bytes, strictly
    decoded; a frame may not carry a key the server owns. MessageRefused says what is wrong."""
    size = len(raw.encode() if isinstance(raw, str) else raw)
    if size > limit:
        raise MessageRefused(f"{size} bytes is over the limit of {limit}")
    try:
        data = jsonsafe.loads(raw)
    except jsonsafe.JSONInputError as exc:
        where = f" at line {exc.line}, column {exc.column}" if exc.column else ""
        raise MessageRefused(f"not JSON ({exc.message}{where})") from None
    if not isinstance(data, dict) or not isinstance(data.get("type"), str):
        raise MessageRefused("a message must be a JSON object with a 'type'")
    if data["type"] == "frame":
        owned = [key for key in SERVER_KEYS if key in data]
        if owned:
            raise MessageRefused(
                f"a frame may not carry {', '.join(map(repr, owned))}: the server writes "
                f"{'that key' if len(owned) == 1 else 'those keys'} into the log itself"
            )
    return data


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
    notices_dropped: int = 0  # notices not queued: the client is not reading them

    def put(self, message: dict, received: float | None = None, text: str | None = None) -> None:
        kind = message.get("type")
        if kind == "state":
            self.pending = [m for m in self.pending if m[0] != "state"]
        elif kind == "notice" and sum(1 for m in self.pending if m[0] == "notice") >= MAX_PENDING_NOTICES:
            self.notices_dropped += 1
            return
        self.pending.append((kind, text or json.dumps(message, separators=(",", ":")), received))
        self.wake.set()


@dataclass
class Stats:
    frames: int = 0
    dropped_backlog: int = 0
    refused: int = 0
    latency_ms: deque = field(
        default_factory=lambda: deque(maxlen=KEPT_TIMINGS)
    )  # frame received -> its state handed to the socket
    processing_ms: deque = field(
        default_factory=lambda: deque(maxlen=KEPT_TIMINGS)
    )  # frame received -> its state built


# What the worker hands back to the event loop: (to whom: "all" | "operator", message, received)
Outbox = list[tuple[str, dict, float | None]]


class RecordServer:
    def __init__(self, config: RecordConfig, session: RecordSession | None = None):
        self.config = config
        self.session = session or RecordSession(config)
        self.channels: list[Channel] = []
        self.operator: Channel | None = None
        self.queue: deque[Item] = deque()
        self.queued_frames = 0
        self.queued_controls = 0
        self.work = asyncio.Event()
        self.drained = asyncio.Event()
        self.stats = Stats()
        self._processor: asyncio.Task | None = None
        # the session (env, logs) is only ever touched from this one thread
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="vrdemo-record")
        self._paused_by: str | None = None  # why the last operator left a running episode
        token = new_token() if config.token is None else (config.token or None)
        self.guard = Guard(token=token, public=PUBLIC, logger="vrdemo.record")
        self.scheme = "http"

    def page_url(self, host: str, port: int, **params: str) -> str:
        """The page's address, with the token: what the command prints and the browser opens."""
        return url_with_token(f"{self.scheme}://{host}:{port}/", self.guard.token, **params)

    async def in_worker(self, function: Callable[..., Any], *args) -> Any:
        """Run `function` on the session's thread."""
        return await asyncio.get_running_loop().run_in_executor(self._worker, function, *args)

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
        await self.in_worker(self.session.close)
        self._worker.shutdown(wait=True)

    async def index(self, request: web.Request) -> web.StreamResponse:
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
        episode = s.episode
        return web.json_response(
            {
                "stage": s.stage,
                "state": s.state,
                "episode": s.episode_name,
                "frames_recorded": episode.frame_count if episode is not None else 0,
                "paused": s.state == "recording" and self.operator is None,
                "saved": [str(p) for p in list(s.saved)],
                "discarded": [str(p) for p in list(s.discarded)],
                "frames": self.stats.frames,
                "dropped_backlog": self.stats.dropped_backlog,
                "dropped_rate": episode.crowded if episode is not None else 0,
                "refused": self.stats.refused,
                "operator": self.operator is not None,
                "clients": len(self.channels),
            }
        )

    # ------------------------------------------------------------ websocket
    async def websocket(self, request: web.Request) -> web.WebSocketResponse:
        ws = web.WebSocketResponse(
            max_msg_size=self.config.max_transport_bytes, heartbeat=20, decode_text=False
        )
        await ws.prepare(request)
        channel: Channel | None = None
        loop = asyncio.get_running_loop()
        number = 0
        last_message = loop.time()
        why = "it disconnected"  # why the connection ends, for a paused episode's notice
        last_yield = last_message
        try:
            while True:
                idle_watch = channel is None or channel is self.operator
                try:
                    if idle_watch:
                        async with asyncio.timeout_at(last_message + self.config.idle_timeout_s):
                            msg = await ws.receive()
                    else:
                        msg = await ws.receive()
                except TimeoutError:
                    why = f"it sent nothing for {self.config.idle_timeout_s:g} s"
                    await self._close_idle(ws, channel)
                    break
                if msg.type in (WSMsgType.CLOSE, WSMsgType.CLOSING, WSMsgType.CLOSED):
                    break
                if msg.type == WSMsgType.ERROR:
                    why = f"its connection failed: {msg.data}"
                    logging.getLogger("vrdemo.record").warning(
                        "closed a connection from %s: %s", request.remote, msg.data
                    )
                    break
                last_message = loop.time()
                number += 1
                if msg.type != WSMsgType.TEXT:
                    self.stats.refused += 1
                    await self._notify(
                        ws,
                        channel,
                        f"message {number}: binary messages are not part of the protocol; send JSON text",
                    )
                    continue
                try:
                    data = parse_message(msg.data, self.config.max_message_bytes)
                except MessageRefused as exc:
                    self.stats.refused += 1
                    await self._notify(ws, channel, f"message {number}: {exc}; ignored")
                    continue
                if channel is None:
                    channel = await self._hello(ws, data)
                    if channel is None:
                        break
                    continue
                self._receive(channel, data)
                if self.queued_controls >= MAX_QUEUED_CONTROLS:
                    self.drained.clear()
                    await (
                        self.drained.wait()
                    )  # backpressure: the socket is not read until the worker catches up
                elif loop.time() - last_yield > YIELD_EVERY_S:
                    await asyncio.sleep(0)  # a flood of buffered messages must not hold the loop
                    last_yield = loop.time()
        finally:
            if channel is not None:
                await self._leave(channel, why)
        return ws

    async def _notify(self, ws: web.WebSocketResponse, channel: Channel | None, text: str) -> None:
        if channel is not None:
            channel.put(_notice("warning", text))
        else:
            await ws.send_json(_notice("warning", text))

    async def _close_idle(self, ws: web.WebSocketResponse, channel: Channel | None) -> None:
        text = f"no message for {self.config.idle_timeout_s:g} s: the connection is closed" + (
            " (the episode being recorded waits for a reconnect)" if self.session.state == "recording" else ""
        )
        if channel is not None and channel.sender is not None:
            channel.sender.cancel()
        try:
            await ws.send_json(_notice("warning", text))
        except ConnectionError:
            pass
        await ws.close(code=IDLE_CLOSE, message=b"idle")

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
                    f"this server records the {self.session.stage} stage, the page asked for {str(stage)[:40]!r}; "
                    f"restart with `vrdemo record --stage {str(stage)[:40]}` or open the right page",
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
        resumed = None
        if role == "operator":
            self.operator = channel
            device = str(data.get("device") or "")[:120]
            resumed = await self.in_worker(self._operator_joins, device)
        elif data.get("role") != "spectator":
            channel.put(
                _notice(
                    "warning",
                    "another operator is connected: you are watching (spectator); your input is ignored",
                )
            )
        scene, state = await self.in_worker(
            lambda: (self.session.scene_message(), self.session.state_message())
        )
        channel.put(scene)
        channel.put(state)
        if resumed is not None:
            why = f" (the last operator left: {self._paused_by})" if self._paused_by else ""
            self._broadcast(_notice("info", resumed + why))
            self._paused_by = None
        return channel

    def _operator_joins(self, device: str) -> str | None:
        """On the session's thread: a new operator; the notice of a resumed episode, if one runs."""
        if device and self.session.state != "recording":  # a running episode's header keeps its device
            self.session.device = device
        return self.session.resume()

    def _receive(self, channel: Channel, data: dict) -> None:
        kind = data["type"]
        if kind not in ("frame", "control"):
            channel.put(_notice("warning", f"unknown message type {kind[:40]!r}; ignored"))
            return
        if channel is not self.operator:
            self.stats.refused += 1
            channel.put(_notice("warning", "spectators cannot send frames or controls"))
            return
        self.queue.append(Item(kind, data, time.perf_counter()))
        if kind == "frame":
            self.queued_frames += 1
        else:
            self.queued_controls += 1
        while self.queued_frames > self.config.input_backlog:
            oldest = next(item for item in self.queue if item.kind == "frame")
            self.queue.remove(oldest)
            self.stats.dropped_backlog += 1
            self.queued_frames -= 1
        self.work.set()

    async def _leave(self, channel: Channel, why: str) -> None:
        if channel in self.channels:
            self.channels.remove(channel)
        if channel.sender is not None:
            channel.sender.cancel()
        if channel is self.operator:
            self.operator = None
            self.queue.clear()
            self.queued_frames = self.queued_controls = 0
            self.drained.set()
            self._paused_by = why if self.session.state == "recording" else None
            if self._paused_by:
                self._broadcast(
                    _notice(
                        "warning",
                        f"the operator left mid-episode ({why}): {self.session.episode_name} is paused, "
                        "kept until an operator reconnects and goes on, or discards it",
                    )
                )

    # ------------------------------------------------------------ processing
    async def _process(self) -> None:
        loop = asyncio.get_running_loop()
        # At most one batch per 1/max_frame_rate: a headset's frames (72-120 Hz) never wait, a
        # flood's are thinned in the queue instead of each costing a state built and sent.
        spacing = 1.0 / self.config.max_frame_rate
        last_batch = -spacing
        while True:
            await self.work.wait()
            wait = last_batch + spacing - loop.time()
            if wait > 0:
                await asyncio.sleep(wait)
            last_batch = loop.time()
            self.work.clear()
            items = list(self.queue)
            self.queue.clear()
            self.queued_frames = self.queued_controls = 0
            self.drained.set()
            if not items:
                continue
            outbox = await self.in_worker(self._handle, items)
            for to, message, received in outbox:
                if to == "all":
                    self._broadcast(message, received)
                elif self.operator is not None:
                    self.operator.put(message, received)

    def _handle(self, items: list[Item]) -> Outbox:
        """On the session's thread: apply the queued frames and controls; what to send."""
        outbox: Outbox = []
        last_frame: Item | None = None
        scene_before = (self.session.scene_index, self.session.state)
        for item in items:
            try:
                if item.kind == "frame":
                    last_frame = item
                    self._frame(item, outbox)
                else:
                    self._control(item, outbox)
            except Exception as exc:  # noqa: BLE001 - e.g. the disk is full: say so, keep serving
                logging.getLogger("vrdemo.record").exception("processing a %s failed", item.kind)
                outbox.append(
                    (
                        "all",
                        _notice(
                            "error",
                            f"the server could not process a {item.kind}: {type(exc).__name__}: {exc}",
                        ),
                        None,
                    )
                )
        if (
            self.session.scene_index,
            self.session.state,
        ) != scene_before and self.session.state == "idle":
            outbox.append(("all", self.session.scene_message(), None))
        state = self.session.state_message()
        if last_frame is not None:
            state["input_t"] = last_frame.data.get("t")
            state["server_ms"] = round((time.perf_counter() - last_frame.received) * 1000, 2)
            self.stats.processing_ms.append(state["server_ms"])
        outbox.append(("all", state, last_frame.received if last_frame is not None else None))
        return outbox

    def _frame(self, item: Item, outbox: Outbox) -> None:
        self.stats.frames += 1
        record = {k: v for k, v in item.data.items() if k != "type"}
        try:
            before = self.session.state
            self.session.frame(record)
            if before == "recording" and self.session.state == "done":
                outcome = self.session.last_outcome or {}
                word = "success" if outcome.get("success") else "failed"
                outbox.append(
                    (
                        "all",
                        _notice(
                            "info", f"episode {outcome.get('episode')}: {word}; saved {outcome.get('path')}"
                        ),
                        None,
                    )
                )
        except LogError as exc:
            self.stats.refused += 1
            outbox.append(("operator", _notice("warning", f"frame ignored: {exc.problem}"), None))

    def _control(self, item: Item, outbox: Outbox) -> None:
        try:
            message = self.session.control(str(item.data.get("action"))[:40])
        except ValueError as exc:
            message = str(exc)
        outbox.append(("all", _notice("info", message), None))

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
                if channel.notices_dropped:
                    dropped, channel.notices_dropped = channel.notices_dropped, 0
                    await channel.ws.send_json(
                        _notice("warning", f"{dropped} more notices were not sent (too many at once)")
                    )
        except (ConnectionError, asyncio.CancelledError):
            return


def _notice(level: str, message: str) -> dict:
    return {"type": "notice", "level": level, "message": message}


async def start_server(
    server: RecordServer, host: str, port: int, ssl_context=None
) -> tuple[web.AppRunner, int]:
    """Start serving (port 0 picks a free one); returns the runner and the port. Pages are
    allowed from the origins the server is reached by on that port (and config.allow_origins)."""
    runner = app_runner(server.app(), server.config.request_timeout_s)
    await runner.setup()
    site = web.TCPSite(runner, host, port, ssl_context=ssl_context)
    await site.start()
    # once started, the site holds what `loop.create_server` returned: a `Server`, with its sockets
    bound = cast(asyncio.Server, site._server).sockets[0].getsockname()[1]
    server.scheme = "https" if ssl_context is not None else "http"
    server.guard.serve_at(server.scheme, bound, local_hosts(host), extra=server.config.allow_origins)
    return runner, bound

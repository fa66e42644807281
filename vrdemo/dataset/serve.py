"""`vrdemo viz serve`: a local web app over every episode of a dataset version.

A table of all episodes sortable by every quality score (quality.py), and per
episode the report's plots (report.py: theta vs tau, the action raster, the
contacts, the object's motion) and a 3D replay (the episode stepped again in
its MuJoCo env from the recorded scene and actions; the page draws the geoms
with the record page's three.js code) with a frame slider. Episodes are flagged
with a reason into a flag file beside the version (flags.py; the version itself
never changes), and one click writes a new version without them (the same
`filter_dataset` as `vrdemo edit filter --flags FILE`).

It writes new versions, so it takes the record server's protection (vrdemo.webguard):
bound to localhost, only its own page (same origin) may call it, and every call but
the script needs the session token of the printed URL.

API (JSON): GET /api/dataset, GET /api/episodes/{e}/plots, GET /api/episodes/{e}/replay,
POST /api/flags {episode, reason} (an empty reason unflags), POST /api/filter; and
GET /api/episodes/{e}/video/{camera}: the episode's camera video (MP4), where the dataset has one.
"""

from __future__ import annotations

import asyncio
import html
import json
from pathlib import Path
from typing import cast

import mujoco
import numpy as np
from aiohttp import web

from vrdemo import jsonsafe
from vrdemo.dataset import report
from vrdemo.dataset.edit import filter_dataset
from vrdemo.dataset.flags import flag, flags_path, read_flags, write_flags
from vrdemo.dataset.loading import Dataset, DatasetError, open_dataset, stage_frames
from vrdemo.dataset.quality import assess
from vrdemo.envs.batch import SceneRecord
from vrdemo.envs.scene_geoms import describe_geoms, geom_poses, visible_geoms
from vrdemo.webguard import Guard, app_runner, local_hosts, new_token, url_with_token

WEB = Path(__file__).parent / "web"
BUNDLE = (
    Path(__file__).parents[1] / "record" / "web" / "dist" / "viz.js"
)  # built by `make web` with the record page's three.js
PUBLIC = {"/viz.js", "/favicon.ico"}
MAX_BODY_BYTES = 64 * 1024  # a flag is an episode number and a reason of at most 500 characters
BODY_DEPTH = 4  # {episode, reason}: nothing in a body nests
REQUEST_TIMEOUT_S = 5.0  # a connection without a whole request head this long is closed (webguard.app_runner)
SCORES = (
    "rank",
    "episode",
    "duration_s",
    "idle_share",
    "idle_lead_s",
    "idle_tail_s",
    "flicker_per_s",
    "held_decisions",
    "intervention_share",
    "intervention_where",
    "untracked_frames",
    "tracking_loss",
    "path_length",
    "activation_distance",
    "replay_success",
    "live_success",
    "reasons",
)


def replay_poses(ds: Dataset, episode: int) -> dict:
    """Step `episode` again from its scene and actions; the visible geoms and their poses before each
    decision and after the last ({"geoms", "poses": (K+1, G, 7) x y z qw qx qy qz})."""
    position = int(np.flatnonzero(ds.episodes["episode_index"] == episode)[0])
    meta = ds.vrdemo_episodes[position] if position < len(ds.vrdemo_episodes) else None
    spec = ds.stage_spec
    if meta is None or spec is None or "scene" not in meta:
        raise DatasetError(
            f"{ds.root}: episode {episode} has no recorded scene to replay (not a vrdemo dataset)"
        )
    scene_type: type[SceneRecord] = spec.scene
    sim = spec.make_sim(1, nthread=1)
    try:
        sim.reset(0, scene_type.from_dict(meta["scene"]))
        model = sim.models[0]
        data = mujoco.MjData(model)
        geoms = visible_geoms(model)  # what the record page draws (the hand stage hides the unused objects)
        poses = []

        def snapshot() -> None:
            sim.load_into(0, data)
            poses.append(geom_poses(data, geoms))

        actions = stage_frames(ds, ds.episode_frames(episode)).discrete
        assert actions is not None  # an episode with a recorded scene has discrete actions
        for action in actions:
            snapshot()
            sim.step(action[None])
        snapshot()
        described = describe_geoms(model, geoms)
    finally:
        sim.close()
    return {"episode": episode, "fps": ds.fps, "geoms": described, "poses": np.asarray(poses, float).tolist()}


def episode_plots(ds: Dataset, episode: int) -> list[dict]:
    return [{"title": title, "src": src} for title, src in report.episode_plots(ds, episode)]


def parse_body(raw: bytes) -> dict:
    """A POST body: a JSON object, strictly decoded (vrdemo.jsonsafe: finite numbers, shallow);
    anything else is a 400 saying what is wrong. (aiohttp answers a body over MAX_BODY_BYTES
    with 413 before this runs.)"""
    try:
        body = jsonsafe.loads(raw, max_depth=BODY_DEPTH)
    except jsonsafe.JSONInputError as exc:
        where = f" at line {exc.line}, column {exc.column}" if exc.column else ""
        raise web.HTTPBadRequest(text=f"the body is not JSON: {exc.message}{where}\n") from None
    if not isinstance(body, dict):
        raise web.HTTPBadRequest(text="the body must be a JSON object\n")
    return body


class VizServer:
    def __init__(self, path, token: str | None = None):
        self.ds = open_dataset(path)
        self.quality = assess(self.ds)
        self.flags_file = flags_path(self.ds)
        self.flags = read_flags(self.flags_file, self.ds) if self.flags_file.exists() else {}
        self.guard = Guard(token=token or new_token(), public=PUBLIC, logger="vrdemo.viz")
        self._cache: dict[tuple[str, int], object] = {}
        self._lock = asyncio.Lock()  # one replay or plot at a time: MuJoCo and matplotlib on 2 cores

    def url(self, port: int, host: str = "localhost") -> str:
        return url_with_token(f"http://{host}:{port}/", self.guard.token)

    def app(self) -> web.Application:
        app = web.Application(client_max_size=MAX_BODY_BYTES)
        self.guard.install(app)
        app.router.add_get("/", self.page)
        app.router.add_get("/viz.js", self.script)
        app.router.add_get("/api/dataset", self.dataset)
        app.router.add_get("/api/episodes/{episode:\\d+}/plots", self.plots)
        app.router.add_get("/api/episodes/{episode:\\d+}/replay", self.replay)
        app.router.add_get("/api/episodes/{episode:\\d+}/video/{camera}", self.video)
        app.router.add_post("/api/flags", self.set_flag)
        app.router.add_post("/api/filter", self.filter)
        return app

    async def page(self, request: web.Request) -> web.Response:
        text = (WEB / "viz.html").read_text().replace("{{title}}", html.escape(str(self.ds.root)))
        return web.Response(text=text, content_type="text/html", headers={"Cache-Control": "no-cache"})

    async def script(self, request: web.Request) -> web.StreamResponse:
        if not BUNDLE.is_file():
            message = f"// vrdemo viz serve: the web app is not built ({BUNDLE} is missing). Run `make web` (Node.js 20 + npm).\n"
            return web.Response(
                text=message + f"document.body.innerText = {json.dumps(message)};",
                content_type="application/javascript",
                status=503,
            )
        return web.FileResponse(BUNDLE, headers={"Cache-Control": "no-cache"})

    def _rows(self) -> list[dict]:
        rows = []
        for r in sorted(self.quality["ranking"], key=lambda r: r["episode"]):
            row = {k: r.get(k) for k in SCORES}
            row["flag"] = self.flags.get(r["episode"], {}).get("reason")
            rows.append(row)
        return rows

    async def dataset(self, request: web.Request) -> web.Response:
        ds = self.ds
        return web.json_response(
            {
                "path": str(ds.root),
                "stage": ds.stage,
                "fps": ds.fps,
                "episodes": self._rows(),
                "flags_file": str(self.flags_file),
                "replay": ds.stage_spec is not None and bool(ds.vrdemo_episodes),
                "cameras": report.camera_names(ds),
            }
        )

    def _episode(self, request: web.Request) -> int:
        episode = int(request.match_info["episode"])
        if episode not in {int(e) for e in self.ds.episodes["episode_index"]}:
            raise web.HTTPNotFound(
                text=f"{self.ds.root} has no episode {episode} (0..{self.ds.num_episodes - 1})\n"
            )
        return episode

    async def _cached(self, kind: str, episode: int, make):
        key = (kind, episode)
        async with self._lock:
            if key not in self._cache:
                self._cache[key] = await asyncio.to_thread(make, self.ds, episode)
        return self._cache[key]

    async def plots(self, request: web.Request) -> web.Response:
        episode = self._episode(request)
        return web.json_response(
            {"episode": episode, "plots": await self._cached("plots", episode, episode_plots)}
        )

    async def replay(self, request: web.Request) -> web.Response:
        episode = self._episode(request)
        try:
            return web.json_response(await self._cached("replay", episode, replay_poses))
        except DatasetError as exc:
            raise web.HTTPNotFound(text=f"{exc}\n") from None

    async def video(self, request: web.Request) -> web.Response:
        """An episode's part of a camera's video, as an MP4 of its own."""
        episode, camera = self._episode(request), request.match_info["camera"]
        if camera not in report.camera_names(self.ds):
            raise web.HTTPNotFound(text=f"{self.ds.root} has no camera {camera!r}\n")
        clip = await self._cached(f"video {camera}", episode, lambda ds, e: report.camera_clip(ds, e, camera))
        return web.Response(body=clip, content_type="video/mp4")

    async def _body(self, request: web.Request) -> dict:
        return parse_body(await request.read())

    async def set_flag(self, request: web.Request) -> web.Response:
        body = await self._body(request)
        episode, reason = body.get("episode"), body.get("reason", "")
        if not jsonsafe.integer(episode) or episode not in {
            int(e) for e in self.ds.episodes["episode_index"]
        }:
            raise web.HTTPBadRequest(
                text=f"episode must be one of {self.ds.root}'s episode numbers (0..{self.ds.num_episodes - 1})\n"
            )
        if not isinstance(reason, str):
            raise web.HTTPBadRequest(text="reason must be a string (empty to unflag)\n")
        flags = flag(self.flags, episode, reason)
        await asyncio.to_thread(write_flags, self.flags_file, self.ds, flags)
        self.flags = flags
        return web.json_response(
            {"flags": {str(e): v for e, v in flags.items()}, "flags_file": str(self.flags_file)}
        )

    async def filter(self, request: web.Request) -> web.Response:
        if not self.flags:
            raise web.HTTPBadRequest(text="flag at least one episode first\n")
        async with self._lock:
            try:
                path, reused = await asyncio.to_thread(filter_dataset, self.ds.root, flags=self.flags_file)
            except DatasetError as exc:
                raise web.HTTPBadRequest(text=f"{exc}\n") from None
        kept = [e for e in (int(x) for x in self.ds.episodes["episode_index"]) if e not in self.flags]
        return web.json_response(
            {
                "path": str(path),
                "reused": reused,
                "kept": kept,
                "dropped": sorted(self.flags),
                "command": f"vrdemo edit filter {self.ds.root} --flags {self.flags_file}",
            }
        )


async def start_server(
    server: VizServer, host: str = "127.0.0.1", port: int = 8766
) -> tuple[web.AppRunner, int]:
    """Start serving (port 0 picks a free one); only pages of this server's origin may call it."""
    runner = app_runner(server.app(), REQUEST_TIMEOUT_S)
    await runner.setup()
    site = web.TCPSite(runner, host, port)
    try:
        await site.start()
    except OSError:
        await runner.cleanup()
        raise
    # once started, the site holds what `loop.create_server` returned: a `Server`, with its sockets
    bound = cast(asyncio.Server, site._server).sockets[0].getsockname()[1]
    server.guard.serve_at("http", bound, local_hosts(host))
    return runner, bound

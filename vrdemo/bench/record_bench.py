"""`vrdemo bench record`: input-to-render latency of `vrdemo record` on localhost.

A headless operator (record.feed) sends a shipped sample log's frames over the
WebSocket at the log's own pace (72 Hz), as a headset would, and times each
frame until the state that answers it arrives back (round trip); the server
times each frame from its arrival to the hand-off of its state to the socket
(the server's share: parse, retarget, discretize, step the env, serialise).
"""

from __future__ import annotations

import asyncio
import json
import tempfile
from pathlib import Path

import numpy as np

from vrdemo.envs.stages import HAND
from vrdemo.paths import samples_dir
from vrdemo.readers import find_logs
from vrdemo.record.config import RecordConfig
from vrdemo.record.feed import ServerThread, feed, log_frames


def _percentiles(values) -> dict:
    v = np.asarray(values, float)
    return {
        "p50": float(np.percentile(v, 50)),
        "p95": float(np.percentile(v, 95)),
        "p99": float(np.percentile(v, 99)),
        "max": float(v.max()),
    }


def bench_record(stage: str = HAND.name, episodes: int = 3, progress=None) -> dict:
    # What a Quest Browser sends: WebXR's 25 joints (hand) or the controller records.
    logs = [
        p
        for p in find_logs(samples_dir(stage))
        if p.suffix == ".jsonl" and log_frames(p)[0].get("skeleton", "webxr25") == "webxr25"
    ][:episodes]
    server: list[float]  # ms, each frame received -> its state handed to the socket
    round_trip, server, frames, outcomes, dropped = [], [], 0, [], 0
    with tempfile.TemporaryDirectory() as tmp:
        for i, path in enumerate(logs):
            header, records = log_frames(path)
            scenes = Path(tmp) / f"scene{i}.json"
            scenes.write_text(json.dumps([header["scene"]]))
            calibration = {k: tuple(v) for k, v in header.get("calibration", {}).items()}
            config = RecordConfig(
                stage=stage,
                out=str(Path(tmp) / "raw"),
                scenes=str(scenes),
                operator="bench",
                calibration=calibration,
            )
            with ServerThread(config) as running:
                assert running.server is not None  # started, else entering raised
                result = asyncio.run(feed(running.ws_url, records, stage, pace=1.0))
                server += running.server.stats.latency_ms
                dropped += running.server.stats.dropped_backlog
            round_trip += result.round_trip_ms
            frames += result.sent
            outcomes.append(bool(result.outcome and result.outcome["success"]))
            if progress is not None:
                progress(1)
    return {
        "stage": stage,
        "episodes": len(logs),
        "frames": frames,
        "successes": int(sum(outcomes)),
        "dropped_backlog": dropped,
        "round_trip_ms": _percentiles(round_trip),
        "server_ms": _percentiles(server),
    }

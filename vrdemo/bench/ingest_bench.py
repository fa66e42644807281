"""`vrdemo bench ingest`: raw-log frames ingested per second, against real time.

Ingests the shipped samples of a stage into a temporary store, `repeats` times
(after one warm-up that pays the imports), and reports frames per second of
raw log and the real-time factor (the logs' recorded duration / ingest time),
with the time of each step: read (parse + checks), retarget (+ resample),
replay (discretize + MuJoCo), write (LeRobot dataset + manifest, atomically).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from vrdemo.ingest.pipeline import ingest
from vrdemo.paths import samples_dir


def bench_ingest(stage: str = "hand", repeats: int = 3, progress=None) -> dict:
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats + 1):
            report = ingest([samples_dir(stage)], out=Path(tmp) / f"run{i}")
            if progress is not None:
                progress(1)
            if i > 0:
                runs.append(report)
    seconds = min(r.seconds for r in runs)
    best = min(runs, key=lambda r: r.seconds)
    return {
        "stage": stage,
        "logs": best.episodes,
        "frames": best.frames_in,
        "recorded_seconds": best.recorded_seconds,
        "seconds": seconds,
        "frames_per_second": best.frames_in / seconds,
        "real_time_factor": best.recorded_seconds / seconds,
        "timings": best.timings,
    }

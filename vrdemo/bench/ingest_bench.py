"""`vrdemo bench ingest`: raw-log frames read and ingested per second, against real time.

Three measurements:

- **samples**: ingests the shipped samples of a stage into a temporary store,
  `repeats` times (after one warm-up that pays the imports), and reports frames
  per second of raw log and the real-time factor (the logs' recorded duration /
  ingest time), with the time of each step: read (parse + checks), retarget
  (+ resample), replay (discretize + MuJoCo), write (LeRobot dataset + manifest);
- **realistic**: the same for hand logs of a realistic length (`seconds` each,
  the paper's demonstrations took about 12 s): each sample's frames, then the
  hand held in its last pose at 72 Hz to the length asked (ingest uses the first
  n_grasp decisions of each, and reads and retargets all of it);
- **cameras** (`--cameras`): the samples ingested with the cameras and without,
  in turn, `repeats` times each: rendered frames per second (each episode stepped
  again and its cameras drawn), encoded frames per second (the write's extra time
  beyond rendering, over the frames: lerobot's PNG staging and AV1 encoding), and
  the whole ingest with and without, so that the cost without cameras is seen to
  stay what it was;
- **session**: reading one long session log (`session_frames` hand-tracking
  frames, the samples one after another between episode_start / episode_end
  markers, docs/raw-log-format.md): frames per second of `read_log` alone, and
  the episodes it splits into.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

from vrdemo.envs.render import CameraConfig
from vrdemo.envs.stages import HAND
from vrdemo.ingest.pipeline import IngestConfig, episode_logs, ingest
from vrdemo.paths import samples_dir
from vrdemo.readers import find_logs, read_log, write_jsonl

QUEST_HZ = 72.0


def _sample(path: Path) -> tuple[dict, list[dict]]:
    lines = path.read_text().splitlines()
    return json.loads(lines[0]), [json.loads(line) for line in lines[1:] if line.strip()]


def realistic_logs(out: Path, seconds: float = 12.0) -> list[Path]:
    """The hand samples lengthened to `seconds`: the hand holds its last logged pose, at 72 Hz."""
    paths = []
    for source in find_logs(samples_dir(HAND.name)):
        header, frames = _sample(source)
        last = frames[-1]
        t0, t = frames[0]["t"], last["t"]
        longer = list(frames)
        while t - t0 < seconds:
            t += 1 / QUEST_HZ
            longer.append(dict(last, t=round(t, 6)))
        paths.append(write_jsonl(out / source.name, header, longer))
    return paths


def session_log(
    path: Path, frames_wanted: int, sources: list[Path] | None = None, gap: int = 36
) -> tuple[Path, int]:
    """One session log of at least `frames_wanted` hand frames: the samples of one skeleton in turn,
    each between episode_start (its scene, a name) and episode_end, `gap` frames of the hand at rest
    between episodes. Returns the path and the number of episodes."""
    sources = sources or [
        p for p in find_logs(samples_dir(HAND.name)) if _sample(p)[0]["skeleton"] == "webxr25"
    ]
    samples = [_sample(p) for p in sources]
    header = dict(samples[0][0], episode="session")
    lines: list[dict] = []
    t = 100.0
    count = episodes = 0
    while count < frames_wanted:
        head, frames = samples[episodes % len(samples)]
        name = f"{head['episode']}-{episodes:04d}"
        lines.append({"marker": "episode_start", "t": round(t, 6), "episode": name, "scene": head["scene"]})
        shift = t - frames[0]["t"]
        for f in frames:
            lines.append(dict(f, t=round(f["t"] + shift, 6)))
        t = lines[-1]["t"]
        lines.append({"marker": "episode_end", "t": round(t, 6)})
        for _ in range(gap):
            t += 1 / QUEST_HZ
            lines.append(dict(frames[-1], t=round(t, 6)))
        count += len(frames) + gap
        episodes += 1
        t += 1 / QUEST_HZ
    write_jsonl(path, header, lines)
    return path, episodes


def _ingest_runs(inputs: list[Path], folder: Path, repeats: int, progress=None) -> dict:
    """The fastest of `repeats` ingests (after a warm-up), with the CPU time it took: on shared
    cores the wall time depends on the other jobs, the CPU time much less."""
    runs = []
    for i in range(repeats + 1):
        cpu = time.process_time()
        report = ingest(inputs, out=folder / f"run{i}")
        cpu = time.process_time() - cpu
        if progress is not None:
            progress(1)
        if i > 0:
            runs.append((report, cpu))
    best, cpu = min(runs, key=lambda r: r[0].seconds)
    return {
        "logs": best.episodes,
        "frames": best.frames_in,
        "recorded_seconds": best.recorded_seconds,
        "seconds": best.seconds,
        "cpu_seconds": cpu,
        "frames_per_second": best.frames_in / best.seconds,
        "real_time_factor": best.recorded_seconds / best.seconds,
        "timings": best.timings,
    }


def bench_ingest(stage: str = HAND.name, repeats: int = 3, progress=None) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        return dict(_ingest_runs([samples_dir(stage)], Path(tmp), repeats, progress), stage=stage)


def bench_cameras(stage: str, cameras: CameraConfig, repeats: int = 2, progress=None) -> dict:
    """The stage's samples ingested with `cameras` and without, alternating, `repeats` of each
    (after one warm-up of each); the fastest of each kind."""
    plain_config, camera_config = IngestConfig(), IngestConfig(cameras=cameras)
    runs: dict[str, list] = {"plain": [], "cameras": []}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats + 1):
            for kind, config in (("plain", plain_config), ("cameras", camera_config)):
                cpu = time.process_time()
                report = ingest([samples_dir(stage)], out=Path(tmp) / f"{kind}{i}", config=config)
                cpu = time.process_time() - cpu
                if progress is not None:
                    progress(1)
                if i > 0:
                    runs[kind].append((report, cpu))
    plain, plain_cpu = min(runs["plain"], key=lambda r: r[0].seconds)
    best, cpu = min(runs["cameras"], key=lambda r: r[0].seconds)
    frames = best.rendered_frames * len(cameras.names)
    render = best.timings["render"]
    encode = max(best.timings["write"] - render - plain.timings["write"], 1e-9)
    return {
        "stage": stage,
        "cameras": list(cameras.names),
        "size": [cameras.width, cameras.height],
        "frames": best.rendered_frames,
        "images": frames,
        "plain_seconds": [round(r.seconds, 3) for r, _ in runs["plain"]],
        "camera_seconds": [round(r.seconds, 3) for r, _ in runs["cameras"]],
        "plain_cpu_seconds": plain_cpu,
        "camera_cpu_seconds": cpu,
        "render_seconds": render,
        "encode_seconds": encode,
        "rendered_images_per_second": frames / render,
        "encoded_images_per_second": frames / encode,
        "plain_timings": plain.timings,
        "camera_timings": best.timings,
    }


def bench_realistic(seconds: float = 12.0, repeats: int = 3, progress=None) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        logs = realistic_logs(Path(tmp) / "logs", seconds)
        return dict(
            _ingest_runs([Path(tmp) / "logs"], Path(tmp), repeats, progress),
            stage=HAND.name,
            log_seconds=seconds,
            count=len(logs),
        )


def bench_session_read(frames: int = 100_000, repeats: int = 3, progress=None) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        path, episodes = session_log(Path(tmp) / "session.jsonl", frames)
        times, cpu = [], []
        for _ in range(repeats):
            start, start_cpu = time.perf_counter(), time.process_time()
            log = read_log(path)
            times.append(time.perf_counter() - start)
            cpu.append(time.process_time() - start_cpu)
            if progress is not None:
                progress(1)
        split = episode_logs([log])
        size = path.stat().st_size
    seconds = min(times)
    n = len(log.stream.t)
    recorded = float(log.stream.t[-1] - log.stream.t[0])
    return {
        "frames": n,
        "megabytes": size / 1e6,
        "recorded_seconds": recorded,
        "seconds": seconds,
        "frames_per_second": n / seconds,
        "real_time_factor": recorded / seconds,
        "cpu_seconds": min(cpu),
        "frames_per_cpu_second": n / min(cpu),
        "episodes_marked": episodes,
        "episodes_split": len(split),
    }

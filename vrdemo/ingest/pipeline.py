"""`vrdemo ingest`: raw logs -> decision-rate commands -> replay -> a versioned LeRobot dataset."""

from __future__ import annotations

import platform
import time
from dataclasses import dataclass
from dataclasses import field as dc_field
from pathlib import Path
from typing import Callable

import vrdemo
from vrdemo.config import ConfigError, field, to_dict
from vrdemo.envs.hand.config import HandEnvConfig
from vrdemo.envs.lift.config import LiftEnvConfig
from vrdemo.envs.render import CameraConfig
from vrdemo.envs.stages import get as stage_spec
from vrdemo.ingest.controller import ControllerConfig
from vrdemo.ingest.demonstration import Demonstration
from vrdemo.ingest.interventions import read_policy_control
from vrdemo.ingest.replay import Episode
from vrdemo.ingest.retarget import RetargetConfig
from vrdemo.ingest.stages import get as ingest_stage
from vrdemo.paths import dataset_store
from vrdemo.readers import LogError, RawLog, find_logs, read_log
from vrdemo.store.lerobot_io import LAYOUT, write_dataset
from vrdemo.store.manifest import Manifest, derive, fingerprint_of


@dataclass
class IngestConfig:
    """Parameters of an ingest; all of them enter the dataset's fingerprint."""

    retarget: RetargetConfig = field(
        factory=RetargetConfig, doc="Human hand -> BarrettHand mapping and calibration."
    )
    controller: ControllerConfig = field(factory=ControllerConfig, doc="Controller -> lift commands.")
    clock_jump: float = field(
        0.5, doc="A forward gap between frames longer than this (s) is a clock jump and is closed up."
    )
    hand_env: HandEnvConfig = field(
        factory=HandEnvConfig, doc="The hand-stage env the demonstrations are replayed in."
    )
    lift_env: LiftEnvConfig = field(
        factory=LiftEnvConfig, doc="The lift-stage env the demonstrations are replayed in."
    )
    cameras: CameraConfig = field(
        factory=CameraConfig,
        doc="MuJoCo cameras rendered at every frame into video features observation.images.<name> (`--cameras`).",
    )

    def validate(self) -> None:
        if self.clock_jump <= 0:
            raise ConfigError("clock_jump must be positive")

    def env_config(self, stage: str):
        """The env config a stage's demonstrations are replayed in: its field here (`hand_env`,
        `lift_env`), else the defaults of the stage's env config."""
        spec, field_name = stage_spec(stage), ingest_stage(stage).env_field
        return getattr(self, field_name) if field_name else spec.sim_config()


@dataclass
class IngestReport:
    stage: str
    version: Path
    reused: bool
    episodes: int
    successes: int
    failed: list[str] = dc_field(
        default_factory=list
    )  # logs whose replay failed (kept and flagged unless dropped)
    dropped: list[str] = dc_field(default_factory=list)
    warnings: list[str] = dc_field(default_factory=list)
    frames_in: int = 0
    seconds: float = 0.0
    counts: dict = dc_field(default_factory=dict)
    timings: dict = dc_field(default_factory=dict)  # seconds per step: read, retarget, replay, write
    recorded_seconds: float = 0.0  # total duration of the logs
    rendered_frames: int = 0  # frames whose cameras were rendered (each frame: one image per camera)


def read_logs(paths: list[Path], progress=None) -> list[RawLog]:
    logs = []
    for path in paths:
        logs.append(read_log(path))
        if progress is not None:
            progress(1)
    return logs


def source_name(log: RawLog) -> str:
    """The file, and for an episode of a session log its name after a '#'."""
    return f"{log.path}#{log.header.episode}" if "session" in log.header.extra else str(log.path)


def episode_logs(logs: list[RawLog]) -> list[RawLog]:
    """One log per episode: a session log (episode_start / episode_end markers) splits into its episodes."""
    out = []
    for log in logs:
        out.extend(log.episodes if log.episodes is not None else [log])
    return out


def collect(inputs: list[Path]) -> list[Path]:
    files: list[Path] = []
    for item in inputs:
        if item.is_dir():
            found = find_logs(item)
            if not found:
                raise LogError(item, None, "no raw logs in this folder (*.jsonl, *.log, *.logcat, *.txt)")
            files.extend(found)
        elif item.exists():
            files.append(item)
        else:
            raise LogError(item, None, "no such file or folder")
    return files


def decide_stage(logs: list[RawLog], override: str | None) -> str:
    stages = {log.header.stage for log in logs}
    if override is not None:
        wrong = [str(log.path) for log in logs if log.header.stage != override]
        if wrong and len(stages) > 1:
            raise LogError(
                wrong[0],
                1,
                f"--stage {override} given, but the logs mix stages ({', '.join(sorted(stages))})",
            )
        return override
    if len(stages) > 1:
        by = {s: next(str(log.path) for log in logs if log.header.stage == s) for s in sorted(stages)}
        detail = "; ".join(f"{s}: e.g. {p}" for s, p in by.items())
        raise LogError(
            logs[0].path.parent, None, f"the logs mix stages ({detail}); ingest one stage at a time"
        )
    return stages.pop()


def parameters(config: IngestConfig) -> dict:
    """The config as the fingerprint and the manifest hold it. Without cameras the camera
    settings change nothing written, so they are left out: a dataset without cameras is
    fingerprinted by what shapes it alone."""
    out = to_dict(config)
    if not config.cameras.names:
        del out["cameras"]
    return out


def fingerprint(stage: str, logs: list[RawLog], config: IngestConfig, drop_failed: bool) -> str:
    payload = {
        "schema": LAYOUT,
        "stage": stage,
        "inputs": sorted(log.sha256 for log in logs),
        "config": parameters(config),
        "drop_failed": drop_failed,
    }
    return fingerprint_of(payload)


def demonstrations(logs: list[RawLog], stage: str, config: IngestConfig) -> list[Demonstration]:
    spec = stage_spec(stage)
    part = ingest_stage(stage)
    out = []
    for log in logs:
        if log.header.input != spec.operator_input:
            raise LogError(
                log.path, 1, f"the {stage} stage needs a {spec.operator_input.replace('_', '-')} log"
            )
        demo = part.demonstration(log, config)
        demo.control = read_policy_control(log, spec.branches)
        out.append(demo)
    return out


def live_mismatches(episodes: list[Episode]) -> list[str]:
    """Logs written by `vrdemo record` carry what the operator saw (`live_outcome`); a replay that
    ends differently means the env or the ingest parameters changed since the recording."""
    out = []
    for ep in episodes:
        live = _recorded(ep).log.header.extra.get("live_outcome")
        if isinstance(live, dict) and "success" in live and bool(live["success"]) != ep.success:
            seen = "succeeded" if live["success"] else "failed"
            out.append(
                f"{source_name(_recorded(ep).log)}: the operator saw this episode {seen} live, its replay {'succeeded' if ep.success else 'failed'} "
                "(the env or the ingest parameters differ from the recording's)"
            )
    return out


def _recorded(ep: Episode) -> Demonstration:
    """The demonstration an ingested episode replays (only augment's episodes have none)."""
    assert ep.demo is not None
    return ep.demo


def episode_metadata(ep: Episode, index: int) -> dict:
    demo = _recorded(ep)
    log = demo.log
    h = log.header
    return {
        "episode_index": index,
        "source_file": log.path.name,
        "source_path": str(log.path),
        "source_sha256": log.sha256,
        "source_format": log.format,
        "operator": h.operator,
        "device": h.device,
        "hand": h.hand,
        "skeleton": h.skeleton,
        "retarget_method": _recorded(ep).method,
        "object": ep.info.get("object"),
        "task": ep.info.get("task"),
        "scene": ep.scene,
        "replay_success": ep.success,
        "frames": len(ep.obs),
        "held_decisions": int(demo.counts.get("held", 0)),
        "untracked_frames": int(demo.counts.get("untracked", 0)),
        "duplicate_frames": int(demo.counts.get("duplicates", 0)),
        "reordered_frames": int(demo.counts.get("reordered", 0)),
        "clock_jumps": int(demo.counts.get("clock_jumps", 0)),
        "outcome": {k: v for k, v in ep.info.items() if k not in ("object", "task")},
        "live_outcome": h.extra.get(
            "live_outcome"
        ),  # what `vrdemo record` showed the operator (vrdemo quality compares)
        "session": h.extra.get("session"),  # a session log's file, episode number and lines, else None
        # a policy drove (vrdemo record --policy): which, and the share of decisions the operator held
        "policy": demo.control.policy if demo.control is not None else None,
        "intervention_share": round(float(ep.intervention.mean()), 4)
        if ep.intervention is not None
        else None,
    }


def ingest(
    inputs: list[Path],
    stage: str | None = None,
    out: Path | None = None,
    config: IngestConfig | None = None,
    drop_failed: bool = False,
    progress=None,
) -> IngestReport:
    """Ingest raw logs into a new dataset version (or find the identical existing one)."""
    start = time.perf_counter()
    config = config or IngestConfig()
    files = collect(inputs)
    whole = read_logs(files, progress)
    timings = {"read": time.perf_counter() - start}
    stage = decide_stage(whole, stage)
    logs = episode_logs(whole)
    if not logs:
        raise LogError(
            files[0], None, "no complete episode in these logs (every episode_start lacks its episode_end)"
        )
    config.cameras.check_names(stage_spec(stage), config.env_config(stage))
    root = Path(out) if out is not None else dataset_store(stage)
    digest = fingerprint(stage, whole, config, drop_failed)
    warnings = [w for log in whole for w in log.warnings]
    frames_in = sum(len(log.stream.t) for log in whole)
    recorded = float(sum(log.stream.t[-1] - log.stream.t[0] for log in whole))
    prepared: dict = {}

    def prepare() -> tuple[Manifest, Callable[[Path], None]]:
        mark = time.perf_counter()
        demos = demonstrations(logs, stage, config)
        timings["retarget"] = time.perf_counter() - mark
        mark = time.perf_counter()
        episodes = ingest_stage(stage).replay(demos, config)
        timings["replay"] = time.perf_counter() - mark
        failed = [source_name(_recorded(ep).log) for ep in episodes if not ep.success]
        warnings.extend(live_mismatches(episodes))
        kept = [ep for ep in episodes if ep.success or not drop_failed]
        if not kept:
            raise LogError(
                root, None, "every episode's replay failed and --drop-failed drops them all; nothing to write"
            )
        meta = [episode_metadata(ep, i) for i, ep in enumerate(kept)]
        counts = {
            key: int(sum(_recorded(ep).counts.get(key, 0) for ep in episodes))
            for key in ("held", "untracked", "duplicates", "reordered", "clock_jumps")
        }
        manifest = Manifest(
            operation="ingest",
            fingerprint=digest,
            stage=stage,
            layout=LAYOUT,
            code_version=vrdemo.code_revision(),
            inputs=[{"file": str(log.path), "sha256": log.sha256, "format": log.format} for log in whole],
            parameters=dict(parameters(config), drop_failed=drop_failed),
            episodes=len(kept),
            replay_successes=int(sum(ep.success for ep in kept)),
            details={
                "python": platform.python_version(),
                "failed_replays": failed,
                "dropped": [source_name(_recorded(ep).log) for ep in episodes if ep not in kept],
                "counts": counts,
                "retarget_methods": {
                    m: sum(_recorded(ep).method == m for ep in kept)
                    for m in sorted({_recorded(ep).method or "" for ep in kept} - {""})
                },
                "warnings": warnings,
            },
        )
        prepared.update(manifest=manifest, failed=failed, counts=counts)

        def write_files(folder: Path) -> None:
            mark = time.perf_counter()
            prepared["rendering"] = write_dataset(
                folder, stage, kept, meta, cameras=config.cameras, env_config=config.env_config(stage)
            )
            timings["write"] = time.perf_counter() - mark
            if config.cameras.names:
                timings["render"] = prepared["rendering"][
                    "seconds"
                ]  # part of write: stepping again and rendering

        return manifest, write_files

    # a second identical ingest waits for the store's lock, then finds this one's version
    version, reused = derive(root, digest, prepare)
    if reused:
        return IngestReport(
            stage,
            version,
            True,
            0,
            0,
            warnings=warnings,
            frames_in=frames_in,
            seconds=time.perf_counter() - start,
            recorded_seconds=recorded,
        )
    manifest = prepared["manifest"]
    rendering = prepared["rendering"]
    failed, counts = prepared["failed"], prepared["counts"]
    kept_count = manifest.episodes
    return IngestReport(
        stage,
        version,
        False,
        kept_count,
        manifest.replay_successes,
        failed,
        manifest.details["dropped"],
        warnings,
        frames_in,
        time.perf_counter() - start,
        counts,
        timings,
        recorded,
        int(rendering.get("frames", 0)),
    )

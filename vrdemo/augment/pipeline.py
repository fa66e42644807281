"""`vrdemo augment`: many physically checked demonstrations from the few a person gave.

Reads a dataset version (ingested or edited), draws new scenes from the env's
own scene distribution for every source episode (lift: same task; hand: same
object kind, or any), re-anchors the person's demonstration to each (lift.py,
hand.py), replays every candidate in the batched env and keeps the successes.
The result is a new, immutable dataset version in the stage's store: the
source episodes first, then the generated ones, each generated episode's
metadata naming its source episode, its scene and the transform; the manifest
names the source version and holds the acceptance report. The same source,
parameters and seed find the version made before.

Nothing here runs a scripted expert: the reach comes from the person's
episode, the grasp from the env's grasp skill, as in ingest's replay.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass
from dataclasses import field as dc_field
from pathlib import Path
from typing import Callable

import numpy as np

import vrdemo
from vrdemo.augment.hand import HAND_KINDS, failure_reason, with_drawn_kinds
from vrdemo.augment.hand import draw_scene as draw_hand_scene
from vrdemo.augment.lift import (
    APPROACHES,
    LiftCandidate,
    LiftSource,
    SourceError,
    draw_scene,
    lift_source,
    padded_actions,
    reject_reason,
    transform,
)
from vrdemo.config import ConfigError, field, from_dict, to_dict
from vrdemo.dataset.loading import Dataset, DatasetError, open_dataset, stage_frames
from vrdemo.envs import stages
from vrdemo.envs.actions import DIRECTION
from vrdemo.envs.commands import stick_for
from vrdemo.envs.hand_config import HandEnvConfig
from vrdemo.envs.hand_sim import HandBatch, HandScene
from vrdemo.envs.lift_config import LiftEnvConfig
from vrdemo.envs.lift_sim import REACH, LiftBatch, LiftScene
from vrdemo.envs.render import CameraConfig
from vrdemo.envs.stages import HAND, LIFT
from vrdemo.ingest.replay import Episode, run_hand_commands, run_lift_commands
from vrdemo.paths import dataset_store
from vrdemo.store.lerobot_io import LAYOUT, dataset_cameras, write_dataset
from vrdemo.store.manifest import Manifest, derive, fingerprint_of

SCHEMA = 2  # bump when what augment generates changes (2: the re-planned approach)


@dataclass
class AugmentConfig:
    """Parameters of `vrdemo augment`; all of them enter the new version's fingerprint."""

    per_demo: int = field(32, doc="Accepted episodes wanted per source episode (ignored when total is set).")
    total: int = field(
        0, doc="Accepted episodes wanted in all, spread evenly over the source episodes (0: use per_demo)."
    )
    seed: int = field(
        0, doc="Seed of the scene draws; the same seed, source and parameters give the same episodes."
    )
    attempts: int = field(
        4, doc="Candidates drawn per wanted episode at most, before a source is given up on."
    )
    segment_distance: float = field(
        0.08,
        doc="Lift: the object-centric segment is the end of the reach within this distance (m) of the activation pose; it moves with the cylinder.",
    )
    approach: str = field(
        "replan",
        doc="Lift: how the reach gets to the moved segment: replan (straight, every axis a step per decision, the wrist turned on the way) or stretch (the person's approach with the extra steps spread over it).",
    )
    hand_kinds: str = field(
        "same",
        doc="Hand: draw new objects of the demonstration's kind (same), of every kind of the source's env (all), of the procedural families (shapes: box, rod, capsule, ellipsoid, handled, ring; docs/envs.md), or of both (all+shapes).",
    )
    keep_sources: bool = field(
        True, doc="Put the source episodes into the new version before the generated ones."
    )
    skip_failed: bool = field(
        False, doc="Leave out source episodes whose own replay failed (otherwise they are refused)."
    )
    batch_size: int = field(64, doc="Candidates replayed together in one batched env.")
    cameras: CameraConfig = field(
        factory=CameraConfig,
        doc="Cameras of the new version (`--cameras`); no names: the source's own cameras, at its size.",
    )

    def validate(self) -> None:
        if self.per_demo < 1:
            raise ConfigError(f"per_demo must be at least 1, got {self.per_demo}")
        if self.total < 0:
            raise ConfigError(f"total must be at least 1 (or 0 to use per_demo), got {self.total}")
        if self.attempts < 1:
            raise ConfigError(f"attempts must be at least 1, got {self.attempts}")
        if self.segment_distance <= 0:
            raise ConfigError("segment_distance must be positive")
        if self.approach not in APPROACHES:
            raise ConfigError(f"approach must be one of {', '.join(APPROACHES)}, got {self.approach!r}")
        if self.hand_kinds not in HAND_KINDS:
            raise ConfigError(f"hand_kinds must be one of {', '.join(HAND_KINDS)}, got {self.hand_kinds!r}")
        if self.batch_size < 1:
            raise ConfigError("batch_size must be at least 1")


@dataclass
class SourceReport:
    episode: int
    task: str  # lift: top/side; hand: the object kind
    wanted: int
    accepted: int = 0  # kept (at most wanted)
    successes: int = 0  # candidates whose replay succeeded (a full last batch may give more than wanted)
    attempts: int = 0  # candidates drawn
    reasons: Counter = dc_field(default_factory=Counter)  # rejection reason -> count
    unusable: str | None = None  # why the episode could not be a source at all

    @property
    def rate(self) -> float:
        return self.successes / self.attempts if self.attempts else 0.0

    def to_dict(self) -> dict:
        return {
            "episode": self.episode,
            "task": self.task,
            "wanted": self.wanted,
            "accepted": self.accepted,
            "successes": self.successes,
            "attempts": self.attempts,
            "acceptance": round(self.rate, 4),
            "rejections": dict(self.reasons),
            "unusable": self.unusable,
        }


@dataclass
class AugmentReport:
    stage: str
    version: Path
    reused: bool
    sources: list[SourceReport]
    episodes: int  # in the new version, sources included
    generated: int
    seconds: float = 0.0
    replayed: int = 0  # candidates stepped in physics
    timings: dict = dc_field(default_factory=dict)  # seconds: generate (draw + replay), write

    @property
    def attempts(self) -> int:
        return sum(s.attempts for s in self.sources)


class _Sources:
    """Episodes of a source dataset as augment reads them, checked once."""

    def __init__(self, ds: Dataset, skip_failed: bool):
        self.ds = ds
        stage = ds.stage
        if stage not in AUGMENTERS:
            raise DatasetError(
                f"{ds.root}: not a vrdemo dataset of the {' or '.join(AUGMENTERS)} stage; augment needs vrdemo's scene metadata"
            )
        self.stage = stage
        if len(ds.vrdemo_episodes) != ds.num_episodes:
            raise DatasetError(
                f"{ds.root}: no vrdemo scene metadata (meta/vrdemo_episodes.jsonl) for its {ds.num_episodes} episodes; "
                "augment re-anchors demonstrations to new scenes and needs each episode's scene"
            )
        failed = [
            int(m.get("episode_index", i))
            for i, m in enumerate(ds.vrdemo_episodes)
            if not m.get("replay_success", True)
        ]
        if failed and not skip_failed:
            raise DatasetError(
                f"{ds.root}: episode(s) {', '.join(map(str, failed))} did not replay successfully, so they cannot "
                "seed augmentation; drop them (vrdemo edit filter --success) or pass --skip-failed"
            )
        self.failed = set(failed)
        self.indices = [int(e) for e in ds.episodes["episode_index"]]

    def meta(self, position: int) -> dict:
        return self.ds.vrdemo_episodes[position]

    def scene(self, position: int) -> dict:
        scene = self.meta(position).get("scene")
        if not isinstance(scene, dict):
            raise DatasetError(
                f"{self.ds.root}: episode {self.indices[position]} has no scene in meta/vrdemo_episodes.jsonl"
            )
        return scene

    def episode(self, position: int) -> Episode:
        """A source episode as written, to be carried into the new version."""
        f = self.ds.episode_frames(self.indices[position])
        n = len(f["index"])
        observation, discrete, continuous = stage_frames(self.ds, f).complete(self.ds.root)
        meta = self.meta(position)
        info = dict(meta.get("outcome") or {}, object=meta.get("object"), task=meta.get("task"))
        return Episode(
            None,
            self.scene(position),
            observation.astype(np.float32),
            discrete.astype(np.int64),
            continuous.astype(np.float32),
            f["next.reward"].reshape(n).astype(np.float32),
            f["next.done"].reshape(n).astype(bool),
            f["agent_control"].reshape(n).astype(bool),
            bool(f["next.success"].reshape(n)[-1]),
            info,
        )


def env_configs(ds: Dataset) -> tuple[HandEnvConfig, LiftEnvConfig]:
    """The envs the source dataset was replayed in (its ingest parameters), so candidates meet the same physics."""
    params = ds.env_parameters
    try:
        hand = (
            from_dict(HandEnvConfig, params["hand_env"], "hand_env")
            if "hand_env" in params
            else HandEnvConfig()
        )
        lift = (
            from_dict(LiftEnvConfig, params["lift_env"], "lift_env")
            if "lift_env" in params
            else LiftEnvConfig()
        )
    except ConfigError as exc:
        raise DatasetError(f"{ds.root}: the env parameters in its manifest cannot be read ({exc})") from None
    return hand, lift


def output_cameras(ds: Dataset, config: AugmentConfig) -> CameraConfig:
    """The cameras named in `config`, else the source's (its video features), rendered the way
    its own were (its manifest's camera settings: ingest's parameters, or augment's own)."""
    if config.cameras.names:
        return config.cameras
    cameras = dataset_cameras(ds.features)
    recorded = ds.manifest.get("cameras") or ds.manifest.get("parameters", {}).get("cameras") or {}
    cameras.shadows = bool(recorded.get("shadows", cameras.shadows))
    return cameras


def wanted_per_source(n: int, config: AugmentConfig) -> list[int]:
    if not config.total:
        return [config.per_demo] * n
    base, extra = divmod(config.total, n)
    return [base + (1 if i < extra else 0) for i in range(n)]


def fingerprint(ds: Dataset, config: AugmentConfig) -> str:
    parent = ds.manifest.get("fingerprint") or str(ds.root.resolve())
    parameters = to_dict(config)
    if not config.cameras.names:
        del parameters["cameras"]  # the source's cameras: its fingerprint holds them
    payload = {
        "operation": "augment",
        "schema": SCHEMA,
        "layout": LAYOUT,
        "parent": parent,
        "config": parameters,
    }
    return fingerprint_of(payload)


def augment(
    dataset: str | Path, config: AugmentConfig | None = None, out: Path | None = None, progress=None
) -> AugmentReport:
    """A new dataset version: the source episodes and the accepted augmentations of each."""
    start = time.perf_counter()
    config = config or AugmentConfig()
    config.validate()
    ds = open_dataset(dataset)
    sources = _Sources(ds, config.skip_failed)
    root = Path(out) if out is not None else dataset_store(sources.stage)
    digest = fingerprint(ds, config)
    hand_env, lift_env = env_configs(ds)
    hand_env = with_drawn_kinds(hand_env, config.hand_kinds)  # the new version's env has every kind it draws
    env = {HAND.name: hand_env, LIFT.name: lift_env}[sources.stage]
    config.cameras.check_names(stages.get(sources.stage), env)
    prepared: dict = {}

    def prepare() -> tuple[Manifest, Callable[[Path], None]]:
        usable = [i for i, e in enumerate(sources.indices) if e not in sources.failed]
        if not usable:
            raise DatasetError(f"{ds.root}: no source episode replayed successfully; nothing to augment")
        wanted = wanted_per_source(len(usable), config)
        mark = time.perf_counter()
        reports, generated, replayed = AUGMENTERS[sources.stage](
            sources, usable, wanted, env, config, progress
        )
        timings["generate"] = time.perf_counter() - mark
        kept = [sources.episode(i) for i in usable] if config.keep_sources else []
        meta = (
            [dict(sources.meta(i), augmented=False, source_episode=sources.indices[i]) for i in usable]
            if config.keep_sources
            else []
        )
        for ep, m in generated:
            kept.append(ep)
            meta.append(m)
        for i, m in enumerate(meta):
            m["episode_index"] = i
        if not kept:
            raise DatasetError(
                f"{ds.root}: no augmentation was accepted and keep_sources is off; nothing to write"
            )
        cameras = output_cameras(ds, config)
        details = {
            "generated": len(generated),
            "acceptance": [r.to_dict() for r in reports],
            "env_parameters": {"hand_env": to_dict(hand_env), "lift_env": to_dict(lift_env)},
        }
        if cameras.names:
            details["cameras"] = to_dict(cameras)
        manifest = Manifest(
            operation="augment",
            fingerprint=digest,
            stage=sources.stage,
            layout=LAYOUT,
            parameters=to_dict(config),
            parents=[str(ds.root)],
            parent_fingerprints=[ds.manifest.get("fingerprint")],
            code_version=vrdemo.code_revision(),
            episodes=len(kept),
            replay_successes=int(sum(bool(m.get("replay_success")) for m in meta)),
            inputs=ds.manifest.get("inputs", []),
            details=details,
        )
        prepared.update(reports=reports, kept=len(kept), generated=len(generated), replayed=replayed)

        def write_files(folder: Path) -> None:
            mark = time.perf_counter()
            write_dataset(folder, sources.stage, kept, meta, cameras=cameras, env_config=env)
            timings["write"] = time.perf_counter() - mark

        return manifest, write_files

    timings: dict[str, float] = {}
    # a second identical augment waits for the store's lock, then finds this one's version
    version, reused = derive(root, digest, prepare)
    if reused:
        return AugmentReport(sources.stage, version, True, [], 0, 0, time.perf_counter() - start)
    reports, replayed = prepared["reports"], prepared["replayed"]
    return AugmentReport(
        sources.stage,
        version,
        False,
        reports,
        prepared["kept"],
        prepared["generated"],
        time.perf_counter() - start,
        replayed,
        timings,
    )


def _rounds(
    reports: list[SourceReport], config: AugmentConfig, draw, replay, describe, progress
) -> tuple[list, int]:
    """Draw, replay and keep candidates round by round until every source has what it wants or
    has used its attempts. Each round fills whole batches (the batched env steps every slot
    anyway), sharing the slots among the sources in proportion to what they still need.

    draw(s, rng) -> (candidate, None) or (None, reason it was refused before physics);
    replay(candidates) -> episodes; describe(s, candidate, episode, index) -> metadata.
    """
    generated: list[tuple[Episode, dict]] = []
    replayed = 0
    B = config.batch_size
    for round_ in range(config.attempts * max((r.wanted for r in reports), default=1)):
        need = {
            s: r.wanted - r.accepted
            for s, r in enumerate(reports)
            if not r.unusable and r.accepted < r.wanted and r.attempts < config.attempts * r.wanted
        }
        if not need:
            break
        total = sum(need.values())
        slots = math.ceil(total / B) * B
        quota = {s: max(n, n * slots // total) for s, n in need.items()}
        pending: list[tuple[int, object]] = []
        for s, q in quota.items():
            report = reports[s]
            rng = np.random.default_rng([config.seed, report.episode, round_])
            for _ in range(min(q, config.attempts * report.wanted - report.attempts)):
                report.attempts += 1
                candidate, reason = draw(s, rng)
                if candidate is None:
                    report.reasons[reason] += 1
                else:
                    pending.append((s, candidate))
        for chunk in range(0, len(pending), B):
            part = pending[chunk : chunk + B]
            episodes = replay([c for _, c in part])
            replayed += len(part)
            for (s, candidate), ep in zip(part, episodes):
                report = reports[s]
                if not ep.success:
                    report.reasons[ep.info["failure"]] += 1
                    continue
                report.successes += 1
                if report.accepted < report.wanted:
                    report.accepted += 1
                    generated.append((ep, describe(s, candidate, ep, report.accepted - 1)))
                    if progress is not None:
                        progress(1)
    generated.sort(key=lambda item: (item[1]["source_episode"], item[1]["augment_index"]))
    return generated, replayed


def _augment_lift(
    sources: _Sources,
    usable: list[int],
    wanted: list[int],
    env: LiftEnvConfig,
    config: AugmentConfig,
    progress,
):
    reports: list[SourceReport] = []
    parsed: list[LiftSource | None] = []
    for pos, want in zip(usable, wanted):
        episode = sources.indices[pos]
        try:
            scene = LiftScene.from_dict(sources.scene(pos))
        except ConfigError as exc:
            raise DatasetError(
                f"{sources.ds.root}: episode {episode}: its scene cannot be built ({exc})"
            ) from None
        reports.append(SourceReport(episode, scene.task, want))
        f = sources.ds.episode_frames(episode)
        n = len(f["index"])
        try:
            parsed.append(
                lift_source(
                    episode,
                    scene,
                    stage_frames(sources.ds, f).complete(sources.ds.root)[1],
                    f["agent_control"].reshape(n),
                    env,
                    config.segment_distance,
                )
            )
        except SourceError as exc:
            reports[-1].unusable = str(exc)
            parsed.append(None)
    batch = LiftBatch(env, num_envs=config.batch_size)

    def draw(s: int, rng: np.random.Generator):
        source = parsed[s]
        assert source is not None  # only usable sources are drawn from
        candidate = transform(source, draw_scene(batch, rng, source.scene.task), env, config.approach)
        reason = reject_reason(candidate, env)
        return (candidate, None) if reason is None else (None, reason)

    def describe(s: int, candidate: LiftCandidate, ep: Episode, index: int) -> dict:
        return _generated_meta(
            ep,
            candidate.source.index,
            sources.meta(usable[s]),
            index,
            {
                "segment_move": [round(float(v), 6) for v in candidate.move],
                "segment_start": candidate.source.segment_start,
                "added_decisions": candidate.added_decisions,
                "radius_change": round(candidate.scene.radius - candidate.source.scene.radius, 6),
                "half_length_change": round(
                    candidate.scene.half_length - candidate.source.scene.half_length, 6
                ),
            },
        )

    try:
        generated, replayed = _rounds(
            reports, config, draw, lambda cands: replay_lift_candidates(batch, cands), describe, progress
        )
    finally:
        batch.close()
    return reports, generated, replayed


def replay_lift_candidates(batch: LiftBatch, candidates: list[LiftCandidate]) -> list[Episode]:
    """Each candidate's reach stepped in `batch`; the continuous commands recorded are the IK
    targets the actions ask for (no controller was held), the thumbstick and button that give them.
    The button reads held from the activation to the episode's end, as in a person's logs (they
    hold the trigger while the hand grasps and the arm lifts): a policy that regresses `action`
    learns a step, not a one-decision impulse among ~220 zeros."""
    plan = padded_actions(candidates, batch.num_envs)
    step = batch.target_step

    def decide(k: int, b: LiftBatch):
        control = b.phase == REACH
        actions = plan[:, k] if k < plan.shape[1] else np.zeros_like(plan[:, 0])
        actions = np.where(control[:, None], actions, 0)
        commanded = b.target + DIRECTION[actions[:, :3]] * step
        button = np.where(control, actions[:, 5], 1)[:, None]
        continuous = np.concatenate(
            [commanded, stick_for(actions[:, 3], actions[:, 4]), button], axis=1
        ).astype(np.float32)
        return actions, continuous, control

    episodes = run_lift_commands(batch, [c.scene for c in candidates], decide)
    for ep in episodes:
        if not ep.success:
            ep.info["failure"] = lift_failure(ep.info)
    return episodes


def lift_failure(info: dict) -> str:
    if not info.get("activated"):
        return "episode ended before the activation (cylinder knocked off the table)"
    if not info.get("correct_activation"):
        return "activation outside the task's zone"
    if not info.get("lifted"):
        return "not lifted"
    return "dropped in the force test"


def _generated_meta(ep: Episode, source: int, source_meta: dict, index: int, transform_info: dict) -> dict:
    return {
        "augmented": True,
        "source_episode": source,
        "augment_index": index,
        "source_file": source_meta.get("source_file"),
        "source_sha256": source_meta.get("source_sha256"),
        "operator": source_meta.get("operator"),
        "hand": source_meta.get("hand"),
        "object": ep.info.get("object"),
        "task": ep.info.get("task"),
        "scene": ep.scene,
        "transform": transform_info,
        "replay_success": ep.success,
        "frames": len(ep.obs),
        "outcome": {k: v for k, v in ep.info.items() if k not in ("object", "task", "failure")},
    }


def _augment_hand(
    sources: _Sources,
    usable: list[int],
    wanted: list[int],
    env: HandEnvConfig,
    config: AugmentConfig,
    progress,
):
    batch = HandBatch(env, num_envs=config.batch_size)
    reports: list[SourceReport] = []
    scenes: list[HandScene] = []
    theta: list[np.ndarray] = []
    for pos, want in zip(usable, wanted):
        episode = sources.indices[pos]
        try:
            scene = HandScene.from_dict(sources.scene(pos))
            batch.kind_by_name(scene.kind)
        except ConfigError as exc:
            batch.close()
            raise DatasetError(
                f"{sources.ds.root}: episode {episode}: its scene cannot be built ({exc})"
            ) from None
        f = sources.ds.episode_frames(episode)
        commanded = stage_frames(sources.ds, f).complete(sources.ds.root)[2]
        reports.append(SourceReport(episode, scene.kind, want))
        if len(commanded) != env.n_grasp:
            reports[
                -1
            ].unusable = f"{len(commanded)} decisions, the env's episodes have n_grasp = {env.n_grasp}"
        scenes.append(scene)
        theta.append(commanded.astype(float))

    def draw(s: int, rng: np.random.Generator):
        return (s, draw_hand_scene(batch, rng, scenes[s].kind, config.hand_kinds)), None

    def replay(candidates: list[tuple[int, HandScene]]) -> list[Episode]:
        episodes = run_hand_commands(
            batch, [scene for _, scene in candidates], np.stack([theta[s] for s, _ in candidates])
        )
        for ep in episodes:
            if not ep.success:
                ep.info["failure"] = failure_reason(ep.info["force_test"])
        return episodes

    def describe(s: int, candidate: tuple[int, HandScene], ep: Episode, index: int) -> dict:
        source, scene = scenes[s], candidate[1]
        return _generated_meta(
            ep,
            reports[s].episode,
            sources.meta(usable[s]),
            index,
            {
                "kind": [source.kind, scene.kind],
                "position_change": [round(b - a, 6) for a, b in zip(source.position, scene.position)],
                "size": scene.size,
                "mass": scene.mass,
            },
        )

    try:
        generated, replayed = _rounds(reports, config, draw, replay, describe, progress)
    finally:
        batch.close()
    return reports, generated, replayed


# Each stage's augmenter, by registry name: (sources, usable, wanted, env config, config, progress) -> (reports, generated, replayed).
AUGMENTERS: dict[str, Callable] = {HAND.name: _augment_hand, LIFT.name: _augment_lift}

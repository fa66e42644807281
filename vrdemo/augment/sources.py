"""What every stage's augmentation shares: the source episodes as augment reads them, the
per-source acceptance report, the rounds of draw, replay and keep, and a generated episode's
metadata. Each stage's augmenter (hand.py, lift.py) brings the drawing, re-anchoring and replay.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from dataclasses import field as dc_field
from typing import TYPE_CHECKING

import numpy as np

from vrdemo.dataset.loading import Dataset, DatasetError, stage_frames
from vrdemo.ingest.replay import Episode

if TYPE_CHECKING:
    from vrdemo.augment.config import AugmentConfig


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


class Sources:
    """Episodes of a source dataset as augment reads them, checked once."""

    def __init__(self, ds: Dataset, skip_failed: bool):
        self.ds = ds
        stage = ds.stage
        if stage is None:
            raise DatasetError(
                f"{ds.root}: not a vrdemo dataset (no stage); augment needs vrdemo's scene metadata"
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


def generate_rounds(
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


def generated_meta(ep: Episode, source: int, source_meta: dict, index: int, transform_info: dict) -> dict:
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

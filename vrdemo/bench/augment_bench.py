"""`vrdemo bench augment`: accepted demonstrations per minute, from the shipped samples.

Ingests a stage's shipped samples into a temporary store (the paper's 30 lift
or 15 hand demonstrations), then times `augment` for `total` accepted episodes
(draw, replay in the batched env, write the LeRobot version), the whole
command's work. Reports accepted episodes per minute, the acceptance rate and
the split between generating (physics) and writing.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from vrdemo.augment import AugmentConfig, augment
from vrdemo.envs.stages import LIFT
from vrdemo.ingest.pipeline import ingest
from vrdemo.paths import samples_dir


def bench_augment(stage: str = LIFT.name, total: int = 600, seed: int = 0, progress=None) -> dict:
    with tempfile.TemporaryDirectory(prefix="vrdemo-bench-augment-") as tmp:
        source = ingest([samples_dir(stage)], out=Path(tmp) / "source").version
        report = augment(
            source, AugmentConfig(total=total, seed=seed), out=Path(tmp) / "augmented", progress=progress
        )
    attempts = report.attempts
    return {
        "stage": stage,
        "sources": len(report.sources),
        "accepted": report.generated,
        "attempts": attempts,
        "replayed": report.replayed,
        "acceptance": report.generated / attempts if attempts else 0.0,
        "seconds": report.seconds,
        "timings": report.timings,
        "accepted_per_minute": report.generated / report.seconds * 60 if report.seconds else 0.0,
    }

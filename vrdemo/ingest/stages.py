"""Each stage's part of ingest, registered by the stage's own module.

Ingest itself (`pipeline.py`) knows no stage: it reads the logs, asks the stage's part for
a demonstration of each (the operator's commands at the decision rate) and for the replay
of all of them in the stage's env, and writes the dataset. The built-in stages register
theirs in `ingest/hand.py` and `ingest/lift.py`; a stage from elsewhere calls `register`
beside its `envs.stages.register` (tests/test_registry.py's toy stage does).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable

from vrdemo.config import ConfigError
from vrdemo.registry import StageParts

if TYPE_CHECKING:
    from vrdemo.ingest.demonstration import Demonstration
    from vrdemo.ingest.replay import Episode
    from vrdemo.readers import RawLog


# The ingest config (pipeline.IngestConfig) the parts are called with: typed loosely here, since
# pipeline.py looks the parts up in this module.
IngestConfig = Any


@dataclass(frozen=True)
class IngestStage:
    # a log's demonstration: the operator's commands at the decision rate (and the continuous ones)
    demonstration: Callable[[RawLog, IngestConfig], Demonstration]
    # the demonstrations replayed in the stage's env, in order: the dataset's episodes
    replay: Callable[[list[Demonstration], IngestConfig], list[Episode]]
    # the IngestConfig field holding the env config the stage replays in; None: the env config's defaults
    env_field: str | None = None


_PARTS: StageParts[IngestStage] = StageParts(
    "ingest",
    lambda stage, known: ConfigError(
        f"the {stage} stage has no ingest (its recorded logs have no converter)"
    ),
)
register, unregister, names = _PARTS.register, _PARTS.unregister, _PARTS.names
get = _PARTS.get

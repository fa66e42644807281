"""Each stage's part of live recording, registered by the stage's own module (record/hand.py,
record/lift.py): how its headset frames are read and followed, and what its session logs and
page need. A stage without one cannot be recorded live.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

from vrdemo.registry import StageParts

if TYPE_CHECKING:
    from vrdemo.ingest.pipeline import IngestConfig
    from vrdemo.readers import RawLog

# The live episode (live.LiveEpisode) and the session (session.RecordSession) the parts are called
# with: typed loosely here, since those modules look the parts up in this one.
LiveEpisode = Any
RecordSession = Any


@dataclass(frozen=True)
class LiveStage:
    """A stage's part of live recording: how its frames are read and its decisions followed."""

    # (record, path, line) -> (t, value, tracked)
    parse_frame: Callable[[dict, Path, int], tuple[float, Any, bool]]
    stream: Callable[[list, list, list, list], Any]  # (times, values, tracked, lines) -> the log's stream
    limit: Callable[[IngestConfig], int]  # decisions an episode lasts at most
    follow: Callable[[LiveEpisode, RawLog, int], int]  # (episode, log so far, ready) -> decisions stepped
    status: Callable[[Any], str]  # (batch) -> what the page shows while recording
    header: Callable[[RecordSession], dict]  # the log header's fields of the stage's input
    # the robot point the page puts at the operator's hand or controller (the palm centre; the arm's start target)
    anchor: Callable[[RecordSession], list]
    retargets: bool = False  # the log names the hand retargeting it was followed with


_PARTS: StageParts[LiveStage] = StageParts(
    "live recording",
    lambda stage, known: ValueError(f"the {stage} stage cannot be recorded live (known: {', '.join(known)})"),
)
register, unregister, names = _PARTS.register, _PARTS.unregister, _PARTS.names
live_stage = _PARTS.get

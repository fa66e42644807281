"""Each stage's part of the dataset tools, registered by the stage's own module.

The report, `vrdemo viz serve` and `vrdemo quality` work on any dataset; what only a stage
knows comes from here: its per-episode figures (what the robot was asked, what it did) and
its own quality scores. The built-in stages register theirs in `dataset/hand.py` and
`dataset/lift.py`; a dataset of a stage without a part gets the generic figures and scores.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

from vrdemo.registry import StageParts

if TYPE_CHECKING:
    from vrdemo.dataset.loading import Dataset

# (dataset, episode) -> [(title, PNG data URI)]
EpisodePlots = Callable[["Dataset", int], list[tuple[str, str]]]
# (dataset, the episode's frames, its vrdemo metadata) -> the score, or None where it does not apply
Score = Callable[["Dataset", dict, dict], "float | None"]


@dataclass(frozen=True)
class DatasetStage:
    episode_plots: EpisodePlots | None = None  # None: the report's generic plots
    # the operator's command starts with a position this many values wide (the lift's controller): its
    # path length is that position's, over the decisions the operator had; 0: the whole command's
    position_command: int = 0
    scores: dict[str, Score] = field(default_factory=dict)  # quality scores only this stage has


_PARTS: StageParts[DatasetStage] = StageParts("dataset part", None)
register, unregister, names = _PARTS.register, _PARTS.unregister, _PARTS.names
_NONE = DatasetStage()


def get(stage: str | None) -> DatasetStage:
    """The stage's part; a stage without one (or a dataset of no known stage) gets the generic one."""
    return _PARTS.find(stage) or _NONE

"""Each stage's augmenter, registered by the stage's own module (augment/hand.py, augment/lift.py).

`vrdemo augment` itself (pipeline.py) reads the source dataset, asks the stage's part for the
accepted augmentations and writes the new version; the part also names the env config it
replays in (its field in a dataset's recorded env parameters) and may widen it for what it draws.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable

from vrdemo.registry import StageParts

if TYPE_CHECKING:
    from vrdemo.augment.config import AugmentConfig
    from vrdemo.augment.sources import Sources


def _same_env(env: Any, config: AugmentConfig) -> Any:
    return env


@dataclass(frozen=True)
class AugmentStage:
    # (sources, usable source positions, wanted per source, env config, config, progress)
    #   -> (SourceReport per source, [(episode, metadata)] accepted, candidates replayed)
    augment: Callable[[Sources, list[int], list[int], Any, AugmentConfig, Any], tuple[list, list, int]]
    env_field: str  # its env config's key in a dataset's env parameters ("hand_env")
    # the source's env as the new version's (hand: with the procedural families it draws)
    env_for: Callable[[Any, AugmentConfig], Any] = _same_env


_PARTS: StageParts[AugmentStage] = StageParts("augmenter", None)
register, unregister, names = _PARTS.register, _PARTS.unregister, _PARTS.names
get = _PARTS.get

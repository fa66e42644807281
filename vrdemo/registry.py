"""A registry of each stage's part of one layer (ingest's, augment's, the dataset tools', live
recording's): filled by the stage modules of that layer, looked up by stage name."""

from __future__ import annotations

from typing import Callable, Generic, TypeVar

Part = TypeVar("Part")


class StageParts(Generic[Part]):
    """`what`: the layer's name for its part (in messages); `missing(stage)`: the error a lookup of a
    stage without a part raises (default: KeyError)."""

    def __init__(self, what: str, missing: Callable[[str, tuple[str, ...]], Exception] | None = None):
        self.what = what
        self._missing = missing
        self._parts: dict[str, Part] = {}

    def register(self, stage: str, part: Part) -> Part:
        if stage in self._parts:
            raise ValueError(f"the {stage} stage's {self.what} is already registered")
        self._parts[stage] = part
        return part

    def unregister(self, stage: str) -> None:
        self._parts.pop(stage, None)

    def names(self) -> tuple[str, ...]:
        return tuple(self._parts)

    def find(self, stage: str | None) -> Part | None:
        return self._parts.get(stage or "")

    def get(self, stage: str) -> Part:
        part = self._parts.get(stage)
        if part is None:
            raise self._missing(stage, self.names()) if self._missing else KeyError(stage)
        return part

"""One live episode: headset frames in, env decisions out, the raw log kept.

Live recording runs the very code ingest runs, on the frames received so far:
the reader's per-frame checks (readers.jsonl), the demonstration builder
(ingest.demonstration: resample, retarget, smoothing / controller mapping) and
the per-decision discretization of replay (ingest.replay). Decisions are
clocked by the *device's* frame times, as ingest's resampling is: decision k
(at t_0 + k dt_fixed) is stepped as soon as a frame later than t_k has arrived,
because from then on its sample-and-hold input cannot change. That is why
`vrdemo ingest` of a recorded log reproduces what the operator saw, and why a
slow network delays the robot but never changes what it does.

Frames that arrive with a time at or before the last one (stale or repeated)
are dropped and counted, not logged: the log holds what the robot followed.
So are frames closer than `min_interval` to the last one kept (faster than any
headset renders): an episode's frames are bounded by its length in device time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import orjson

from vrdemo import jsonsafe
from vrdemo.envs import stages
from vrdemo.envs.batch import SceneRecord
from vrdemo.ingest.pipeline import IngestConfig
from vrdemo.ingest.resample import close_clock_jumps
from vrdemo.readers import RawLog
from vrdemo.readers.jsonl import write_jsonl
from vrdemo.readers.raw_log import parse_header
from vrdemo.record.stages import live_stage

SKELETON = "webxr25"  # what WebXR's XRHand gives


@dataclass
class Outcome:
    """What the operator saw at the end of an episode (also written into the log's header)."""

    success: bool
    decisions: int
    detail: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"success": self.success, "decisions": self.decisions, **self.detail}


class LiveEpisode:
    """An episode being recorded in `batch` slot 0 (a HandBatch or LiftBatch of one)."""

    def __init__(
        self,
        stage: str,
        batch,
        scene: dict,
        header: dict,
        config: IngestConfig,
        min_interval: float = 0.0,
        driver=None,
        takeover_button: str | None = None,
    ):
        self.stage, self.batch, self.config = stage, batch, config
        # a policy drives, the operator taking over (record/policy_control.PolicyDriver); None: the operator drives
        self.driver = driver
        self.takeover_button = takeover_button
        self.header = dict(header, stage=stage, scene=scene)
        self.name = str(self.header["episode"])
        self.path = Path(f"{self.name}.jsonl")  # names problems in messages; the log is written elsewhere
        self.parsed_header = parse_header(
            dict(self.header, format="vrdemo.raw_log", version=1), self.path, 1, 1
        )
        self.part = live_stage(stage)
        if self.part.retargets and "retarget_method" not in self.header:
            # the log names how its hand was retargeted live, so ingest reads it so whatever its defaults become
            self.header["retarget_method"] = config.retarget.method_for(self.parsed_header)
            self.parsed_header = parse_header(
                dict(self.header, format="vrdemo.raw_log", version=1), self.path, 1, 1
            )
        # Each frame's log line as compact JSON: bytes hold a flooded episode in a quarter of the
        # memory its parsed records would take.
        self.records: list[bytes] = []
        self._t: list[float] = []
        self._values: list = []
        self._tracked: list[bool] = []
        self._pressed: list[bool] = []  # the frame asks for the operator's control (a takeover act)
        self.stale = 0
        self.min_interval = min_interval
        self.crowded = 0  # frames dropped for following the last one within min_interval
        self.decided = 0
        self.outcome: Outcome | None = None
        self.actions: list[np.ndarray] = []
        self.step_seconds: list[float] = []
        scene_type: type[SceneRecord] = stages.get(stage).scene
        batch.reset(0, scene_type.from_dict(scene))
        self.limit = self.part.limit(config)

    # ------------------------------------------------------------------ input
    def add_frame(self, record: dict) -> int:
        """Take one frame record (raw log format); step every decision it completes. Returns how many."""
        if self.outcome is not None:
            return 0
        given: Any = record.get("t")  # any JSON value: only a number is compared
        if (
            self._t
            and jsonsafe.number(given)
            and given > self._t[-1]
            and given < self._t[-1] + self.min_interval
        ):
            self.crowded += 1  # before the frame's checks: a flood of them costs little
            return 0
        line = len(self.records) + 2  # the line it will have in the log
        t, value, tracked = self.part.parse_frame(record, self.path, line)
        if self._t and t <= self._t[-1]:
            self.stale += 1
            return 0
        self.records.append(orjson.dumps(record))
        self._t.append(t)
        self._values.append(value)
        self._tracked.append(tracked)
        self._pressed.append(self._takeover_pressed(record))
        return self._step_ready()

    def _takeover_pressed(self, record: dict) -> bool:
        if record.get("takeover") is True:
            return True
        buttons = record.get("buttons")
        return bool(
            self.takeover_button and isinstance(buttons, dict) and buttons.get(self.takeover_button) is True
        )

    def pressed_at(self, k: int) -> bool:
        """Whether the frame decision k samples (the latest at or before its time) asks for control."""
        closed, _ = close_clock_jumps(np.asarray(self._t), self.config.clock_jump)
        i = int(np.searchsorted(closed, closed[0] + k * self._dt + 1e-9, side="right")) - 1
        return self._pressed[max(i, 0)]

    def drive(self, k: int, operator_actions: np.ndarray, command: np.ndarray | None = None) -> np.ndarray:
        """Decision k's actions (1, B): the operator's, or with a policy driving, the policy's
        wherever the operator does not hold control. `command`: the hand's commanded theta."""
        if self.driver is None:
            return operator_actions
        obs = self.batch.observe()[0]
        return self.driver.act(obs, operator_actions, self.pressed_at(k), command)

    def _available(self) -> int:
        """Decisions whose input is final: those at or before the latest frame (on the gap-closed clock)."""
        closed, _ = close_clock_jumps(np.asarray(self._t), self.config.clock_jump)
        return int(math.floor((closed[-1] - closed[0]) / self._dt + 1e-9)) + 1

    @property
    def _dt(self) -> float:
        return self.config.env_config(self.stage).dt_fixed

    def _log_so_far(self) -> RawLog:
        lines = list(range(2, len(self._t) + 2))
        stream = self.part.stream(self._t, self._values, self._tracked, lines)
        return RawLog(
            self.path, "", "vrdemo-jsonl", self.parsed_header, stream, [], {"reordered": 0, "duplicates": 0}
        )

    def _step_ready(self) -> int:
        ready = min(self._available(), self.limit)
        if ready <= self.decided:
            return 0
        if not any(self._tracked):
            return 0  # nothing to follow yet; the robot holds still
        stepped = self.part.follow(self, self._log_so_far(), ready)
        self.decided += stepped
        return stepped

    # ----------------------------------------------------------------- status
    @property
    def frame_count(self) -> int:
        return len(self.records)

    @property
    def first_t(self) -> float | None:
        return self._t[0] if self._t else None

    @property
    def last_t(self) -> float | None:
        return self._t[-1] if self._t else None

    @property
    def status(self) -> str:
        if self.outcome is not None:
            return "success" if self.outcome.success else "fail"
        if not self.records:
            return "waiting"
        return self.part.status(self.batch)

    def progress(self) -> float:
        return min(1.0, self.decided / self.limit)

    # ----------------------------------------------------------------- output
    def log_header(self, discarded: str | None = None) -> dict:
        header = dict(self.header, recorder="vrdemo record", stale_frames_dropped=self.stale)
        if self.outcome is not None:
            header["live_outcome"] = self.outcome.to_dict()
        if self.driver is not None:
            header["policy_control"] = self.driver.record()
        if discarded is not None:
            header["discarded"] = discarded
        return header

    def write(self, folder: Path) -> Path:
        """The finished episode as a raw log in `folder` (atomically)."""
        if self.outcome is None:
            raise RuntimeError("the episode has not ended")
        return write_jsonl(Path(folder) / f"{self.name}.jsonl", self.log_header(), self.records)

    def write_discarded(self, folder: Path, reason: str) -> Path | None:
        """Keep a partial episode aside (`discarded/NAME.jsonl.discarded`): ingest never reads it as a log."""
        if not self.records:
            return None
        return write_jsonl(
            Path(folder) / "discarded" / f"{self.name}.jsonl.discarded", self.log_header(reason), self.records
        )


def new_batch(stage: str, config: IngestConfig, skill=None):
    """The one-slot simulator a live session steps (the same classes replay uses); `skill`: the
    lift stage's hand skill (a PolicySkill), the scripted expert when None."""
    return stages.get(stage).make_sim(1, config.env_config(stage), nthread=1, skill=skill)


__all__ = ["LiveEpisode", "Outcome", "new_batch", "SKELETON"]

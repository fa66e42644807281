"""The lift stage's part of live recording: controller frames mapped to the arm's commands and
stepped decision by decision as ingest replays them; the page puts the arm's start target at the
controller."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from vrdemo.envs.lift.env import lift_outcome
from vrdemo.envs.lift.sim import GRASP, LIFT, REACH, TEST
from vrdemo.envs.stages import LIFT as LIFT_STAGE
from vrdemo.ingest.demonstration import from_controller_log
from vrdemo.ingest.pipeline import IngestConfig
from vrdemo.ingest.replay import lift_actions
from vrdemo.readers import RawLog
from vrdemo.readers.jsonl import controller_stream, parse_controller_frame
from vrdemo.record.live import LiveEpisode, Outcome
from vrdemo.record.stages import LiveStage, register

PHASE_NAMES = {REACH: "reach", GRASP: "grasp (skill)", LIFT: "lift", TEST: "force test"}


def _controller_frame(record: dict, path: Path, line: int) -> tuple[float, Any, bool]:
    value = parse_controller_frame(record, path, line)
    return value["t"], value, value["tracked"]


def _follow_lift(episode: LiveEpisode, log: RawLog, ready: int) -> int:
    """Step the lift decisions up to `ready` from the controller log so far; returns how many."""
    c = episode.config
    stepped = 0
    demo = from_controller_log(
        log, c.lift_env.dt_fixed, np.asarray(c.lift_env.initial_target, float), c.controller, c.clock_jump
    )
    assert demo.controller is not None and demo.pitch is not None
    assert demo.yaw is not None and demo.grasp is not None
    b = episode.batch
    for k in range(episode.decided, min(ready, demo.decisions)):
        start = time.perf_counter()
        actions, control = lift_actions(
            b, demo.controller[k][None], demo.pitch[k : k + 1], demo.yaw[k : k + 1], demo.grasp[k : k + 1]
        )
        actions = episode.drive(k, actions)
        actions[~control] = 0  # the env ignores them while the skill runs; logged as ingest replays them
        result = b.step(actions)
        episode.step_seconds.append(time.perf_counter() - start)
        episode.actions.append(actions[0])
        stepped += 1
        if result.terminated[0] or result.truncated[0] or k + 1 >= episode.limit:
            episode.outcome = Outcome(bool(result.success[0]), k + 1, lift_outcome(b, 0))
            break
    return stepped


def _lift_limit(config: IngestConfig) -> int:
    return config.lift_env.max_decisions


register(
    LIFT_STAGE.name,
    LiveStage(
        _controller_frame,
        lambda times, values, tracked, lines: controller_stream(values, lines),
        _lift_limit,
        _follow_lift,
        lambda batch: PHASE_NAMES.get(int(batch.phase[0]), "running"),
        header=lambda session: {"controller_frame": "tracking_origin"},
        anchor=lambda session: list(session.ingest_config.lift_env.initial_target),
    ),
)

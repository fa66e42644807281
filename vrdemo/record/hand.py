"""The hand stage's part of live recording: WebXR hand frames, retargeted and stepped decision
by decision as ingest replays them; the page puts the palm centre at the operator's hand."""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vrdemo.envs.stages import HAND
from vrdemo.ingest.demonstration import from_hand_log
from vrdemo.ingest.replay import hand_actions
from vrdemo.readers import RawLog
from vrdemo.readers.jsonl import hand_stream, parse_hand_frame
from vrdemo.record.live import SKELETON, LiveEpisode, Outcome
from vrdemo.record.stages import LiveStage, register

if TYPE_CHECKING:
    from vrdemo.record.session import RecordSession


def _hand_frame(record: dict, path: Path, line: int) -> tuple[float, Any, bool]:
    t, poses, tracked = parse_hand_frame(record, SKELETON, path, line)
    return t, poses, tracked


def _follow_hand(episode: LiveEpisode, log: RawLog, ready: int) -> int:
    """Step the hand decisions up to `ready` from the retargeted log so far; returns how many."""
    c = episode.config
    stepped = 0
    demo = from_hand_log(log, c.hand_env.dt_fixed, c.hand_env.n_grasp, c.retarget, c.clock_jump)
    assert demo.theta is not None
    for k in range(episode.decided, ready):
        start = time.perf_counter()
        actions = episode.drive(k, hand_actions(episode.batch, demo.theta[k][None]), demo.theta[k])
        result = episode.batch.step(actions)
        episode.step_seconds.append(time.perf_counter() - start)
        episode.actions.append(actions[0])
        stepped += 1
        if result.terminated[0]:
            episode.outcome = Outcome(
                bool(result.success[0]),
                k + 1,
                {"object": episode.header["scene"]["kind"], "force_test": result.force_test[0].tolist()},
            )
            break
    return stepped


def _header(session: RecordSession) -> dict:
    header: dict = {"skeleton": SKELETON}
    if session.config.calibration:
        header["calibration"] = {k: list(v) for k, v in session.config.calibration.items()}
    if session.config.calibrate:
        header["calibration_pose"] = session.calibration_pose
    return header


register(
    HAND.name,
    LiveStage(
        _hand_frame,
        lambda times, values, tracked, lines: hand_stream(list(zip(times, values, tracked)), lines),
        lambda config: config.hand_env.n_grasp,
        _follow_hand,
        lambda batch: "grasping",
        header=_header,
        anchor=lambda session: session.batch.hm.palm_pos.tolist(),
        retargets=True,
    ),
)

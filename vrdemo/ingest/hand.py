"""The hand stage's part of ingest: hand-tracking logs retargeted to the BarrettHand, replayed in the hand env."""

from __future__ import annotations

from typing import TYPE_CHECKING

from vrdemo.envs.stages import HAND
from vrdemo.ingest.demonstration import Demonstration, from_hand_log
from vrdemo.ingest.replay import Episode, replay_hand
from vrdemo.ingest.stages import IngestStage, register
from vrdemo.readers import RawLog

if TYPE_CHECKING:
    from vrdemo.ingest.pipeline import IngestConfig


def demonstration(log: RawLog, config: IngestConfig) -> Demonstration:
    env = config.hand_env
    return from_hand_log(log, env.dt_fixed, env.n_grasp, config.retarget, config.clock_jump)


def replay(demos: list[Demonstration], config: IngestConfig) -> list[Episode]:
    return replay_hand(demos, config.hand_env)


register(HAND.name, IngestStage(demonstration, replay, env_field="hand_env"))

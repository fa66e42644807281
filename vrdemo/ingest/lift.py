"""The lift stage's part of ingest: controller logs mapped to the arm's commands, replayed in the lift env."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from vrdemo.envs.stages import LIFT
from vrdemo.ingest.demonstration import Demonstration, from_controller_log
from vrdemo.ingest.replay import Episode, replay_lift
from vrdemo.ingest.stages import IngestStage, register
from vrdemo.readers import RawLog

if TYPE_CHECKING:
    from vrdemo.ingest.pipeline import IngestConfig


def demonstration(log: RawLog, config: IngestConfig) -> Demonstration:
    env = config.lift_env
    return from_controller_log(
        log, env.dt_fixed, np.asarray(env.initial_target, float), config.controller, config.clock_jump
    )


def replay(demos: list[Demonstration], config: IngestConfig) -> list[Episode]:
    return replay_lift(demos, config.lift_env)


register(LIFT.name, IngestStage(demonstration, replay, env_field="lift_env"))

"""A raw log turned into decision-rate commands: what the operator asked for at each tick.

Hand stage: the retargeted BarrettHand targets theta (K, 8). Lift stage: the
controller's position in robot space (K, 3), the thumbstick's pitch/yaw actions
and the grasp button (K,). Discretization against the env's current targets
happens during replay (replay.py), exactly as it happens live.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vrdemo.config import ConfigError
from vrdemo.envs.commands import stick_actions
from vrdemo.envs.stages import HAND, LIFT
from vrdemo.ingest.calibration import load_calibration
from vrdemo.ingest.controller import ControllerConfig, controller_targets
from vrdemo.ingest.interventions import PolicyControl
from vrdemo.ingest.resample import resample
from vrdemo.ingest.retarget import HandRetargeter, RetargetConfig, log_features, smooth_sequence
from vrdemo.readers import ControllerStream, LogError, RawLog


@dataclass
class Demonstration:
    log: RawLog
    stage: str
    decisions: int
    theta: np.ndarray | None = None  # hand: (K, 8)
    controller: np.ndarray | None = None  # lift: (K, 3) robot frame
    pitch: np.ndarray | None = None  # lift: (K,) actions
    yaw: np.ndarray | None = None
    grasp: np.ndarray | None = None  # lift: (K,) bool
    stick: np.ndarray | None = None  # lift: (K, 2) thumbstick x, y
    counts: dict = field(default_factory=dict)
    method: str | None = None  # hand: the retargeting method that read the log (retarget.METHODS)
    control: PolicyControl | None = None  # a policy drove, the operator took over at times (interventions.py)


def hand_theta(
    log: RawLog, retarget: RetargetConfig, calibration: dict | None = None
) -> tuple[np.ndarray, str]:
    """(T, 8) theta of every frame of a hand-tracking log, and the retargeting method that read it.

    `calibration` (feature ranges) replaces the header's own where given."""
    method = retarget.method_for(log.header)
    features = log_features(log, method)
    if calibration is None:
        calibration = _operator_calibration(log, retarget)
    retargeter = HandRetargeter(
        retarget, calibration=_calibration(log) if calibration is None else calibration, method=method
    )
    return retargeter.theta(features), method


def _operator_calibration(log: RawLog, retarget: RetargetConfig) -> dict | None:
    """The ranges of the operator calibration a log's header or the config names, if any."""
    name = log.header.extra.get("operator_calibration") or retarget.operator_calibration
    return None if name is None else load_calibration(retarget.calibration_dir, str(name), log.header.hand)


def _calibration(log: RawLog) -> dict:
    cal = log.header.calibration
    try:
        return {k: (float(v[0]), float(v[1])) for k, v in cal.items()}
    except (TypeError, ValueError, IndexError):
        raise LogError(log.path, None, "header: calibration must map feature names to [low, high]") from None


def from_hand_log(
    log: RawLog, dt: float, decisions: int, retarget: RetargetConfig, clock_jump: float
) -> Demonstration:
    stream = log.stream
    try:
        theta, method = hand_theta(log, retarget)
        picked = resample(stream.t, stream.tracked, dt, decisions, clock_jump)
    except ConfigError as exc:
        raise LogError(log.path, None, str(exc)) from None
    except ValueError as exc:
        raise LogError(log.path, None, str(exc)) from None
    counts = dict(
        log.counts,
        **picked.counts,
        frames=len(stream.t),
        beyond_episode=int(np.sum(stream.t > picked.times[-1] + dt)),
    )
    return Demonstration(
        log,
        HAND.name,
        decisions,
        theta=smooth_sequence(theta[picked.index], retarget.smoothing),
        counts=counts,
        method=method,
    )


def from_controller_log(
    log: RawLog, dt: float, start_target: np.ndarray, config: ControllerConfig, clock_jump: float
) -> Demonstration:
    stream = log.stream
    assert isinstance(stream, ControllerStream), f"{log.path}: not a controller log"
    try:
        picked = resample(stream.t, stream.tracked, dt, None, clock_jump)
    except ValueError as exc:
        raise LogError(log.path, None, str(exc)) from None
    if config.grasp_button not in stream.buttons:
        buttons = ", ".join(sorted(stream.buttons)) or "none"
        raise LogError(
            log.path,
            None,
            f"the grasp button {config.grasp_button!r} never appears in this log (buttons seen: {buttons})",
        )
    i = picked.index
    origin = stream.position[np.flatnonzero(stream.tracked)[0]]
    pitch, yaw = stick_actions(stream.thumbstick[i], config.stick_dead_zone)
    counts = dict(log.counts, **picked.counts, frames=len(stream.t))
    return Demonstration(
        log,
        LIFT.name,
        len(i),
        controller=controller_targets(stream.position[i], origin, start_target, config),
        pitch=pitch,
        yaw=yaw,
        grasp=stream.buttons[config.grasp_button][i],
        stick=stream.thumbstick[i],
        counts=counts,
    )

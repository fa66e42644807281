"""From a log's irregular frames to the env's fixed decision times.

Quest logs arrive at 30-90 Hz with jitter and dropouts; the env decides every
dt_fixed, and LeRobot stores timestamp = frame_index / fps. Decision k happens
at t_k = t_0 + k * dt_fixed (t_0: the first frame) and uses the **latest tracked
frame at or before t_k** (sample and hold), which is what live recording does
at each tick, so ingest and `vrdemo record` see the same inputs. A decision
whose latest tracked frame is older than 1.5 frame intervals (a dropout, or
untracked frames) holds the last value and is counted (`held`). A forward jump of the clock longer than `clock_jump` seconds is
closed up (the frames after it are shifted back to one frame interval after the
frame before it) and counted, so a paused or re-synced device clock does not
become seconds of held input. (Backward jumps are refused by the readers.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Resampled:
    index: np.ndarray  # (K,) frame used by each decision (into the stream's arrays)
    held: np.ndarray  # (K,) bool: the input was stale (tracking lost or frames dropped)
    times: np.ndarray  # (K,) decision times on the log's (gap-closed) clock
    counts: dict  # held, untracked, clock_jumps


def close_clock_jumps(t: np.ndarray, clock_jump: float) -> tuple[np.ndarray, int]:
    if len(t) < 2:
        return t.copy(), 0
    gaps = np.diff(t)
    typical = float(np.median(gaps)) if len(gaps) else 0.0
    jumps = gaps > clock_jump
    fixed = np.where(jumps, typical, gaps)
    return np.concatenate([[t[0]], t[0] + np.cumsum(fixed)]), int(jumps.sum())


def resample(
    t: np.ndarray, tracked: np.ndarray, dt: float, decisions: int | None = None, clock_jump: float = 0.5
) -> Resampled:
    """Choose the frame of each decision. `decisions` fixes the count (the env's episode length);
    by default the log's duration decides (one decision per dt from the first frame to the last)."""
    t, jumps = close_clock_jumps(np.asarray(t, float), clock_jump)
    valid = np.flatnonzero(tracked)
    if len(valid) == 0:
        raise ValueError("no tracked frame in the log")
    if decisions is None:
        decisions = int(np.floor((t[-1] - t[0]) / dt + 1e-9)) + 1
    times = t[0] + dt * np.arange(decisions)
    # Latest tracked frame at or before each decision time (the first tracked frame before any).
    position = np.searchsorted(t[valid], times + 1e-9, side="right") - 1
    index = valid[np.maximum(position, 0)]
    # Held: the input is older than the log's own rhythm explains (a dropout or
    # untracked frames), not merely a log slower than the decision rate.
    interval = float(np.median(np.diff(t))) if len(t) > 1 else dt
    age = times - t[index]
    held = (age > 1.5 * max(interval, dt)) | (position < 0)
    return Resampled(
        index,
        held,
        times,
        {"held": int(held.sum()), "untracked": int((~tracked).sum()), "clock_jumps": jumps},
    )

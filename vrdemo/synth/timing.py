"""When a simulated Quest logs its frames: 72 Hz, jitter, dropouts."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

QUEST_HZ = 72.0


@dataclass
class FrameClock:
    """Frame times and tracking flags of one simulated recording."""

    times: np.ndarray  # (F,) s, increasing
    tracked: np.ndarray  # (F,) bool
    decision: np.ndarray  # (F,) index of the decision each frame's content is for


def frame_clock(
    rng: np.random.Generator,
    decisions: int,
    dt: float,
    tail: float = 0.3,
    start: float | None = None,
    jitter: float = 0.0015,
    dropouts: int = 2,
) -> FrameClock:
    """Frames covering `decisions` decision intervals plus a tail.

    Decision k happens at t_0 + k dt (t_0 = the first frame) and uses the latest
    tracked frame at or before it, so a frame at time t carries the operator's
    intent for the first decision at or after t. Dropouts are short windows
    (40-120 ms) whose frames are either missing or logged as untracked.
    """
    t0 = float(rng.uniform(100.0, 5000.0)) if start is None else start
    duration = (decisions - 1) * dt + tail
    count = int(duration * QUEST_HZ) + 1
    times = t0 + np.arange(count) / QUEST_HZ
    times[1:] += rng.normal(0.0, jitter, count - 1)
    times = np.maximum.accumulate(times)
    times[1:] = np.maximum(times[1:], times[:-1] + 1e-4)
    keep = np.ones(count, bool)
    tracked = np.ones(count, bool)
    for _ in range(dropouts):
        begin = rng.uniform(t0 + 0.1, t0 + duration - 0.2)
        window = (times >= begin) & (times < begin + rng.uniform(0.04, 0.12))
        if rng.uniform() < 0.5:
            keep &= ~window
        else:
            tracked &= ~window
    keep[0] = tracked[0] = True
    times, tracked = times[keep], tracked[keep]
    decision = np.ceil((times - t0) / dt - 1e-9).astype(int)
    return FrameClock(times, tracked, np.clip(decision, 0, None))

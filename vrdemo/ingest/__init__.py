"""Ingest: raw logs -> retargeted, resampled, discretized, replayed -> versioned LeRobot datasets.

Retargeting (retarget.py), the controller mapping (controller.py) and resampling
(resample.py) serve both ingest and live recording. Each stage's part of ingest (how its logs
become demonstrations, how they are replayed) is registered in `stages.py` by the stage's own
module (`hand.py`, `lift.py`).
"""

from vrdemo.ingest import hand, lift  # noqa: E402,F401  (the built-in stages register their parts)

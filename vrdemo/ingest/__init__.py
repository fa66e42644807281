"""Ingest: raw logs -> retargeted, resampled, discretized, replayed -> versioned LeRobot datasets.

Retargeting (retarget.py), the controller mapping (controller.py) and resampling
(resample.py) serve both ingest and live recording.
"""

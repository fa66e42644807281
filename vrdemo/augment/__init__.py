"""Demonstration augmentation (`vrdemo augment`): many physically checked episodes from a person's few.

Each stage's augmenter is registered in `stages.py` by its own module (`hand.py`, `lift.py`).
"""

from vrdemo.augment.pipeline import AugmentConfig, AugmentReport, augment
from vrdemo.augment.sources import SourceReport

__all__ = ["AugmentConfig", "AugmentReport", "SourceReport", "augment"]

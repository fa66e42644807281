"""Demonstration augmentation (`vrdemo augment`): many physically checked episodes from a person's few.

Each stage's augmenter is registered in `stages.py` by its own module (`hand.py`, `lift.py`).
"""

from vrdemo.augment import hand, lift  # noqa: F401  (the built-in stages register their augmenters)
from vrdemo.augment.config import AugmentConfig
from vrdemo.augment.pipeline import AugmentReport, augment
from vrdemo.augment.sources import SourceReport

__all__ = ["AugmentConfig", "AugmentReport", "SourceReport", "augment"]

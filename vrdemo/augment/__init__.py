"""Demonstration augmentation (`vrdemo augment`): many physically checked episodes from a person's few."""

from vrdemo.augment.pipeline import AugmentConfig, AugmentReport, SourceReport, augment

__all__ = ["AugmentConfig", "AugmentReport", "SourceReport", "augment"]

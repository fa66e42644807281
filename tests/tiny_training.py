"""Small training configs for the tests: a base mapping with nested changes merged in."""

from __future__ import annotations

from vrdemo.config import from_dict
from vrdemo.policies.config import TrainConfig


def train_config(base: dict, **changes) -> TrainConfig:
    """`base` with `changes` applied: a dict value updates that section, anything else replaces the key."""
    data = {k: dict(v) if isinstance(v, dict) else v for k, v in base.items()}
    for k, v in changes.items():
        if isinstance(v, dict):
            data.setdefault(k, {}).update(v)
        else:
            data[k] = v
    return from_dict(TrainConfig, data)

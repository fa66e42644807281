"""Dataset tools: inspect, validate, quality scores, reports, edits; each stage's own part in `stages.py`."""

from vrdemo.dataset import hand, lift  # noqa: E402,F401  (the built-in stages register their parts)

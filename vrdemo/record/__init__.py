"""Live recording (`vrdemo record`): the server, its WebXR page, the session; each stage's own part in `stages.py`."""

from vrdemo.record import hand, lift  # noqa: E402,F401  (the built-in stages register their parts)

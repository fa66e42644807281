"""The one JSON decoder for everything vrdemo reads from outside: raw logs and their headers,
session logs, WebSocket messages, HTTP bodies, calibration and manifest files.

Threat: a file or a message is data from a headset, a disk or a page, and may be broken or
hostile. What it must not do: crash a reader with a `RecursionError`, bring a non-finite number
into a dataset, or pass a boolean off as a number (`True == 1` in Python).

What this module guarantees, for every document it returns:
- it is strict JSON as orjson reads it: no `NaN`, `Infinity`, no number that overflows a double
  (`1e999`), no integer beyond 64 bits, valid UTF-8; there is no more lenient fallback;
- it nests at most `max_depth` arrays and objects (`MAX_DEPTH` unless the caller says), checked
  before anything walks it;
- an error is a `JSONInputError` whose message says what is wrong and where (line, column).

Callers name the source (file and line, message number) when they turn the error into their own.
`number()` and `integer()` are the checks for fields where a number belongs.

    try:
        message = jsonsafe.loads(raw_bytes)
    except jsonsafe.JSONInputError as exc:
        refuse(f"message {n}: {exc}")
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import orjson

# Deep enough for any document vrdemo writes (a log frame nests 3 levels, a manifest 4); shallow
# enough that no recursive walk of a document can reach Python's recursion limit.
MAX_DEPTH = 64


class JSONInputError(ValueError):
    """A document that is not strict JSON, or nests too deeply. `line`/`column` are 1-based
    within the document given (None where not known)."""

    def __init__(self, message: str, line: int | None = None, column: int | None = None):
        super().__init__(message)
        self.message = message
        self.line = line
        self.column = column


def loads(data: bytes | bytearray | memoryview | str, *, max_depth: int = MAX_DEPTH) -> Any:
    """One JSON document, strictly: see the module docstring."""
    raw = data.encode("utf-8", "surrogatepass") if isinstance(data, str) else bytes(data)
    try:
        value = orjson.loads(raw)
    except orjson.JSONDecodeError as exc:
        raise JSONInputError(_reason(exc, max_depth), exc.lineno, exc.colno) from None
    depth_line = _too_deep_line(raw, max_depth)
    if depth_line is not None:
        raise JSONInputError(f"nested more than {max_depth} levels deep", depth_line)
    return value


def nesting_depth(raw: bytes) -> int:
    """The greatest nesting of arrays and objects in `raw` (brackets inside strings do not count).
    Exact for valid JSON; for any other input a figure that took no recursion to find."""
    return int(_depth_profile(raw).max(initial=0))


def _depth_profile(raw: bytes) -> np.ndarray:
    """The nesting depth after each byte of `raw`."""
    buf = np.frombuffer(raw, dtype=np.uint8)
    if buf.size == 0:
        return np.zeros(0, dtype=np.int32)
    index = np.arange(buf.size, dtype=np.int64)
    # A quote is a string's boundary unless an odd run of backslashes stands right before it.
    last_other = np.maximum.accumulate(np.where(buf == 0x5C, -1, index))
    quotes = np.flatnonzero(buf == 0x22)
    before = quotes - 1
    run = np.where(before >= 0, before - last_other[np.maximum(before, 0)], 0)
    boundary = np.zeros(buf.size, dtype=np.int8)
    boundary[quotes[run % 2 == 0]] = 1
    inside = (np.cumsum(boundary) - boundary) % 2 == 1
    step = np.isin(buf, (0x5B, 0x7B)).astype(np.int32) - np.isin(buf, (0x5D, 0x7D)).astype(np.int32)
    step[inside] = 0
    return np.cumsum(step, dtype=np.int32)


def number(value: Any) -> bool:
    """Whether `value` is a finite JSON number (a boolean is not one)."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def integer(value: Any) -> bool:
    """Whether `value` is a JSON integer (a boolean is not one)."""
    return isinstance(value, int) and not isinstance(value, bool)


def _too_deep_line(raw: bytes, max_depth: int) -> int | None:
    """The 1-based line of `raw` where the nesting first passes `max_depth`, or None. Counting the
    opening brackets is C-speed and settles nearly every document without the exact scan."""
    if raw.count(b"[") + raw.count(b"{") <= max_depth:
        return None
    deeper = np.flatnonzero(_depth_profile(raw) > max_depth)
    if deeper.size == 0:
        return None
    return raw.count(b"\n", 0, int(deeper[0])) + 1


def _reason(exc: orjson.JSONDecodeError, max_depth: int) -> str:
    """orjson's message in a user's words; the position is the error's line and column."""
    if "depth limit" in exc.msg or "recursion limit" in exc.msg:
        return f"nested more than {max_depth} levels deep"
    if "infinity when parsed" in exc.msg:
        return "a number beyond a double's range (it would be infinity)"
    at = exc.doc[exc.pos : exc.pos + 9] if isinstance(exc.doc, str) else ""
    constant = next((word for word in _CONSTANTS if at.lstrip("-").startswith(word)), None)
    if constant is not None:
        return f"{constant} is not a number (JSON has no NaN or infinity)"
    return exc.msg


_CONSTANTS = ("NaN", "Infinity", "nan", "inf")

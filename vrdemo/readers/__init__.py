"""Readers of raw demonstration logs (they know nothing of the rest of vrdemo).

`read_log(path)` detects the format from the file's first lines and returns a
`RawLog`: vrdemo's JSON Lines log (any of the three hand skeletons, or
controllers), or oculus_reader's logcat stream with its sidecar header.
"""

from __future__ import annotations

from pathlib import Path

from vrdemo.readers.jsonl import is_vrdemo_log, read_jsonl, write_jsonl
from vrdemo.readers.logcat import is_logcat, read_logcat
from vrdemo.readers.raw_log import ControllerStream, HandStream, LogError, LogHeader, RawLog

LOG_SUFFIXES = (".jsonl", ".log", ".logcat", ".txt")

__all__ = [
    "ControllerStream",
    "HandStream",
    "LogError",
    "LogHeader",
    "RawLog",
    "find_logs",
    "read_log",
    "write_jsonl",
]


def read_log(path: str | Path) -> RawLog:
    path = Path(path)
    if not path.is_file():
        raise LogError(path, None, "no such file")
    with open(path, "rb") as f:
        head = f.read(8192)
    if not head.strip():
        raise LogError(path, None, "empty file")
    try:
        first_lines = head.decode("utf-8", errors="strict").split("\n")[:20]
    except UnicodeDecodeError:
        first_lines = head.decode("utf-8", errors="replace").split("\n")[:20]
        if not is_logcat(first_lines):
            raise LogError(path, None, "not a text file: not a raw log") from None
    if is_vrdemo_log(first_lines[0]) or first_lines[0].lstrip().startswith("{"):
        return read_jsonl(path)
    if is_logcat(first_lines):
        return read_logcat(path)
    raise LogError(
        path, 1, "not a raw log: neither a vrdemo JSON Lines log nor an oculus_reader logcat stream"
    )


def find_logs(folder: str | Path) -> list[Path]:
    """The raw logs in `folder` (recursively), sorted; sidecar headers are not logs."""
    folder = Path(folder)
    return sorted(
        p
        for p in folder.rglob("*")
        if p.is_file()
        and p.suffix in LOG_SUFFIXES
        and not p.name.endswith(".header.json")
        and not p.name.startswith(".")
    )

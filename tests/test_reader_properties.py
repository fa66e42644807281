"""Property tests of the log readers: a shipped sample, mutated at random (bytes, numbers, nesting,
types, truncation), either loads with nothing but finite numbers in it, or is refused with a
LogError naming the file; never another exception, never a hang."""

import json
import math
import re
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vrdemo.paths import samples_dir
from vrdemo.readers import LogError, RawLog, read_log

FRAMES = 24  # of each sample: enough for every check, short enough for many examples
SETTINGS = settings(
    max_examples=120, deadline=2000, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)


def _head(path: Path, frames: int = FRAMES) -> list[str]:
    return path.read_text().splitlines()[: frames + 1]


def _session(path: Path) -> list[str]:
    header, *frames = _head(path, 2 * FRAMES)
    start = json.dumps({"marker": "episode_start", "episode": "a", "scene": json.loads(header)["scene"]})
    end = json.dumps({"marker": "episode_end", "live_outcome": {"success": True}})
    return [header, start, *frames[:FRAMES], end, *frames[FRAMES:]]


HAND = samples_dir("hand")
LIFT = samples_dir("lift")
# name -> the lines of a log (and, for a logcat stream, its sidecar header's text)
SOURCES = {
    "hand openxr26": _head(HAND / "hand_human_cube_01.jsonl"),
    "hand webxr25": _head(HAND / "hand_human_cube_00.jsonl"),
    "hand ovr24": _head(HAND / "hand_human_cube_03.jsonl"),
    "controller": _head(LIFT / "lift_top_00.jsonl"),
    "session": _session(HAND / "hand_human_cube_00.jsonl"),
}
LOGCAT = next(LIFT.glob("*.logcat"))
LOGCAT_LINES = LOGCAT.read_text().splitlines()[: FRAMES + 1]
SIDECAR = LOGCAT.with_name(LOGCAT.stem + ".header.json").read_text()

NUMBER = re.compile(rb"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")
ODD_VALUES = [
    b"1e999",
    b"-1e999",
    b"NaN",
    b"Infinity",
    b"-Infinity",
    b"true",
    b"false",
    b"null",
    b'"1.0"',
    b"[]",
    b"{}",
    b"1" + b"0" * 40,
    b"1e308",
    b"-0.0",
    b"[" * 2000,
    b"[" * 70 + b"0" + b"]" * 70,
    b"9" * 400 + b".0",
]


def _mutate(data: bytes, draw) -> bytes:
    """One mutation of a log's bytes, drawn by hypothesis."""
    kind = draw(st.sampled_from(["bytes", "number", "nesting", "value", "truncate", "line"]))
    if kind == "bytes":
        for _ in range(draw(st.integers(1, 4))):
            at = draw(st.integers(0, max(0, len(data) - 1)))
            data = data[:at] + draw(st.binary(min_size=0, max_size=3)) + data[at + 1 :]
        return data
    if kind == "number":
        numbers = list(NUMBER.finditer(data))
        for _ in range(draw(st.integers(1, 3))):
            m = numbers[draw(st.integers(0, len(numbers) - 1))]
            value = draw(
                st.sampled_from(ODD_VALUES) | st.floats(allow_nan=False).map(lambda f: repr(f).encode())
            )
            data = data[: m.start()] + value + data[m.end() :]
            numbers = list(NUMBER.finditer(data))
        return data
    if kind == "nesting":
        brackets = [m.start() for m in re.finditer(rb"[\[{]", data)]
        at = draw(st.sampled_from(brackets) if brackets else st.integers(0, len(data)))
        depth = draw(st.sampled_from([10, 63, 65, 200, 1100, 50_000]))
        return data[:at] + b"[" * depth + data[at:]
    if kind == "truncate":
        return data[: draw(st.integers(0, len(data)))]
    lines = data.split(b"\n")
    n = draw(st.integers(0, len(lines) - 1))
    if kind == "line":
        lines.insert(
            n, draw(st.sampled_from(ODD_VALUES + [b"", b"{", b'{"marker": "episode_end"}', b"\x00\xff"]))
        )
        return b"\n".join(lines)
    try:  # kind == "value": one key of one record gets a value of another type
        record = json.loads(lines[n])
    except ValueError:
        return data
    if not isinstance(record, dict) or not record:
        return data
    key = draw(st.sampled_from(sorted(record)))
    json_values = st.recursive(
        st.none()
        | st.booleans()
        | st.integers(-(2**70), 2**70)
        | st.floats(allow_nan=False, allow_infinity=False)
        | st.text(max_size=5),
        lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=3), inner, max_size=3),
        max_leaves=10,
    )
    record[key] = draw(json_values)
    lines[n] = json.dumps(record).encode()
    return b"\n".join(lines)


def _numbers(value) -> list[float]:
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return []
    if isinstance(value, int | float):
        return [float(value)]
    if isinstance(value, dict):
        return [x for v in value.values() for x in _numbers(v)]
    if isinstance(value, list):
        return [x for v in value for x in _numbers(v)]
    return []


def _assert_finite(log: RawLog) -> None:
    for name, values in log.stream.__dict__.items():
        arrays = values.values() if isinstance(values, dict) else [values]
        for array in arrays:
            if np.issubdtype(np.asarray(array).dtype, np.number):
                assert np.all(np.isfinite(array)), name
    header = log.header
    assert all(math.isfinite(x) for x in _numbers([header.scene, header.calibration, header.extra]))
    assert header.version == 1 and type(header.version) is int
    for episode in log.episodes or []:
        _assert_finite(episode)


def _read(path: Path, names: tuple[Path, ...]) -> None:
    try:
        log = read_log(path)
    except LogError as exc:
        assert exc.path in {str(p) for p in names}, exc
        assert str(exc).startswith(exc.path)
        return
    _assert_finite(log)


@SETTINGS
@given(source=st.sampled_from(sorted(SOURCES)), data=st.data())
def test_mutated_jsonl_logs_load_finite_or_are_refused_by_name(source, data):
    text = ("\n".join(SOURCES[source]) + "\n").encode()
    mutated = _mutate(text, data.draw)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "log.jsonl"
        path.write_bytes(mutated)
        _read(path, (path,))


@SETTINGS
@given(data=st.data(), in_header=st.booleans())
def test_mutated_logcat_streams_and_sidecars_load_finite_or_are_refused_by_name(data, in_header):
    stream = ("\n".join(LOGCAT_LINES) + "\n").encode()
    sidecar = SIDECAR.encode()
    if in_header:
        sidecar = _mutate(sidecar, data.draw)
    else:
        stream = _mutate(stream, data.draw)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "lift.logcat"
        path.write_bytes(stream)
        side = Path(tmp) / "lift.header.json"
        side.write_bytes(sidecar)
        _read(path, (path, side))


@settings(max_examples=60, deadline=2000, derandomize=True)
@given(lines=st.lists(st.binary(max_size=80) | st.sampled_from(ODD_VALUES), min_size=1, max_size=6))
def test_random_bytes_are_refused_by_name(lines):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "random.jsonl"
        path.write_bytes(b"\n".join(lines))
        _read(path, (path,))

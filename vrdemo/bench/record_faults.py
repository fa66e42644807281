"""`vrdemo bench record --faults`: `vrdemo record` under a flood and slow connections, on loopback.

Each run starts `vrdemo record` as its own process (the code under `--code`, so another
checkout's server can be measured the same way) and measures it from outside:

- flood: an operator starts an episode and sends `rate` frame messages per second for
  `seconds` (the sample's hand pose, untracked, its device clock the wall clock: nothing to
  follow, so the episode runs on and takes every frame it keeps), then tracked frames at
  72 Hz until the episode ends. Meanwhile /status.json is fetched every 20 ms: its latency
  percentiles, the server's resident memory before and at its peak, whether the episode was
  saved. Then a second episode gets the same flood and is discarded: the longest status
  answer after the discard is how long discarding held the server.
- slow-loris: `connections` sockets send a request head one byte every 0.5 s; how many the
  server closed, and when the last one went.

Every loop is bounded by its own clock; the server is stopped at the end. The module needs
only the standard library, so it runs against any vrdemo checkout:
`python vrdemo/bench/record_faults.py --code /path/to/checkout`.
"""

from __future__ import annotations

import argparse
import base64
import json
import multiprocessing
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path
from typing import Any

TOKEN = "bench-record-faults-token"
SAMPLE = Path("datasets/samples/hand-scripted/hand_cube_00.jsonl")


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def _cpu_s(pid: int) -> float:
    """CPU seconds the process has used (user and system)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


class Server:
    """`vrdemo record` from the checkout at `code`, on a free port, in its own process."""

    def __init__(self, code: Path, out: Path, scenes: Path):
        self.port = _free_port()
        command = [sys.executable, "-m", "vrdemo.cli", "record", "--port", str(self.port), "--token", TOKEN]
        command += ["--out", str(out), "--scenes", str(scenes)]
        env = dict(os.environ, PYTHONPATH=str(code), PYTHONUNBUFFERED="1", MUJOCO_GL="egl")
        self.process = subprocess.Popen(
            command, cwd=code, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True
        )
        deadline = time.monotonic() + 120
        for line in self.process.stdout:  # type: ignore[union-attr]
            if "Ctrl-C stops" in line or time.monotonic() > deadline:
                break
        threading.Thread(target=self.process.stdout.read, daemon=True).start()  # type: ignore[union-attr]

    def status_url(self) -> str:
        return f"http://127.0.0.1:{self.port}/status.json?token={TOKEN}"

    def status(self) -> dict:
        with urllib.request.urlopen(self.status_url(), timeout=30) as response:
            return json.loads(response.read())

    def stop(self) -> None:
        self.process.send_signal(signal.SIGINT)
        try:
            self.process.wait(60)
        except subprocess.TimeoutExpired:
            self.process.kill()


def _poll(url: str, pid: int, stop, results) -> None:
    """The poller's process: /status.json every 20 ms until `stop` is set; (time, latency) pairs
    and the server's peak memory go back through `results`."""
    samples, peak = [], 0.0
    while not stop.is_set():
        start = time.perf_counter()
        try:
            with urllib.request.urlopen(url, timeout=30) as response:
                response.read()
            samples.append((time.monotonic(), time.perf_counter() - start))
        except OSError:
            samples.append((time.monotonic(), float("inf")))
        peak = max(peak, _rss_mb(pid))
        stop.wait(0.02)
    results.send((samples, peak))


class Poller:
    """Fetches /status.json every 20 ms from a process of its own (the flood's sender would
    otherwise delay its answers on this process's interpreter): latencies and peak memory."""

    def __init__(self, server: Server):
        context = multiprocessing.get_context("fork")
        self._stop = context.Event()
        self._results, sender = context.Pipe(duplex=False)
        self._process = context.Process(
            target=_poll, args=(server.status_url(), server.process.pid, self._stop, sender), daemon=True
        )
        self.samples: list = []
        self.peak_mb = 0.0

    def __enter__(self) -> "Poller":
        self._process.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        if self._results.poll(60):
            self.samples, self.peak_mb = self._results.recv()
        self._process.join(30)


class RawSocket:
    """A minimal WebSocket client on a plain socket: fast enough to send thousands of messages a
    second from Python (a library client is not), and it sees the server's backpressure as a
    blocking send. Messages are masked with a zero key (the payload unchanged)."""

    def __init__(self, port: int, path: str):
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=30)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall(
            f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n".encode()
        )
        answer = b""
        while b"\r\n\r\n" not in answer:
            answer += self.sock.recv(4096)
        head, self._buffer = answer.split(b"\r\n\r\n", 1)
        if b" 101 " not in head.split(b"\r\n")[0]:
            raise RuntimeError(f"handshake refused: {head.splitlines()[0]!r}")
        self.messages: list[dict] = []
        self.closed: str | None = None
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    @staticmethod
    def frame(payload: bytes, opcode: int = 0x1) -> bytes:
        n = len(payload)
        if n < 126:
            head = bytes([0x80 | opcode, 0x80 | n])
        elif n < 65536:
            head = bytes([0x80 | opcode, 0x80 | 126]) + n.to_bytes(2, "big")
        else:
            head = bytes([0x80 | opcode, 0x80 | 127]) + n.to_bytes(8, "big")
        return head + b"\0\0\0\0" + payload

    def send(self, *texts: str) -> None:
        data = b"".join(self.frame(t.encode()) for t in texts)
        with self._lock:
            self.sock.sendall(data)

    def _take(self, n: int) -> bytes:
        while len(self._buffer) < n:
            chunk = self.sock.recv(1 << 16)
            if not chunk:
                raise ConnectionError("closed by the server")
            self._buffer += chunk
        out, self._buffer = self._buffer[:n], self._buffer[n:]
        return out

    def _read(self) -> None:
        try:
            while True:
                b0, b1 = self._take(2)
                n = b1 & 0x7F
                if n == 126:
                    n = int.from_bytes(self._take(2), "big")
                elif n == 127:
                    n = int.from_bytes(self._take(8), "big")
                payload = self._take(n)
                opcode = b0 & 0x0F
                if opcode == 0x1:
                    self.messages.append(json.loads(payload))
                elif opcode == 0x9:
                    with self._lock:
                        self.sock.sendall(self.frame(payload, 0xA))
                elif opcode == 0x8:
                    code = int.from_bytes(payload[:2], "big") if len(payload) >= 2 else None
                    raise ConnectionError(f"closed by the server (code {code})")
        except OSError as exc:
            self.closed = str(exc)

    def seen(self, predicate) -> bool:
        return any(predicate(m) for m in list(self.messages))

    def close(self) -> None:
        try:
            with self._lock:
                self.sock.sendall(self.frame(b"\x03\xe8", 0x8))
        except OSError:
            pass
        self.sock.close()


def _flood(port: int, frame: dict, rate: int, seconds: float, end: str) -> dict:
    """One episode: start, the flood, then `end`: 'finish' (tracked frames until it ends) or 'discard'."""
    ws = RawSocket(port, f"/ws?token={TOKEN}")
    ws.send(json.dumps({"type": "hello", "stage": "hand", "role": "operator"}))
    ws.send(json.dumps({"type": "control", "action": "start"}))
    time.sleep(0.2)
    t0, wall0 = frame["t"], time.perf_counter()
    untracked = {k: v for k, v in frame.items() if k != "t"} | {"type": "frame", "tracked": False}
    head = json.dumps(untracked, separators=(",", ":"))[:-1] + ',"t":'  # the clock goes last: cheap to vary
    sent, batch = 0, max(1, rate // 1000)
    try:
        while (elapsed := time.perf_counter() - wall0) < seconds and ws.closed is None:
            clock = t0 + elapsed
            ws.send(*(f"{head}{clock + i * 1e-6:.6f}}}" for i in range(batch)))
            sent += batch
            ahead = sent / rate - (time.perf_counter() - wall0)
            if ahead > 0:
                time.sleep(ahead)
        result: dict[str, Any] = {
            "flood_rate": sent / max(elapsed, 1e-9),
            "outcome": None,
            "discarded": False,
        }
        if end == "discard":
            ws.send(json.dumps({"type": "control", "action": "discard"}))
            deadline = time.perf_counter() + 30
            while time.perf_counter() < deadline and ws.closed is None:
                if ws.seen(lambda m: m["type"] == "notice" and "discarded by the operator" in m["message"]):
                    result["discarded"] = True
                    break
                time.sleep(0.01)
        else:
            tracked = dict(frame, type="frame")
            deadline = time.perf_counter() + 60
            while time.perf_counter() < deadline and ws.closed is None:
                done = [m for m in list(ws.messages) if m["type"] == "state" and m.get("state") == "done"]
                if done:
                    result["outcome"] = done[-1].get("outcome")
                    break
                ws.send(json.dumps(dict(tracked, t=round(t0 + time.perf_counter() - wall0, 6))))
                time.sleep(1 / 72)
        result["closed"] = ws.closed
        return result
    finally:
        ws.close()


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return (
        ordered[min(len(ordered) - 1, int(round(q / 100 * (len(ordered) - 1))))] if ordered else float("nan")
    )


def flood(code: Path, rate: int = 5000, seconds: float = 10.0) -> dict:
    code = Path(code).resolve()
    with tempfile.TemporaryDirectory() as tmp:
        lines = (code / SAMPLE).read_text().splitlines()
        header, frame = json.loads(lines[0]), json.loads(lines[1])
        scenes = Path(tmp) / "scenes.json"
        scenes.write_text(json.dumps([header["scene"]] * 3))
        server = Server(code, Path(tmp) / "raw", scenes)
        try:
            server.status()
            time.sleep(1.0)
            before_mb = _rss_mb(server.process.pid)
            with Poller(server) as poller:
                start, cpu_start = time.monotonic(), _cpu_s(server.process.pid)
                kept = _flood(server.port, frame, rate, seconds, "finish")
                flood_end, cpu_end = time.monotonic(), _cpu_s(server.process.pid)
            status = server.status()
            latencies = [s for t, s in poller.samples if start <= t <= flood_end]
            result = {
                "rate": round(kept["flood_rate"]),
                "status_p50_ms": 1000 * _percentile(latencies, 50),
                "status_p95_ms": 1000 * _percentile(latencies, 95),
                "status_max_ms": 1000 * max(latencies, default=float("nan")),
                "server_cpu_share": (cpu_end - cpu_start) / (flood_end - start),  # of one core
                "memory_before_mb": before_mb,
                "memory_peak_mb": poller.peak_mb,
                "memory_growth_mb": poller.peak_mb - before_mb,
                "episode_saved": bool(status["saved"]),
                "connection": kept["closed"] or "kept",
            }
            control = RawSocket(server.port, f"/ws?token={TOKEN}")
            control.send(json.dumps({"type": "hello", "stage": "hand", "role": "operator"}))
            control.send(json.dumps({"type": "control", "action": "next"}))
            time.sleep(0.5)
            control.close()
            time.sleep(0.5)
            with Poller(server) as poller:
                discarding = _flood(server.port, frame, rate, seconds, "discard")
                after = time.monotonic()
                time.sleep(1.0)
            around = [s for t, s in poller.samples if t >= after - 3.0]
            result["discard_status_max_ms"] = 1000 * max(around, default=float("nan"))
            result["discarded_kept_aside"] = bool(server.status()["discarded"]) and discarding["discarded"]
            return result
        finally:
            server.stop()


def slow_loris(code: Path, connections: int = 150, seconds: float = 15.0) -> dict:
    code = Path(code).resolve()
    with tempfile.TemporaryDirectory() as tmp:
        header = json.loads((code / SAMPLE).read_text().splitlines()[0])
        scenes = Path(tmp) / "scenes.json"
        scenes.write_text(json.dumps([header["scene"]]))
        server = Server(code, Path(tmp) / "raw", scenes)
        try:
            head = f"GET /status.json HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\nX-Slow: ".encode()
            head += b"a" * 10_000
            sockets = [
                socket.create_connection(("127.0.0.1", server.port), timeout=10) for _ in range(connections)
            ]
            for s in sockets:
                s.setblocking(False)
            closed_at: dict[int, float] = {}
            start = time.monotonic()
            i = 0
            while len(closed_at) < connections and time.monotonic() - start < seconds:
                for k, s in enumerate(sockets):
                    if k in closed_at:
                        continue
                    try:
                        s.send(head[i : i + 1])
                        if s.recv(1) == b"":
                            closed_at[k] = time.monotonic() - start
                    except BlockingIOError:
                        pass
                    except OSError:
                        closed_at[k] = time.monotonic() - start
                i += 1
                time.sleep(0.5)
            answered = server.status()["stage"] == "hand"
            for s in sockets:
                s.close()
            return {
                "connections": connections,
                "closed": len(closed_at),
                "closed_within_10s": sum(1 for t in closed_at.values() if t <= 10.0),
                "last_closed_s": max(closed_at.values(), default=float("nan")),
                "watched_s": seconds,
                "status_answered": answered,
            }
        finally:
            server.stop()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--code", type=Path, default=Path(__file__).resolve().parents[2])
    parser.add_argument("--rate", type=int, default=5000)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--connections", type=int, default=150)
    parser.add_argument("--only", choices=["flood", "slow-loris"], default=None)
    args = parser.parse_args()
    if args.only in (None, "flood"):
        print(json.dumps({"flood": flood(args.code, args.rate, args.seconds)}), flush=True)
    if args.only in (None, "slow-loris"):
        print(json.dumps({"slow_loris": slow_loris(args.code, args.connections)}), flush=True)


if __name__ == "__main__":
    main()

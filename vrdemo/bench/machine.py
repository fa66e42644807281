"""A one-line description of the machine a benchmark ran on."""

from __future__ import annotations

import datetime as dt
import os
import platform


def machine_line() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    mem = ""
    try:
        with open("/proc/meminfo") as f:
            kb = int(f.readline().split()[1])
            mem = f", {kb / 2**20:.0f} GiB"
    except (OSError, ValueError, IndexError):
        pass
    import mujoco

    return f"{cpu}, {os.cpu_count()} cores{mem}, Python {platform.python_version()}, MuJoCo {mujoco.__version__}, {dt.date.today().isoformat()}"

"""Progress display for long work: a rich bar with rate and ETA."""

from __future__ import annotations

import contextlib
from typing import Callable, Iterator

from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)


@contextlib.contextmanager
def progress_bar(description: str, total: int | None, unit: str = "it") -> Iterator[Callable[[int], None]]:
    """Yields advance(n); shows done/total, rate and ETA."""
    columns = [
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[rate]}"),
        TimeElapsedColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
    ]
    with Progress(*columns, transient=False) as progress:
        task = progress.add_task(description, total=total, rate="")

        def advance(n: int = 1) -> None:
            progress.advance(task, n)
            speed = progress.tasks[task].speed
            if speed:
                progress.update(task, rate=rate_text(speed, unit))

        yield advance


def rate_text(per_second: float, unit: str) -> str:
    """'1,793 steps/s'; below one per second, '2.9 s/seed' (a slow rate would read as 0/s)."""
    if per_second >= 1:
        return f"{per_second:,.0f} {unit}/s"
    return f"{1 / per_second:,.1f} s/{unit.removesuffix('s')}"


@contextlib.contextmanager
def rate_bar(description: str, unit: str = "it") -> Iterator[Callable[[int], None]]:
    """A bar without a known total (rate and elapsed time only)."""
    with progress_bar(description, None, unit) as advance:
        yield advance


@contextlib.contextmanager
def status_bar(description: str, total: int, unit: str = "it") -> Iterator[Callable[[int, str], None]]:
    """Yields update(completed, info): for work whose progress is read, not counted (trials on Ray); rate and ETA."""
    columns = [
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[rate]}"),
        TextColumn("{task.fields[info]}"),
        TimeElapsedColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
    ]
    with Progress(*columns, transient=False) as progress:
        task = progress.add_task(description, total=total, rate="", info="")

        def update(completed: int, info: str) -> None:
            progress.update(task, completed=completed, info=info)
            speed = progress.tasks[task].speed
            if speed:
                progress.update(task, rate=rate_text(speed, unit))

        yield update

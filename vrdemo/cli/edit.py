"""`vrdemo edit`: new dataset versions from existing ones (filter, merge, split, trim, convert); the inputs never change."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from vrdemo.cli.common import command, console, dataset_errors, fail

app = typer.Typer(
    help="New dataset versions from existing ones (the inputs are never changed).", no_args_is_help=True
)


def _run_edit(operation, *args) -> None:
    try:
        path, reused = operation(*args)
    except dataset_errors() as exc:
        fail(str(exc))
    console.print(f"{'found existing' if reused else 'wrote'} {path}")


@command(app, "filter")
def edit_filter(
    dataset: Path = typer.Argument(..., help="The dataset version to filter."),
    success: bool = typer.Option(False, "--success", help="Keep only episodes whose replay succeeded."),
    task: Optional[list[str]] = typer.Option(
        None, "--task", help="Keep these tasks (LeRobot task string, or top/side)."
    ),
    object_: Optional[list[str]] = typer.Option(
        None, "--object", help="Keep these objects (cube, cylinder, sphere, ...)."
    ),
    episode: Optional[list[int]] = typer.Option(None, "--episode", help="Keep these episode indices."),
    drop: Optional[list[int]] = typer.Option(
        None, "--drop", help="Drop these episode indices (what `vrdemo quality` prints)."
    ),
    flags: Optional[Path] = typer.Option(
        None,
        "--flags",
        help="Drop the episodes flagged in this file (vrdemo viz serve writes DATASET.flags.json beside the version).",
    ),
    out: Optional[Path] = typer.Option(None, help="Write under this folder instead of the stage's store."),
) -> None:
    """Keep some episodes (lerobot's delete_episodes) in a new version."""
    from vrdemo.dataset.edit import filter_dataset

    _run_edit(filter_dataset, dataset, success, task, object_, episode, out, drop, flags)


@command(app, "merge")
def edit_merge(
    datasets: list[Path] = typer.Argument(..., help="Two or more dataset versions of one stage and schema."),
    out: Optional[Path] = typer.Option(None, help="Write under this folder instead of the stage's store."),
) -> None:
    """Merge datasets (lerobot's merge_datasets) into a new version."""
    from vrdemo.dataset.edit import merge_datasets

    _run_edit(merge_datasets, datasets, out)


@command(app, "split")
def edit_split(
    dataset: Path = typer.Argument(..., help="The dataset version to split."),
    val: float = typer.Option(0.2, help="Fraction of episodes for validation."),
    seed: int = typer.Option(0, help="Seed of the shuffle."),
    out: Optional[Path] = typer.Option(None, help="Write under this folder instead of the stage's store."),
) -> None:
    """Split into train and val versions (seeded; lerobot's split_dataset)."""
    from vrdemo.dataset.edit import split_dataset

    try:
        results = split_dataset(dataset, val, seed, out)
    except dataset_errors() as exc:
        fail(str(exc))
    for name, (path, reused) in results.items():
        console.print(f"{name}: {'found existing' if reused else 'wrote'} {path}")


@command(app, "trim")
def edit_trim(
    dataset: Path = typer.Argument(
        ..., help="The dataset version to trim (not the hand stage: its episodes are n_grasp long)."
    ),
    idle_lead: bool = typer.Option(
        False, "--idle-lead", help="Cut the idle decisions before the first move."
    ),
    idle_tail: bool = typer.Option(
        False, "--idle-tail", help="Cut the idle decisions after the last move (lift: before the activation)."
    ),
    episodes: Optional[list[int]] = typer.Option(
        None, "--episodes", help="Trim only these episodes (default: all)."
    ),
    out: Optional[Path] = typer.Option(None, help="Write under this folder instead of the stage's store."),
) -> None:
    """Cut idle lead-in and tail decisions (an operator's hesitation) in a new version."""
    from vrdemo.dataset.edit import trim_dataset

    _run_edit(trim_dataset, dataset, idle_lead, idle_tail, episodes, out)


@command(app, "convert")
def edit_convert(
    dataset: Path = typer.Argument(..., help="A vrdemo dataset version of an older feature layout."),
    out: Optional[Path] = typer.Option(None, help="Write under this folder instead of the stage's store."),
) -> None:
    """Write an older-layout version again in the newest layout (LeRobot's observation.state /
    observation.environment_state, a continuous action, action.discrete) as a new version."""
    from vrdemo.dataset.edit import convert_dataset

    _run_edit(convert_dataset, dataset, out)

"""Data commands: ingest, calibrate, inspect, validate, quality, augment, versions, synth."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Literal, Optional

import typer
from rich.table import Table

from vrdemo.cli.common import (
    CAMERAS_HELP,
    SET_HELP,
    STAGES,
    ConfigError,
    Stage,
    camera_overrides,
    console,
    dataset_errors,
    fail,
    option_overrides,
    parse_sets,
)


def ingest_command(
    inputs: list[Path] = typer.Argument(..., help="Raw log files or folders of them (e.g. raw_logs/)."),
    stage: Optional[Stage] = typer.Option(None, help="Stage to ingest as (default: the logs' headers say)."),
    out: Optional[Path] = typer.Option(
        None, help="Write the new version under this folder instead of the dataset store."
    ),
    config: Optional[Path] = typer.Option(
        None, help="Ingest config YAML (retarget mapping, calibration, controller); see datasets/ingest.yaml."
    ),
    drop_failed: bool = typer.Option(
        False, "--drop-failed", help="Leave out episodes whose replay failed (default: keep and flag them)."
    ),
    cameras: Optional[list[str]] = typer.Option(None, "--cameras", help=CAMERAS_HELP),
    set_: Optional[list[str]] = typer.Option(None, "--set", help=SET_HELP),
) -> None:
    """Turn raw Quest logs into a new version of the stage's LeRobot dataset."""
    from vrdemo.config import load_config
    from vrdemo.ingest.pipeline import IngestConfig, ingest
    from vrdemo.progress import progress_bar
    from vrdemo.readers import LogError

    try:
        cfg = load_config(IngestConfig, config, parse_sets(set_) + camera_overrides(cameras))
        with progress_bar("reading logs", None, unit="logs") as advance:
            report = ingest(
                inputs, stage=stage, out=out, config=cfg, drop_failed=drop_failed, progress=advance
            )
    except (LogError, ConfigError) as exc:
        fail(str(exc))
    for warning in report.warnings:
        console.print(f"[yellow]warning:[/] {warning}", highlight=False)
    if report.reused:
        console.print(
            f"[bold]{report.version}[/] already holds these logs ingested with these parameters; nothing written."
        )
        return
    console.print(
        f"wrote [bold]{report.version}[/] ({report.stage} stage): {report.episodes} episodes, "
        f"{report.successes} replayed successfully; {report.frames_in:,} log frames in {report.seconds:.1f} s"
    )
    counts = ", ".join(f"{k} {v}" for k, v in report.counts.items() if v)
    if counts:
        console.print(f"tracking: {counts}")
    for path in report.failed:
        console.print(
            f"[yellow]replay failed:[/] {path}"
            + (" (dropped)" if path in report.dropped else " (kept, flagged)"),
            highlight=False,
        )


def calibrate_command(
    logs: list[Path] = typer.Argument(
        ...,
        help="One hand-tracking log per pose: flat, fist, spread, pinch, thumb_across (header calibration_pose, or the pose in the file name).",
    ),
    operator: str = typer.Option(
        ..., help="Whose hand: the calibration file's name, which ingest finds by it."
    ),
    out: Path = typer.Option(
        Path("calibrations"), help="Folder to write <operator>.yaml into (ingest's retarget.calibration_dir)."
    ),
) -> None:
    """Measure an operator's hand from recorded calibration poses; ingest applies it by name."""
    from vrdemo.ingest.calibration import calibrate, write_calibration
    from vrdemo.ingest.pipeline import collect, read_logs
    from vrdemo.readers import LogError

    try:
        calibration = calibrate(read_logs(collect(logs)), operator)
        path = write_calibration(out, calibration)
    except (LogError, ConfigError) as exc:
        fail(str(exc))
    console.print(f"wrote [bold]{path}[/] ({calibration['hand']} hand)")
    for name, (low, high) in calibration["ranges"].items():
        console.print(f"  {name:17s} {low:7.3f} .. {high:7.3f}")


def inspect_command(
    dataset: Path = typer.Argument(
        ..., help="A dataset version folder (e.g. datasets/hand/v1), any LeRobot v3.0 dataset."
    ),
    json_out: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """A one-screen summary: episodes, tasks, success, action shares, tracking loss, lineage."""
    from vrdemo.dataset.summary import render, summarize

    _dataset_report(dataset, summarize, lambda summary: render(summary, console), json_out)


def _dataset_report(dataset: Path, make, show, json_out: bool) -> None:
    """Open a dataset, compute `make(ds)`, and print it as JSON or with `show`."""
    from vrdemo.dataset.loading import open_dataset

    try:
        result = make(open_dataset(dataset))
    except dataset_errors() as exc:
        fail(str(exc))
    if json_out:
        print(json.dumps(result, indent=1))
    else:
        show(result)


def validate_command(
    dataset: Path = typer.Argument(..., help="A dataset version folder."),
    lerobot: bool = typer.Option(
        False,
        "--lerobot",
        help="Also check what lerobot-train's ACT and Diffusion Policy need (vrdemo's newest layout; docs/datasets.md).",
    ),
) -> None:
    """Check a dataset against LeRobot v3.0 and vrdemo's schema; one line per problem."""
    from vrdemo.dataset.validate import validate
    from vrdemo.store.versions import manifest_path

    try:
        problems = validate(dataset, lerobot=lerobot)
    except dataset_errors() as exc:
        fail(str(exc))
    if problems:
        for line in problems:
            console.print(f"{dataset}: {line}", highlight=False, soft_wrap=True)
        console.print(f"[bold red]{len(problems)} problem(s)[/]")
        raise typer.Exit(1)
    if manifest_path(dataset).is_file():  # validate needs it wherever vrdemo's files or features are
        console.print(f"{dataset}: valid")
    else:
        console.print(
            f"{dataset}: valid as a LeRobot v3.0 dataset (not a vrdemo version: no manifest vouches for its files)"
        )


def quality_command(
    dataset: Path = typer.Argument(..., help="A dataset version folder, any LeRobot v3.0 dataset."),
    json_out: bool = typer.Option(False, "--json", help="Print the scores, ranking and outliers as JSON."),
    top: Optional[int] = typer.Option(None, help="Show only the worst N episodes in the table."),
) -> None:
    """Score every episode (idle, flicker, tracking loss, replay, outliers), rank them, print the filter that drops the outliers."""
    from vrdemo.dataset.quality import assess, render

    _dataset_report(dataset, assess, lambda result: render(result, console, top), json_out)


def augment_command(
    dataset: Path = typer.Argument(..., help="A dataset version folder (e.g. datasets/lift/v1)."),
    per_demo: Optional[int] = typer.Option(
        None, "--per-demo", help="Accepted episodes wanted per source episode (default 32)."
    ),
    total: Optional[int] = typer.Option(
        None, "--total", help="Accepted episodes wanted in all, spread over the source episodes."
    ),
    seed: Optional[int] = typer.Option(None, help="Seed of the scene draws (default 0)."),
    out: Optional[Path] = typer.Option(
        None, help="Write the new version under this folder instead of the dataset store."
    ),
    config: Optional[Path] = typer.Option(None, help="Augment config YAML (every key: docs/datasets.md)."),
    skip_failed: bool = typer.Option(
        False, "--skip-failed", help="Leave out source episodes whose replay failed instead of refusing."
    ),
    cameras: Optional[list[str]] = typer.Option(
        None, "--cameras", help=CAMERAS_HELP + " Default: the source dataset's cameras."
    ),
    set_: Optional[list[str]] = typer.Option(None, "--set", help=SET_HELP),
) -> None:
    """Many physically checked demonstrations from a person's few: each re-anchored to new scenes, replayed, kept if it succeeds."""
    from vrdemo.augment import AugmentConfig, augment
    from vrdemo.config import apply_overrides, load_config
    from vrdemo.dataset.loading import DatasetError
    from vrdemo.progress import progress_bar

    if per_demo is not None and total is not None:
        fail("give --per-demo or --total, not both")
    try:
        cfg = load_config(AugmentConfig, config)
        changes: list[tuple[str, object, str]] = [
            ("skip_failed", skip_failed or cfg.skip_failed, "--skip-failed")
        ]
        changes += option_overrides(
            {"--seed": ("seed", seed), "--per-demo": ("per_demo", per_demo), "--total": ("total", total)}
        )
        if per_demo is not None:
            changes.append(("total", 0, f"--per-demo {per_demo}"))
        cfg = apply_overrides(cfg, changes + parse_sets(set_) + camera_overrides(cameras))
        with progress_bar("accepted", None, unit="episodes") as advance:
            report = augment(dataset, cfg, out=out, progress=advance)
    except (DatasetError, ConfigError) as exc:
        fail(str(exc))
    if report.reused:
        console.print(
            f"[bold]{report.version}[/] already holds this augmentation (same source, parameters and seed); nothing written."
        )
        return
    table = Table(title=f"augmentation of {dataset}")
    for column in ("episode", "task", "accepted", "attempts", "acceptance", "rejections"):
        table.add_column(
            column, justify="right" if column in ("episode", "accepted", "attempts", "acceptance") else "left"
        )
    for s in report.sources:
        reasons = s.unusable or ", ".join(f"{k} {v}" for k, v in s.reasons.most_common()) or "-"
        table.add_row(
            str(s.episode), s.task, f"{s.accepted}/{s.wanted}", str(s.attempts), f"{s.rate:.0%}", reasons
        )
    console.print(table)
    empty = [str(s.episode) for s in report.sources if s.accepted == 0]
    if empty:
        console.print(
            f"[yellow]warning:[/] no augmentation accepted for source episode(s) {', '.join(empty)}",
            highlight=False,
        )
    rate = report.generated / report.seconds * 60 if report.seconds else 0.0
    console.print(
        f"wrote [bold]{report.version}[/] ({report.stage} stage): {report.episodes} episodes, {report.generated} generated "
        f"from {len(report.sources)} sources ({report.replayed} replayed) in {report.seconds:.1f} s, {rate:,.0f} accepted/min"
    )


def versions_command(
    stage: Optional[Stage] = typer.Option(None, help="hand or lift (default: both)."),
) -> None:
    """Dataset and checkpoint versions with their parents, dates, sizes and summaries."""
    from vrdemo.store.lineage import stage_versions

    for s in [stage] if stage else STAGES:
        table = Table(title=f"{s} stage")
        for column in ("kind", "version", "created", "size", "parents", "summary"):
            table.add_column(column)
        for v in stage_versions(s):
            try:
                shown = v.path.relative_to(Path.cwd())
            except ValueError:
                shown = v.path
            table.add_row(
                v.kind,
                str(shown),
                v.created[:16].replace("T", " "),
                f"{v.size_bytes / 1e6:.1f} MB",
                "; ".join(v.parents) or "-",
                v.summary,
            )
        if not table.rows:
            console.print(f"{s} stage: no versions yet")
        else:
            console.print(table)


def synth_command(
    stage: Literal["hand", "lift", "all"] = typer.Option(
        "all", help="hand, lift or all."
    ),  # the stages synth writes logs for
    out: Path = typer.Option(
        Path("datasets/samples"),
        help="Folder that gets hand/ (or hand-scripted/ with --operator scripted) and lift/ sub-folders of raw logs.",
    ),
    seed: int = typer.Option(0, help="Seed of the scenes and of the operator's noise."),
    hand_per_object: int = typer.Option(5, help="Hand-stage logs per object type."),
    lift_per_task: int = typer.Option(15, help="Lift-stage logs per task."),
    operator: str = typer.Option(
        "human",
        help="Hand stage: human (an anatomical hand with human timing: datasets/samples/hand/, docs/ingest.md) or scripted (poses made by inverting mapping 1: datasets/samples/hand-scripted/, which the earlier hand figures in docs/results.md were measured on).",
    ),
) -> None:
    """Write the sample raw logs (what a Quest would have logged): hand-tracking logs of the human-like or scripted operator, the lift's controller logs."""
    from vrdemo.progress import progress_bar
    from vrdemo.synth.hand import synth_hand_logs, synth_human_hand_logs
    from vrdemo.synth.lift import synth_lift_logs

    if operator not in ("scripted", "human"):
        fail(f"--operator must be scripted or human, got {operator!r}")
    if stage in ("hand", "all"):
        with progress_bar("hand-stage logs", 3 * hand_per_object, unit="logs") as advance:
            if operator == "human":
                paths, held = synth_human_hand_logs(
                    out / "hand", per_object=hand_per_object, seed=seed, progress=advance
                )
                made, kept = sum(v[0] for v in held.values()), sum(v[1] for v in held.values())
                console.print(
                    f"human-like operator: {kept} of {made} recordings held their object in ingest's replay"
                )
            else:
                paths = synth_hand_logs(
                    out / "hand-scripted", per_object=hand_per_object, seed=seed, progress=advance
                )
        console.print(f"wrote {len(paths)} hand-stage logs to {paths[0].parent if paths else out}")
    if stage in ("lift", "all"):
        with progress_bar("lift-stage logs", 2 * lift_per_task, unit="logs") as advance:
            paths = synth_lift_logs(out / "lift", per_task=lift_per_task, seed=seed, progress=advance)
        console.print(f"wrote {len(paths)} lift-stage logs to {out / 'lift'}")

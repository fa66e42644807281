"""The `vrdemo` command line: parse, call the library, print."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from typer.core import TyperGroup
from rich.table import Table

import vrdemo
from vrdemo.config import ConfigError

app = typer.Typer(
    name="vrdemo",
    help="VR demonstrations to robot skills: BarrettHand grasping and WAM grasp-and-lift in MuJoCo.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
bench_app = typer.Typer(help="Benchmarks; record their results in docs/benchmarks.md.", no_args_is_help=True)
app.add_typer(bench_app, name="bench")
experiment_app = typer.Typer(help="The paper's experiments, end to end.", no_args_is_help=True)
app.add_typer(experiment_app, name="experiment")
edit_app = typer.Typer(help="New dataset versions from existing ones (the inputs are never changed).", no_args_is_help=True)
app.add_typer(edit_app, name="edit")


class _VizGroup(TyperGroup):
    """`vrdemo viz DATASET` is still the report (`viz report`); `vrdemo viz serve DATASET` is the web app."""

    def parse_args(self, ctx, args):
        if args and args[0] not in self.commands and args[0] not in ("--help", "-h"):
            args = ["report", *args]
        return super().parse_args(ctx, args)


viz_app = typer.Typer(cls=_VizGroup, help="Look at a dataset: an HTML report (default) or a local web app over all episodes (serve).",
                      no_args_is_help=True)
app.add_typer(viz_app, name="viz")
console = Console()


def _fail(message: str) -> None:
    from rich.markup import escape

    console.print(f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)  # paths stay whole; [brackets] are text
    raise typer.Exit(2)


def _version(value: bool) -> None:
    if value:
        print(f"vrdemo {vrdemo.__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version and exit."),
) -> None:
    """vrdemo: turn Meta Quest demonstrations into robot-hand skills."""


@bench_app.command("env")
def bench_env(
    stage: str = typer.Option("hand", help="Stage whose env to measure: hand or lift."),
    envs: int = typer.Option(128, help="Number of batched envs."),
    threads: Optional[int] = typer.Option(None, help="Threads for batched stepping (default: all cores)."),
    seconds: float = typer.Option(4.0, help="Seconds per measurement."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Also write the result as JSON here."),
) -> None:
    """Decision steps per second: 1 env, N batched envs, and raw MuJoCo on the same model."""
    from vrdemo.bench.env_bench import bench_hand_env
    from vrdemo.bench.lift_bench import bench_lift_env
    from vrdemo.bench.machine import machine_line
    from vrdemo.progress import rate_bar

    benches = {"hand": bench_hand_env, "lift": bench_lift_env}
    if stage not in benches:
        _fail(f"bench env: unknown stage {stage!r} (available: hand, lift)")
    target = {"hand": 0.70, "lift": 0.60}[stage]
    with rate_bar("stepping", unit="decisions") as advance:
        result = benches[stage](num_envs=envs, threads=threads, seconds=seconds, progress=advance)
    table = Table(title=f"vrdemo bench env --stage {stage}")
    table.add_column("measure")
    table.add_column("decisions/s", justify="right")
    table.add_row("raw MuJoCo, 1 thread (mj_step loop / steps per decision)", f"{result.raw_decisions_per_s:,.0f}")
    table.add_row("env, 1 slot, 1 thread", f"{result.single_env_decisions_per_s:,.0f}")
    table.add_row(f"env, {result.batched_envs} batched, {result.threads} threads", f"{result.batched_decisions_per_s:,.0f}")
    if result.sync_vector_envs:
        table.add_row(f"gymnasium SyncVectorEnv of {result.sync_vector_envs} single envs (the alternative)", f"{result.sync_vector_decisions_per_s:,.0f}")
    table.add_row(f"raw x {result.threads} threads (the target's baseline)", f"{result.raw_decisions_per_s * result.threads:,.0f}")
    console.print(table)
    console.print(f"physics steps per decision (force test included): {result.substeps:.2f}")
    ik = None
    if stage == "lift":
        from vrdemo.bench.lift_bench import ik_bench

        ik = ik_bench(num_envs=envs)
        console.print(
            f"IK (CCD J1-J4 + closed-form wrist, {ik['sweeps']} sweeps): {ik['ms_per_call']:.2f} ms per call for {ik['arms_per_call']} arms; "
            f"over {ik['decisions']:,} expert decisions the solved palm is {ik['error_median_mm']:.2f} mm (median), "
            f"{ik['error_p99_mm']:.1f} mm (99th pct) from the target, {ik['within_2mm']:.1%} within 2 mm; "
            f"palm normal off by <= {ik['normal_error_p99_deg']:.1f} deg (99th pct)"
        )
    console.print(f"ratio batched / (raw x threads): [bold]{result.ratio:.2f}[/]  (target >= {target:.2f})")
    console.print(f"machine: {machine_line()}")
    if json_out:
        payload = dict(result.__dict__, ratio=result.ratio, machine=machine_line(), ik=ik)
        json_out.write_text(json.dumps(payload, indent=2))


@app.command("ingest")
def ingest_command(
    inputs: list[Path] = typer.Argument(..., help="Raw log files or folders of them (e.g. raw_logs/)."),
    stage: Optional[str] = typer.Option(None, help="Stage to ingest as (default: the logs' headers say)."),
    out: Optional[Path] = typer.Option(None, help="Write the new version under this folder instead of the dataset store."),
    config: Optional[Path] = typer.Option(None, help="Ingest config YAML (retarget mapping, calibration, controller); see datasets/ingest.yaml."),
    drop_failed: bool = typer.Option(False, "--drop-failed", help="Leave out episodes whose replay failed (default: keep and flag them)."),
) -> None:
    """Turn raw Quest logs into a new version of the stage's LeRobot dataset."""
    from vrdemo.config import load_yaml
    from vrdemo.ingest.pipeline import IngestConfig, ingest
    from vrdemo.progress import progress_bar

    if stage is not None and stage not in ("hand", "lift"):
        _fail(f"--stage must be hand or lift, got {stage!r}")
    from vrdemo.readers import LogError

    try:
        cfg = load_yaml(IngestConfig, config) if config else IngestConfig()
        with progress_bar("reading logs", None, unit="logs") as advance:
            report = ingest(inputs, stage=stage, out=out, config=cfg, drop_failed=drop_failed, progress=advance)
    except (LogError, ConfigError) as exc:
        _fail(str(exc))
    for warning in report.warnings:
        console.print(f"[yellow]warning:[/] {warning}", highlight=False)
    if report.reused:
        console.print(f"[bold]{report.version}[/] already holds these logs ingested with these parameters; nothing written.")
        return
    console.print(
        f"wrote [bold]{report.version}[/] ({report.stage} stage): {report.episodes} episodes, "
        f"{report.successes} replayed successfully; {report.frames_in:,} log frames in {report.seconds:.1f} s"
    )
    counts = ", ".join(f"{k} {v}" for k, v in report.counts.items() if v)
    if counts:
        console.print(f"tracking: {counts}")
    for path in report.failed:
        console.print(f"[yellow]replay failed:[/] {path}" + (" (dropped)" if path in report.dropped else " (kept, flagged)"), highlight=False)


@app.command("calibrate")
def calibrate_command(
    logs: list[Path] = typer.Argument(..., help="One hand-tracking log per pose: flat, fist, spread, pinch, thumb_across (header calibration_pose, or the pose in the file name)."),
    operator: str = typer.Option(..., help="Whose hand: the calibration file's name, which ingest finds by it."),
    out: Path = typer.Option(Path("calibrations"), help="Folder to write <operator>.yaml into (ingest's retarget.calibration_dir)."),
) -> None:
    """Measure an operator's hand from recorded calibration poses; ingest applies it by name."""
    from vrdemo.ingest.calibration import calibrate, write_calibration
    from vrdemo.ingest.pipeline import collect, read_logs
    from vrdemo.readers import LogError

    try:
        calibration = calibrate(read_logs(collect(logs)), operator)
        path = write_calibration(out, calibration)
    except (LogError, ConfigError) as exc:
        _fail(str(exc))
    console.print(f"wrote [bold]{path}[/] ({calibration['hand']} hand)")
    for name, (low, high) in calibration["ranges"].items():
        console.print(f"  {name:17s} {low:7.3f} .. {high:7.3f}")


def _dataset_errors():
    from vrdemo.dataset.loading import DatasetError

    return (DatasetError, ConfigError)


@app.command("inspect")
def inspect_command(
    dataset: Path = typer.Argument(..., help="A dataset version folder (e.g. datasets/hand/v1), any LeRobot v3.0 dataset."),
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
    except _dataset_errors() as exc:
        _fail(str(exc))
    if json_out:
        print(json.dumps(result, indent=1))
    else:
        show(result)


@app.command("validate")
def validate_command(dataset: Path = typer.Argument(..., help="A dataset version folder.")) -> None:
    """Check a dataset against LeRobot v3.0 and vrdemo's schema; one line per problem."""
    from vrdemo.dataset.validate import validate

    try:
        problems = validate(dataset)
    except _dataset_errors() as exc:
        _fail(str(exc))
    if problems:
        for line in problems:
            console.print(f"{dataset}: {line}", highlight=False, soft_wrap=True)
        console.print(f"[bold red]{len(problems)} problem(s)[/]")
        raise typer.Exit(1)
    console.print(f"{dataset}: valid")


@viz_app.command("report")
def viz_command(
    dataset: Path = typer.Argument(..., help="A dataset version folder."),
    episode: Optional[list[int]] = typer.Option(None, "--episode", help="Episode(s) to show (default: the first 12)."),
    out: Path = typer.Option(Path("."), help="Folder for the HTML report."),
    video: bool = typer.Option(False, "--video", help="Also replay each shown episode in MuJoCo and embed an MP4."),
) -> None:
    """Write a self-contained HTML report: overview and per-episode plots (and videos)."""
    from vrdemo.dataset.report import write_report
    from vrdemo.progress import progress_bar

    try:
        with progress_bar("episodes", len(episode) if episode else None, unit="episodes") as advance:
            path = write_report(dataset, out, episodes=episode or None, video=video, progress=advance)
    except _dataset_errors() as exc:
        _fail(str(exc))
    console.print(f"wrote {path}")


@app.command("quality")
def quality_command(
    dataset: Path = typer.Argument(..., help="A dataset version folder, any LeRobot v3.0 dataset."),
    json_out: bool = typer.Option(False, "--json", help="Print the scores, ranking and outliers as JSON."),
    top: Optional[int] = typer.Option(None, help="Show only the worst N episodes in the table."),
) -> None:
    """Score every episode (idle, flicker, tracking loss, replay, outliers), rank them, print the filter that drops the outliers."""
    from vrdemo.dataset.quality import assess, render

    _dataset_report(dataset, assess, lambda result: render(result, console, top), json_out)


@viz_app.command("serve")
def viz_serve_command(
    dataset: Path = typer.Argument(..., help="A dataset version folder."),
    port: int = typer.Option(8766, help="Port on localhost (0: any free one)."),
) -> None:
    """A local web app over every episode: sortable quality scores, plots, 3D replay, flags, a filtered version in one click."""
    import asyncio
    import signal

    from vrdemo.dataset.serve import BUNDLE, VizServer, start_server

    try:
        server = VizServer(dataset)
    except _dataset_errors() as exc:
        _fail(str(exc))
    if not BUNDLE.is_file():
        _fail(f"the web app is not built ({BUNDLE} is missing): run `make web` (needs Node.js 20 and npm)")

    async def serve() -> None:
        try:
            runner, bound = await start_server(server, "127.0.0.1", port)
        except OSError as exc:
            _fail(f"cannot listen on 127.0.0.1:{port}: {exc.strerror or exc} (another program has the port? give --port)")
        console.print(f"[bold]vrdemo viz serve[/]: {server.ds.root}, {server.ds.num_episodes} episodes; flags go to {server.flags_file}", soft_wrap=True)
        console.print(f"  open [bold]{server.url(bound)}[/]  (this computer only; the token in the URL is the session's key)", soft_wrap=True)
        console.print("  Ctrl-C stops", soft_wrap=True)
        stop = asyncio.Event()
        for signum in (signal.SIGINT, signal.SIGTERM):
            asyncio.get_running_loop().add_signal_handler(signum, stop.set)
        try:
            await stop.wait()
        finally:
            await runner.cleanup()

    asyncio.run(serve())


def _run_edit(operation, *args) -> None:
    try:
        path, reused = operation(*args)
    except _dataset_errors() as exc:
        _fail(str(exc))
    console.print(f"{'found existing' if reused else 'wrote'} {path}")


@edit_app.command("filter")
def edit_filter(
    dataset: Path = typer.Argument(..., help="The dataset version to filter."),
    success: bool = typer.Option(False, "--success", help="Keep only episodes whose replay succeeded."),
    task: Optional[list[str]] = typer.Option(None, "--task", help="Keep these tasks (LeRobot task string, or top/side)."),
    object_: Optional[list[str]] = typer.Option(None, "--object", help="Keep these objects (cube, cylinder, sphere, ...)."),
    episode: Optional[list[int]] = typer.Option(None, "--episode", help="Keep these episode indices."),
    drop: Optional[list[int]] = typer.Option(None, "--drop", help="Drop these episode indices (what `vrdemo quality` prints)."),
    flags: Optional[Path] = typer.Option(None, "--flags", help="Drop the episodes flagged in this file (vrdemo viz serve writes DATASET.flags.json beside the version)."),
    out: Optional[Path] = typer.Option(None, help="Write under this folder instead of the stage's store."),
) -> None:
    """Keep some episodes (lerobot's delete_episodes) in a new version."""
    from vrdemo.dataset.edit import filter_dataset

    _run_edit(filter_dataset, dataset, success, task, object_, episode, out, drop, flags)


@edit_app.command("merge")
def edit_merge(
    datasets: list[Path] = typer.Argument(..., help="Two or more dataset versions of one stage and schema."),
    out: Optional[Path] = typer.Option(None, help="Write under this folder instead of the stage's store."),
) -> None:
    """Merge datasets (lerobot's merge_datasets) into a new version."""
    from vrdemo.dataset.edit import merge_datasets

    _run_edit(merge_datasets, datasets, out)


@edit_app.command("split")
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
    except _dataset_errors() as exc:
        _fail(str(exc))
    for name, (path, reused) in results.items():
        console.print(f"{name}: {'found existing' if reused else 'wrote'} {path}")


@edit_app.command("trim")
def edit_trim(
    dataset: Path = typer.Argument(..., help="The dataset version to trim (not the hand stage: its episodes are n_grasp long)."),
    idle_lead: bool = typer.Option(False, "--idle-lead", help="Cut the idle decisions before the first move."),
    idle_tail: bool = typer.Option(False, "--idle-tail", help="Cut the idle decisions after the last move (lift: before the activation)."),
    episodes: Optional[list[int]] = typer.Option(None, "--episodes", help="Trim only these episodes (default: all)."),
    out: Optional[Path] = typer.Option(None, help="Write under this folder instead of the stage's store."),
) -> None:
    """Cut idle lead-in and tail decisions (an operator's hesitation) in a new version."""
    from vrdemo.dataset.edit import trim_dataset

    _run_edit(trim_dataset, dataset, idle_lead, idle_tail, episodes, out)


@app.command("augment")
def augment_command(
    dataset: Path = typer.Argument(..., help="A dataset version folder (e.g. datasets/lift/v1)."),
    per_demo: Optional[int] = typer.Option(None, "--per-demo", help="Accepted episodes wanted per source episode (default 32)."),
    total: Optional[int] = typer.Option(None, "--total", help="Accepted episodes wanted in all, spread over the source episodes."),
    seed: Optional[int] = typer.Option(None, help="Seed of the scene draws (default 0)."),
    out: Optional[Path] = typer.Option(None, help="Write the new version under this folder instead of the dataset store."),
    config: Optional[Path] = typer.Option(None, help="Augment config YAML (every key: docs/datasets.md)."),
    skip_failed: bool = typer.Option(False, "--skip-failed", help="Leave out source episodes whose replay failed instead of refusing."),
) -> None:
    """Many physically checked demonstrations from a person's few: each re-anchored to new scenes, replayed, kept if it succeeds."""
    from vrdemo.augment import AugmentConfig, augment
    from vrdemo.config import load_yaml, replace
    from vrdemo.dataset.loading import DatasetError
    from vrdemo.progress import progress_bar

    if per_demo is not None and total is not None:
        _fail("give --per-demo or --total, not both")
    try:
        cfg = load_yaml(AugmentConfig, config) if config else AugmentConfig()
        changes = {"skip_failed": skip_failed or cfg.skip_failed}
        if seed is not None:
            changes["seed"] = seed
        if per_demo is not None:
            changes.update(per_demo=per_demo, total=0)
        if total is not None:
            changes["total"] = total
        cfg = replace(cfg, **changes)
        cfg.validate()
        with progress_bar("accepted", None, unit="episodes") as advance:
            report = augment(dataset, cfg, out=out, progress=advance)
    except (DatasetError, ConfigError) as exc:
        _fail(str(exc))
    if report.reused:
        console.print(f"[bold]{report.version}[/] already holds this augmentation (same source, parameters and seed); nothing written.")
        return
    table = Table(title=f"augmentation of {dataset}")
    for column in ("episode", "task", "accepted", "attempts", "acceptance", "rejections"):
        table.add_column(column, justify="right" if column in ("episode", "accepted", "attempts", "acceptance") else "left")
    for s in report.sources:
        reasons = s.unusable or ", ".join(f"{k} {v}" for k, v in s.reasons.most_common()) or "-"
        table.add_row(str(s.episode), s.task, f"{s.accepted}/{s.wanted}", str(s.attempts), f"{s.rate:.0%}", reasons)
    console.print(table)
    empty = [str(s.episode) for s in report.sources if s.accepted == 0]
    if empty:
        console.print(f"[yellow]warning:[/] no augmentation accepted for source episode(s) {', '.join(empty)}", highlight=False)
    rate = report.generated / report.seconds * 60 if report.seconds else 0.0
    console.print(f"wrote [bold]{report.version}[/] ({report.stage} stage): {report.episodes} episodes, {report.generated} generated "
                  f"from {len(report.sources)} sources ({report.replayed} replayed) in {report.seconds:.1f} s, {rate:,.0f} accepted/min")


@app.command("versions")
def versions_command(stage: Optional[str] = typer.Option(None, help="hand or lift (default: both).")) -> None:
    """Dataset and checkpoint versions with their parents, dates, sizes and summaries."""
    from vrdemo.store.lineage import stage_versions

    stages = [stage] if stage else ["hand", "lift"]
    if any(s not in ("hand", "lift") for s in stages):
        _fail(f"--stage must be hand or lift, got {stage!r}")
    for s in stages:
        table = Table(title=f"{s} stage")
        for column in ("kind", "version", "created", "size", "parents", "summary"):
            table.add_column(column)
        for v in stage_versions(s):
            try:
                shown = v.path.relative_to(Path.cwd())
            except ValueError:
                shown = v.path
            table.add_row(v.kind, str(shown), v.created[:16].replace("T", " "), f"{v.size_bytes / 1e6:.1f} MB", "; ".join(v.parents) or "-", v.summary)
        if not table.rows:
            console.print(f"{s} stage: no versions yet")
        else:
            console.print(table)


def _train_config(stage: str, config: Optional[Path], steps, envs, seed, algorithm, bc_strength):
    from vrdemo.config import load_yaml, replace
    from vrdemo.paths import PROJECT_ROOT
    from vrdemo.policies.config import TrainConfig

    path = config or PROJECT_ROOT / "policies" / f"{stage}.yaml"
    cfg = load_yaml(TrainConfig, path) if path.is_file() else TrainConfig(stage=stage)
    if cfg.stage != stage:
        raise ConfigError(f"{path}: a config for the {cfg.stage} stage, not {stage}")
    changes = {k: v for k, v in (("max_steps", steps), ("num_envs", envs), ("seed", seed), ("algorithm", algorithm)) if v is not None}
    cfg = replace(cfg, **changes)
    if bc_strength is not None:
        cfg.bc.strength = bc_strength
    return cfg


def _run_training(cfg, dataset, skill, resume, run_name) -> None:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from vrdemo.policies.run import train_stage

    columns = [TextColumn("[bold]training"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[info]}"),
               TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn()]
    try:
        with Progress(*columns) as bar:
            task = bar.add_task("train", total=cfg.max_steps, info="")

            def progress(n: int, row: dict) -> None:
                bar.advance(task, n)
                speed = bar.tasks[task].speed or 0
                gail = f"  gail reward {row['reward/gail']:.4f}" if "reward/gail" in row else ""
                bar.update(task, info=f"{speed:,.0f} steps/s  mean reward (= success) {row['env/success_recent']:.2f}{gail}  "
                                      f"episodes {int(row['env/episodes']):,}")

            report = train_stage(cfg, dataset=dataset, skill=skill, resume=resume, progress=progress, run_name=run_name)
    except (ConfigError,) + _dataset_errors() as exc:
        _fail(str(exc))
    if report.reused:
        console.print(f"[bold]{report.version}[/] was trained with this config, data, skill and code already: {report.eval_success:.1%} success; nothing trained")
        return
    if report.pretrain:
        p = report.pretrain
        console.print(f"BC pretraining: action accuracy {p.get('pretrain/train_accuracy', 0):.1%} on {p.get('pretrain/episodes')} demo episodes, "
                      f"{p.get('pretrain/val_accuracy', float('nan')):.1%} on {p.get('pretrain/val_episodes')} held out")
    groups = ", ".join(f"{k} {v:.1%}" for k, v in report.eval_by_group.items())
    console.print(f"evaluation: {report.eval_success:.1%} success ({groups}) after {report.steps:,} steps in {report.wall_s / 60:.1f} min")
    console.print(f"wrote [bold]{report.version}[/] (run log and checkpoint: {report.run_dir}; tensorboard --logdir {report.run_dir / 'tensorboard'})")


@app.command("train")
def train_command(
    stage: str = typer.Option("hand", help="Stage to train (hand; the lift stage is `vrdemo finetune`)."),
    dataset: Optional[Path] = typer.Option(None, help="Demonstrations (default: the stage's newest dataset version)."),
    config: Optional[Path] = typer.Option(None, help="Training config YAML (default: policies/<stage>.yaml)."),
    steps: Optional[int] = typer.Option(None, help="Environment steps (overrides max_steps)."),
    envs: Optional[int] = typer.Option(None, help="Batched environments (overrides num_envs)."),
    seed: Optional[int] = typer.Option(None, help="Seed (overrides the config's)."),
    algorithm: Optional[str] = typer.Option(None, help="ppo, ppo+bc, ppo+gail or ppo+gail+bc."),
    bc_strength: Optional[float] = typer.Option(None, help="BC strength during PPO (the paper's ablation: 0.1, 0.2, 0.3)."),
    resume: Optional[str] = typer.Option(None, help="Continue a killed run: its folder under runs/, or 'last'."),
    run: Optional[str] = typer.Option(None, help="Name of the run folder (default: algorithm, seed and time)."),
) -> None:
    """BC pretraining, then PPO + GAIL + annealed BC; writes policies/<stage>/vN/ with <stage>.pt."""
    if stage not in ("hand", "lift"):
        _fail(f"--stage must be hand or lift, got {stage!r}")
    try:
        cfg = _train_config(stage, config, steps, envs, seed, algorithm, bc_strength)
    except ConfigError as exc:
        _fail(str(exc))
    _run_training(cfg, dataset, None, resume, run)


@app.command("finetune")
def finetune_command(
    skill: Path = typer.Option(..., help="The hand skill: policies/hand/vN/hand.pt."),
    stage: str = typer.Option("lift", help="Stage to train (lift)."),
    dataset: Optional[Path] = typer.Option(None, help="Demonstrations (default: the stage's newest dataset version)."),
    config: Optional[Path] = typer.Option(None, help="Training config YAML (default: policies/lift.yaml)."),
    steps: Optional[int] = typer.Option(None, help="Environment steps (overrides max_steps)."),
    envs: Optional[int] = typer.Option(None, help="Batched environments (overrides num_envs)."),
    seed: Optional[int] = typer.Option(None, help="Seed (overrides the config's)."),
    algorithm: Optional[str] = typer.Option(None, help="ppo, ppo+bc, ppo+gail or ppo+gail+bc."),
    bc_strength: Optional[float] = typer.Option(None, help="BC strength during PPO."),
    resume: Optional[str] = typer.Option(None, help="Continue a killed run: its folder under runs/, or 'last'."),
    run: Optional[str] = typer.Option(None, help="Name of the run folder."),
) -> None:
    """Train the lift stage with a frozen hand skill in the env's skill slot."""
    if stage != "lift":
        _fail("finetune trains the lift stage on a hand skill; use --stage lift")
    try:
        from vrdemo.policies.checkpoint import load_policy

        load_policy(skill, stage="hand")  # a wrong or foreign file fails here, before anything starts
        cfg = _train_config(stage, config, steps, envs, seed, algorithm, bc_strength)
    except ConfigError as exc:
        _fail(str(exc))
    _run_training(cfg, dataset, skill, resume, run)


@app.command("eval")
def eval_command(
    policy: Path = typer.Option(..., help="A policy version folder (policies/hand/vN) or its .pt file."),
    stage: str = typer.Option("hand", help="hand or lift."),
    episodes: int = typer.Option(200, help="Episodes per seed (the paper: 200)."),
    seeds: Optional[list[int]] = typer.Option(None, "--seeds", help="Seeds of the tests (default: the paper's 1241 824 3567)."),
    objects: Optional[list[str]] = typer.Option(None, "--objects", help="Hand stage: object kinds (cube, cylinder, sphere), object .xml files, or 'novel' (bottle, donut, hammer)."),
    friction: Optional[float] = typer.Option(None, help="Object friction (the paper's novel-object test: 0.6)."),
    skill: Optional[Path] = typer.Option(None, help="Lift stage: the hand skill (default: the one the policy was trained with)."),
    video: int = typer.Option(0, "--video", help="Also render this many scenes to MP4: failed ones first, then the first test's first scenes; each file names its outcome."),
    out: Optional[Path] = typer.Option(None, help="Folder for eval.md, eval.json and videos (default: outputs/eval/<stage>-<version>)."),
) -> None:
    """The paper's test: success mean +- std over seeds, per object or task; failed scenes kept for replay."""
    from vrdemo.evaluation.protocol import PAPER_SEEDS, novel_object_paths, run_eval, write_report_files
    from vrdemo.progress import progress_bar

    if stage not in ("hand", "lift"):
        _fail(f"--stage must be hand or lift, got {stage!r}")
    kinds = None
    if objects:
        kinds = []
        for item in objects:
            for part in item.split(","):
                kinds += novel_object_paths() if part == "novel" else [part]
    seeds = seeds or list(PAPER_SEEDS)
    try:
        with progress_bar("seeds", len(seeds), unit="tests") as advance:
            report = run_eval(stage, policy, episodes, seeds, kinds, friction, skill, progress=advance)
    except ConfigError as exc:
        _fail(str(exc))
    name = policy.name if policy.is_dir() else policy.parent.name
    folder = out or Path("outputs") / "eval" / f"{stage}-{name}"
    md, js = write_report_files(report, folder)
    table = Table(title=f"{stage} stage, {episodes} episodes x seeds {' '.join(map(str, seeds))}")
    for column in ["all", *report.groups, *report.extra]:
        table.add_column(column, justify="right")
    table.add_row(*[f"{100 * m:.1f}% ± {100 * s:.1f}" for m, s in [report.overall, *report.groups.values(), *report.extra.values()]])
    console.print(table)
    console.print(f"{len(report.failures)} failed episodes, their scenes in {js} (replay: reset(options={{'scene': ...}}))")
    if video:
        from vrdemo.evaluation.videos import render_episodes
        from vrdemo.policies.checkpoint import load_policy

        net, meta = load_policy(report.policy, stage=stage)
        failed = [f["scene"] for f in report.failures][: (video + 1) // 2]
        chosen = failed + _first_scenes(report)[: video - len(failed)]
        lift_skill = None
        if stage == "lift":
            from vrdemo.policies.skill import PolicySkill

            lift_skill = PolicySkill(skill or meta["skill"], 1, seed=0)
        wanted = [False] * len(failed) + [True] * (len(chosen) - len(failed))
        videos = render_episodes(net, stage, chosen, folder / "videos", skill=lift_skill, wanted=wanted)
        console.print(f"videos: {', '.join(str(v.path) for v in videos)}")
        for v in videos:
            if v.success != v.wanted:
                console.print(f"  {v.path.name}: no {'success' if v.wanted else 'failure'} in {v.attempts} rollouts of this scene "
                              "(actions are sampled); it shows the last")
    console.print(f"wrote {md} and {js}")


def _first_scenes(report) -> list[dict]:
    """The first scenes the first seed's test drew (most of them successes; each video names its outcome)."""
    from vrdemo.policies.stage_env import StageEnv

    env = StageEnv(report.stage, 8, report.seeds[0])
    try:
        return [s.to_dict() for s in env.sim.scenes]
    finally:
        env.close()


ADDRESS_HELP = "Ray cluster to run the trials on: auto, HOST:PORT or ray://HOST:PORT (default: an embedded local Ray started here)."
STORE_HELP = "Store root the trials write to (default: $VRDEMO_HOME or the project folder); on a cluster, a shared filesystem mounted at the same path on every node."
THREADS_HELP = "CPUs per trial, the MuJoCo threads it uses; trials run side by side on the rest."
RETRIES_HELP = "Times a trial whose worker or node died is started again (from its last checkpoint)."


def _experiment_store(store: Optional[Path]) -> None:
    """--store: every part of the experiment (dataset lookup, trials, records) uses that root."""
    import os

    if store is None:
        return
    import re

    if re.match(r"[A-Za-z][A-Za-z0-9+.-]+:/", str(store)):  # s3://... (a Path has made it s3:/...)
        _fail(f"--store {store}: a directory is needed (a shared filesystem on a cluster: NFS, EFS, a mounted bucket); URIs are not read directly")
    os.environ["VRDEMO_HOME"] = str(store.resolve())


def _experiment_display():
    """on_status for the runner: a bar over the trials' training steps with pending/running/done/failed, steps/s and ETA."""
    import contextlib

    from vrdemo.progress import status_bar

    stack = contextlib.ExitStack()
    bar = {}

    def on_status(status) -> None:
        if "update" not in bar:
            bar["update"] = stack.enter_context(status_bar("trials", status.total_steps, unit="steps"))
        bar["update"](status.steps, status.summary())

    return stack, on_status


def _experiment_report(markdown: Path, record: Path, written: str) -> None:
    console.print(markdown.read_text())
    trials = json.loads(record.read_text())["trials"]
    skipped = sum(t["skipped"] for t in trials)
    failed = [t for t in trials if t["state"] == "failed"]
    console.print(f"{len(trials)} trials: {len(trials) - skipped - len(failed)} run now, {skipped} finished earlier (skipped), {len(failed)} failed")
    console.print(f"wrote {written}")
    if failed:
        raise typer.Exit(1)


@experiment_app.command("table1")
def experiment_table1(
    steps: Optional[int] = typer.Option(None, help="Training steps per combination (default: policies/hand.yaml's max_steps)."),
    episodes: int = typer.Option(200, help="Evaluation episodes per seed."),
    dataset: Optional[Path] = typer.Option(None, help="Demonstrations (default: the newest hand dataset)."),
    out: Path = typer.Option(Path("outputs/table1"), help="Folder for table1.md, table1.json and table1_curves.png."),
    only: Optional[list[str]] = typer.Option(None, "--only", help="Run only these rows (their names as in the table)."),
    train_seeds: int = typer.Option(1, "--train-seeds", min=1, help="Training seeds per combination (the config's seed, +1, ...): mean ± std over them, each seed's figure beside."),
    address: Optional[str] = typer.Option(None, help=ADDRESS_HELP),
    store: Optional[Path] = typer.Option(None, help=STORE_HELP),
    threads_per_trial: int = typer.Option(1, min=1, help=THREADS_HELP),
    max_retries: int = typer.Option(3, min=0, help=RETRIES_HELP),
) -> None:
    """Train and evaluate the paper's Table I combinations on Ray; the paper's numbers beside ours."""
    from vrdemo.evaluation.experiment_ray import RayRunner
    from vrdemo.evaluation.table1 import run_table1
    from vrdemo.policies.run import latest_dataset

    _experiment_store(store)
    stack, on_status = _experiment_display()
    try:
        base = _train_config("hand", None, steps, None, None, None, None)
        data = dataset or latest_dataset("hand")
        with stack:
            run_table1(base, data, out, episodes, on_status=on_status, only=only, train_seeds=train_seeds,
                       runner=RayRunner(address, threads_per_trial, max_retries))
    except (ConfigError,) + _dataset_errors() as exc:
        _fail(str(exc))
    _experiment_report(out / "table1.md", out / "table1.json", f"{out / 'table1.md'}, {out / 'table1.json'} and {out / 'table1_curves.png'}")


@experiment_app.command("sweep")
def experiment_sweep(
    grid: Path = typer.Argument(..., help="Grid file (YAML): stage, base config, grid of config keys to value lists, train_seeds; see docs/experiments.md."),
    out: Optional[Path] = typer.Option(None, help="Folder for sweep.md, sweep.json and sweep_curves.png (default: outputs/sweeps/<grid file name>)."),
    address: Optional[str] = typer.Option(None, help=ADDRESS_HELP),
    store: Optional[Path] = typer.Option(None, help=STORE_HELP),
    threads_per_trial: int = typer.Option(1, min=1, help=THREADS_HELP),
    max_retries: int = typer.Option(3, min=0, help=RETRIES_HELP),
) -> None:
    """Train and test every grid point x training seed on Ray: any training config keys, either stage."""
    from vrdemo.evaluation.experiment_ray import RayRunner
    from vrdemo.evaluation.experiment_sweep import run_sweep

    _experiment_store(store)
    folder = out or Path("outputs") / "sweeps" / grid.stem
    stack, on_status = _experiment_display()
    try:
        with stack:
            run_sweep(grid, folder, RayRunner(address, threads_per_trial, max_retries), on_status=on_status)
    except (ConfigError,) + _dataset_errors() as exc:
        _fail(str(exc))
    _experiment_report(folder / "sweep.md", folder / "sweep.json", f"{folder / 'sweep.md'}, {folder / 'sweep.json'} and {folder / 'sweep_curves.png'}")


@app.command("synth")
def synth_command(
    stage: str = typer.Option("all", help="hand, lift or all."),
    out: Path = typer.Option(Path("datasets/samples"), help="Folder that gets hand/ and lift/ sub-folders of raw logs."),
    seed: int = typer.Option(0, help="Seed of the scenes and of the operator's noise."),
    hand_per_object: int = typer.Option(5, help="Hand-stage logs per object type."),
    lift_per_task: int = typer.Option(15, help="Lift-stage logs per task."),
    operator: str = typer.Option("scripted", help="Hand stage: scripted (poses made by inverting mapping 1, the shipped samples') or human (an anatomical hand with human timing, docs/ingest.md)."),
) -> None:
    """Write sample raw logs with the scripted operator (what a Quest would have logged)."""
    from vrdemo.progress import progress_bar
    from vrdemo.synth.hand import synth_hand_logs, synth_human_hand_logs
    from vrdemo.synth.lift import synth_lift_logs

    if stage not in ("hand", "lift", "all"):
        _fail(f"--stage must be hand, lift or all, got {stage!r}")
    if operator not in ("scripted", "human"):
        _fail(f"--operator must be scripted or human, got {operator!r}")
    if stage in ("hand", "all"):
        with progress_bar("hand-stage logs", 3 * hand_per_object, unit="logs") as advance:
            if operator == "human":
                paths, held = synth_human_hand_logs(out / "hand", per_object=hand_per_object, seed=seed, progress=advance)
                made, kept = sum(v[0] for v in held.values()), sum(v[1] for v in held.values())
                console.print(f"human-like operator: {kept} of {made} recordings held their object in ingest's replay")
            else:
                paths = synth_hand_logs(out / "hand", per_object=hand_per_object, seed=seed, progress=advance)
        console.print(f"wrote {len(paths)} hand-stage logs to {out / 'hand'}")
    if stage in ("lift", "all"):
        with progress_bar("lift-stage logs", 2 * lift_per_task, unit="logs") as advance:
            paths = synth_lift_logs(out / "lift", per_task=lift_per_task, seed=seed, progress=advance)
        console.print(f"wrote {len(paths)} lift-stage logs to {out / 'lift'}")


@bench_app.command("ingest")
def bench_ingest_command(
    stage: str = typer.Option("hand", help="Stage whose shipped samples to ingest: hand or lift."),
    repeats: int = typer.Option(3, help="Timed runs (after one warm-up); the fastest is reported."),
    log_seconds: float = typer.Option(12.0, help="Length of the realistic hand logs (the paper's demonstrations took ~12 s)."),
    session_frames: int = typer.Option(100_000, help="Frames of the long session log whose reading is timed (100,000: 23 min at 72 Hz)."),
) -> None:
    """Raw-log frames read and ingested per second and the real-time factor: samples, realistic-length logs, a long session log."""
    from vrdemo.bench.ingest_bench import bench_ingest, bench_realistic, bench_session_read
    from vrdemo.bench.machine import machine_line
    from vrdemo.progress import progress_bar

    if stage not in ("hand", "lift"):
        _fail(f"bench ingest: unknown stage {stage!r} (hand or lift)")
    with progress_bar("ingest runs", 2 * (repeats + 1) + repeats, unit="runs") as advance:
        runs = [(f"{stage} samples", bench_ingest(stage, repeats, progress=advance)),
                (f"hand, {log_seconds:g} s logs", bench_realistic(log_seconds, repeats, progress=advance))]
        session = bench_session_read(session_frames, repeats, progress=advance)
    for label, result in runs:
        steps = ", ".join(f"{k} {v:.2f} s" for k, v in result["timings"].items())
        console.print(
            f"{label}: {result['logs']} logs, {result['frames']:,} frames ({result['recorded_seconds']:.1f} s recorded) "
            f"in {result['seconds']:.2f} s: [bold]{result['frames_per_second']:,.0f} frames/s, {result['real_time_factor']:.0f}x real time[/] "
            f"({steps}; {result['cpu_seconds']:.2f} CPU-s)", soft_wrap=True)
    console.print(
        f"session log read: {session['frames']:,} frames ({session['megabytes']:.0f} MB, {session['recorded_seconds'] / 60:.1f} min recorded) "
        f"in {session['seconds']:.2f} s: [bold]{session['frames_per_second']:,.0f} frames/s, {session['real_time_factor']:.0f}x real time[/] "
        f"({session['frames_per_cpu_second']:,.0f} frames per CPU-second); "
        f"{session['episodes_split']} of {session['episodes_marked']} marked episodes split out", soft_wrap=True)
    console.print("targets: reading >= 30,000 frames/s; whole ingest of realistic-length hand logs >= 100x real time")
    console.print(f"machine: {machine_line()}")


@bench_app.command("augment")
def bench_augment_command(
    stage: str = typer.Option("lift", help="Stage whose shipped samples seed the augmentation: hand or lift."),
    total: int = typer.Option(600, help="Accepted episodes to generate."),
) -> None:
    """Accepted augmented demonstrations per minute (draw, physics replay, LeRobot write)."""
    from vrdemo.bench.augment_bench import bench_augment
    from vrdemo.bench.machine import machine_line
    from vrdemo.progress import progress_bar

    if stage not in ("hand", "lift"):
        _fail(f"bench augment: unknown stage {stage!r} (hand or lift)")
    with progress_bar("accepted", total, unit="episodes") as advance:
        r = bench_augment(stage, total, progress=advance)
    steps = ", ".join(f"{k} {v:.1f} s" for k, v in r["timings"].items())
    console.print(
        f"{stage}: {r['accepted']} accepted from {r['sources']} sources ({r['attempts']} drawn, {r['replayed']} replayed, "
        f"acceptance {r['acceptance']:.0%}) in {r['seconds']:.1f} s: [bold]{r['accepted_per_minute']:,.0f} accepted/min[/] "
        f"(target >= 300 for the lift stage)"
    )
    console.print(f"steps: {steps}")
    console.print(f"machine: {machine_line()}")


@bench_app.command("record")
def bench_record_command(
    stage: str = typer.Option("hand", help="Stage to record: hand or lift."),
    episodes: int = typer.Option(3, help="Sample logs fed through the server at their own pace."),
) -> None:
    """Input-to-render latency of `vrdemo record` on localhost (round trip and the server's share)."""
    from vrdemo.bench.machine import machine_line
    from vrdemo.bench.record_bench import bench_record
    from vrdemo.progress import progress_bar

    if stage not in ("hand", "lift"):
        _fail(f"bench record: unknown stage {stage!r} (hand or lift)")
    with progress_bar("episodes", episodes, unit="episodes") as advance:
        result = bench_record(stage, episodes, progress=advance)
    for key, label in (("server_ms", "server (frame in -> state out)"), ("round_trip_ms", "round trip (frame sent -> state received)")):
        p = result[key]
        console.print(f"{label}: p50 {p['p50']:.1f} ms, p95 {p['p95']:.1f} ms, p99 {p['p99']:.1f} ms, max {p['max']:.1f} ms", soft_wrap=True)
    console.print(f"{result['episodes']} episodes, {result['frames']:,} frames at 72 Hz, {result['successes']} successes, "
                  f"{result['dropped_backlog']} frames dropped from the backlog (target: server p95 < 30 ms)", soft_wrap=True)
    console.print(f"machine: {machine_line()}")


@bench_app.command("train")
def bench_train_command(
    envs: int = typer.Option(64, help="Batched environments of vrdemo's loop."),
    updates: int = typer.Option(3, help="Timed PPO updates of 16,000 steps (after one warm-up)."),
    sb3: bool = typer.Option(True, help="Also time SB3 RecurrentPPO (needs pip install -e '.[bench]')."),
    dataset: Optional[Path] = typer.Option(None, help="Demonstrations for GAIL and BC (default: the newest hand dataset)."),
) -> None:
    """Steps/s of the training loop, of the env alone, and of SB3 RecurrentPPO, in one run."""
    from vrdemo.bench.env_bench import env_rate
    from vrdemo.bench.machine import machine_line
    from vrdemo.bench.train_bench import sb3_recurrent_rate, vrdemo_loop_rate
    from vrdemo.envs.hand_config import HandEnvConfig
    from vrdemo.policies.run import latest_dataset
    from vrdemo.progress import progress_bar

    try:
        demos = dataset or latest_dataset("hand")
    except ConfigError as exc:
        _fail(str(exc))
    with progress_bar("updates", updates, unit="updates") as advance:
        loop = vrdemo_loop_rate(envs, updates, demos, progress=advance)
    import os

    env_only = env_rate(HandEnvConfig(), envs, os.cpu_count() or 1, seconds=4.0)
    console.print(f"vrdemo loop ({envs} envs, ppo+gail+bc, LSTM): [bold]{loop['steps_per_s']:,.0f} steps/s[/] "
                  f"({loop['steps']:,} steps in {loop['seconds']:.1f} s: rollout {loop['rollout_s']:.1f} s, update {loop['update_s']:.1f} s)")
    console.print(f"env alone ({envs} batched): {env_only:,.0f} decisions/s; loop / env = [bold]{loop['steps_per_s'] / env_only:.2f}[/] (target >= 0.50)")
    if sb3:
        with console.status("SB3 RecurrentPPO (2 subprocess envs, one update of 16,000 steps)"):
            ref = sb3_recurrent_rate()
        if "error" in ref:
            console.print(f"[yellow]SB3 skipped:[/] {ref['error']}")
        else:
            console.print(f"SB3 RecurrentPPO: {ref['steps_per_s']:,.0f} steps/s ({ref['steps']:,} steps in {ref['seconds']:.1f} s); "
                          f"vrdemo / SB3 = [bold]{loop['steps_per_s'] / ref['steps_per_s']:.1f}x[/] (target >= 10x)")
    console.print(f"machine: {machine_line()}")


@bench_app.command("experiment")
def bench_experiment_command(
    trials: int = typer.Option(4, min=1, help="Small hand-stage trials (training seeds 0, 1, ...)."),
    steps: int = typer.Option(16384, min=2048, help="Training steps per trial."),
    envs: int = typer.Option(16, min=1, help="Batched environments per trial."),
    dataset: Optional[Path] = typer.Option(None, help="Demonstrations (default: the newest hand dataset)."),
) -> None:
    """Wall time of trials on an embedded Ray (a core each, side by side) against the same trials one after another (all cores each)."""
    from vrdemo.bench.experiment_bench import bench_experiment
    from vrdemo.bench.machine import machine_line
    from vrdemo.policies.run import latest_dataset
    from vrdemo.progress import progress_bar

    try:
        data = dataset or latest_dataset("hand")
        with progress_bar("trials (by hand, in one process, on Ray)", 3 * trials, unit="trials") as advance:
            result = bench_experiment(data, trials, steps, envs, progress=advance)
    except (ConfigError,) + _dataset_errors() as exc:
        _fail(str(exc))
    console.print(f"{trials} trials x {steps:,} steps, {envs} envs, one after another with {result['cores']} threads each: "
                  f"`vrdemo train` + `vrdemo eval` {result['hand_s']:.1f} s ({result['hand_cores']:.2f} cores used), "
                  f"in one process {result['serial_s']:.1f} s ({result['serial_cores']:.2f} cores)", soft_wrap=True)
    console.print(f"embedded Ray, 1 thread each, {result['peak_running']} at once: {result['ray_s']:.1f} s "
                  f"(the trials used {result['ray_cores']:.2f} cores)")
    console.print(f"Ray / by hand = [bold]{result['ratio']:.3f}[/] (target <= 1.05); Ray / one process = {result['ratio_in_process']:.3f}; "
                  f"same figures: {result['same_figures']}" + (f"; failed: {result['failed']}" if result["failed"] else ""))
    console.print(f"machine: {machine_line()}")


@app.command("record")
def record_command(
    stage: str = typer.Option("hand", help="hand (hand tracking drives the BarrettHand) or lift (a controller drives the arm)."),
    port: int = typer.Option(8765, help="Port of the page and its WebSocket."),
    out: Path = typer.Option(Path("raw_logs"), help="Folder for the raw logs, one per episode."),
    operator: str = typer.Option("operator", help="Operator name written into the logs."),
    hand: str = typer.Option("right", help="The driving hand / controller: left or right."),
    seed: int = typer.Option(0, help="Seed of the scene draws (episode i: seed + i)."),
    scenes: Optional[Path] = typer.Option(None, help="Scenes to record in order: a JSON/YAML list, or a folder of raw logs."),
    lan: bool = typer.Option(False, "--lan", help="Serve on the local network with HTTPS (self-signed certificate) instead of localhost only."),
    host: Optional[str] = typer.Option(None, help="Bind address (default 127.0.0.1; 0.0.0.0 with --lan)."),
    token: Optional[str] = typer.Option(None, help="Session token the page needs (at least 16 URL-safe characters); default: a random one, in the printed URLs."),
    no_token: bool = typer.Option(False, "--no-token", help="No token: the origin check alone. Localhost only; refused with --lan."),
    allow_origin: Optional[list[str]] = typer.Option(None, "--allow-origin", help="Also let a page from this origin (http(s)://host[:port]) connect, with the token; repeatable."),
    calibration: Optional[Path] = typer.Option(None, help="YAML of this operator's hand feature ranges {feature: [low, high]}, written into every log header."),
    config: Optional[Path] = typer.Option(None, help="Ingest config YAML (retarget mapping, calibration, controller) the live robot follows; ingest the logs with the same one."),
    calibrate: bool = typer.Option(False, "--calibrate", help="Hand stage: walk through the calibration poses (flat, fist, spread, pinch, thumb_across) instead, and write calibrations/<operator>.yaml."),
    session_log: bool = typer.Option(False, "--session-log", help="Write the session's kept episodes into one raw log (episode_start/episode_end markers) instead of one log per episode."),
) -> None:
    """Record demonstrations live from a Quest Browser (WebXR): serve the page, drive the env, write raw logs."""
    import asyncio
    import logging
    import signal

    from vrdemo.config import load_yaml
    from vrdemo.ingest.pipeline import IngestConfig
    from vrdemo.readers import LogError
    from vrdemo.record.config import RecordConfig
    from vrdemo.record.server import WEB_ROOT, RecordServer, start_server
    from vrdemo.record.session import RecordSession

    try:
        ranges = {}
        if calibration is not None:
            import yaml

            if not calibration.is_file():
                raise ConfigError(f"{calibration}: no such calibration file")
            ranges = yaml.safe_load(calibration.read_text()) or {}
            if not isinstance(ranges, dict):
                raise ConfigError(f"{calibration}: expected a mapping of feature: [low, high]")
            ranges = {str(k): tuple(float(x) for x in v) for k, v in ranges.items()}
        settings = RecordConfig(stage=stage, port=port, out=str(out), operator=operator, hand=hand, seed=seed, calibration=ranges,
                                scenes=str(scenes) if scenes else None, https=lan, host=host or ("0.0.0.0" if lan else "127.0.0.1"),
                                token="" if no_token else token, allow_origins=list(allow_origin or []), calibrate=calibrate,
                                session_log=session_log)
        ingest_config = load_yaml(IngestConfig, config) if config else IngestConfig()
        session = RecordSession(settings, ingest_config)
    except (ConfigError, LogError) as exc:
        _fail(str(exc))
    if not (WEB_ROOT / "dist" / "app.js").is_file():
        _fail(f"the web app is not built ({WEB_ROOT / 'dist'} is missing): run `make web` (needs Node.js 20 and npm)")
    context, address = None, "localhost"
    if settings.https:
        from vrdemo.record.tls import ensure_certificate, server_context
        from vrdemo.webguard import lan_address

        address = lan_address()
        folder = Path(settings.cert_dir) if settings.cert_dir else Path.home() / ".cache" / "vrdemo" / "record"
        try:
            context = server_context(*ensure_certificate(folder, address))
        except (RuntimeError, OSError) as exc:
            _fail(f"HTTPS certificate: {exc}")

    # refusals (a foreign page, a missing token) are warnings, shown with the origin they came from
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(name)s: %(message)s")

    async def serve() -> None:
        server = RecordServer(settings, session)
        try:
            runner, bound = await start_server(server, settings.host, settings.port, context)
        except OSError as exc:
            _fail(f"cannot listen on {settings.host}:{settings.port}: {exc.strerror or exc}")
        console.print(f"[bold]vrdemo record[/]: {stage} stage, operator {operator}, logs to [bold]{out}/[/]")
        if context is None:
            page = server.page_url("localhost", bound)
            console.print(f"  headset over USB:  [bold]adb reverse tcp:{bound} tcp:{bound}[/], then open [bold]{page}[/] in the Quest Browser", soft_wrap=True)
            console.print(f"  this computer:     {page}  (a second tab watches)", soft_wrap=True)
            console.print(f"  emulated headset:  {server.page_url('localhost', bound, emulate='quest3')}", soft_wrap=True)
        else:
            console.print(f"  headset on the LAN: open [bold]{server.page_url(address, bound)}[/] in the Quest Browser and accept the self-signed certificate", soft_wrap=True)
        if server.guard.token:
            console.print("  The token in these URLs is this session's key: only a page holding it can record.", soft_wrap=True)
        console.print("  Ctrl-C stops; then: " + f"[bold]vrdemo ingest {out}[/]", soft_wrap=True)
        stop = asyncio.Event()
        for signum in (signal.SIGINT, signal.SIGTERM):
            asyncio.get_running_loop().add_signal_handler(signum, stop.set)
        try:
            await stop.wait()
        finally:
            await runner.cleanup()

    asyncio.run(serve())
    where = ", ".join(str(p) for p in dict.fromkeys(session.saved)) if settings.session_log and session.saved else f"{out}/"
    console.print(f"saved {len(session.saved)} episodes to {where}" + (f", {len(session.discarded)} discarded (in {out}/discarded/)" if session.discarded else ""))


@app.command("render")
def render(
    out: Path = typer.Option(Path("."), help="Folder for the PNGs."),
    stage: str = typer.Option("hand", help="hand: the scripted grasp of each object type; lift: the scene, the grasp zones and the expert's grasps."),
    seed: int = typer.Option(0, help="Seed of the scenes."),
) -> None:
    """Render a stage's scene and its scripted expert to PNG pictures."""
    from vrdemo.envs.hand_pictures import grasp_picture
    from vrdemo.envs.lift_pictures import lift_picture, zone_schematic, zones_picture

    if stage not in ("hand", "lift"):
        _fail(f"render: unknown stage {stage!r} (hand or lift)")
    out.mkdir(parents=True, exist_ok=True)
    try:
        if stage == "hand":
            written = [grasp_picture(out / "hand_objects.png", seed=seed)]
        else:
            written = [zones_picture(out / "lift_zones.png", seed=seed), lift_picture(out / "lift_grasps.png", seed=seed),
                       zone_schematic(out / "lift_zone_schematic.png")]
    except ConfigError as exc:
        _fail(str(exc))
    console.print("wrote " + ", ".join(map(str, written)))


@app.command("demo")
def demo(
    out: Path = typer.Option(Path("outputs/demo"), help="Folder for the demo's outputs."),
    episodes: int = typer.Option(150, help="Hand-stage scripted-expert episodes to run."),
    lift_episodes: int = typer.Option(64, help="Lift-stage scripted-expert episodes to run."),
    hand_steps: int = typer.Option(131_072, help="Training steps of the hand policy (policies/hand.yaml otherwise)."),
    lift_steps: int = typer.Option(65_536, help="Training steps of the lift policy (the paper needed 40M; this only shows the loop)."),
    lift_augment: int = typer.Option(300, help="Augmented lift demonstrations made from the 30 samples before the lift is trained (0: train on the 30)."),
    eval_episodes: int = typer.Option(100, help="Evaluation episodes per seed (the paper: 200)."),
) -> None:
    """The whole pipeline on the shipped samples with a small budget; says where the outputs are."""
    from collections import Counter

    from vrdemo.envs.hand_config import HandEnvConfig
    from vrdemo.envs.hand_expert import run_expert
    from vrdemo.envs.hand_pictures import grasp_picture
    from vrdemo.envs.lift_config import LiftEnvConfig
    from vrdemo.envs.lift_expert import run_lift_expert
    from vrdemo.envs.lift_pictures import lift_picture, zones_picture
    from vrdemo.progress import progress_bar

    from vrdemo.ingest.pipeline import ingest
    from vrdemo.paths import samples_dir

    from vrdemo.dataset.loading import open_dataset
    from vrdemo.dataset.report import write_report
    from vrdemo.dataset.summary import render, summarize

    out.mkdir(parents=True, exist_ok=True)
    datasets = {}
    reports = []
    for stage in ("hand", "lift"):
        console.rule(f"{stage} stage: vrdemo ingest {samples_dir(stage)}")
        with progress_bar("reading logs", None, unit="logs") as advance:
            report = ingest([samples_dir(stage)], progress=advance)
        state = "already there, reused" if report.reused else f"{report.successes}/{report.episodes} episodes replayed successfully in {report.seconds:.1f} s"
        console.print(f"{report.version}: {state}")
        datasets[stage] = str(report.version)
        console.rule(f"vrdemo inspect {report.version}")
        render(summarize(open_dataset(report.version)), console)
        reports.append(write_report(report.version, out, episodes=[0, 1, 2]))
    if lift_augment:
        from vrdemo.augment import AugmentConfig, augment

        console.rule(f"lift stage: vrdemo augment {datasets['lift']} --total {lift_augment}")
        with progress_bar("accepted", lift_augment, unit="episodes") as advance:
            augmented = augment(datasets["lift"], AugmentConfig(total=lift_augment), progress=advance)
        state = "already there, reused" if augmented.reused else f"{augmented.generated} generated in {augmented.seconds:.1f} s"
        console.print(f"{augmented.version}: {state}")
        datasets["lift"] = str(augmented.version)
    console.rule("hand stage: scripted expert in vrdemo/ProximityGrasp-v0")
    with progress_bar("expert episodes", episodes, unit="episodes") as advance:
        outcomes = run_expert(HandEnvConfig(), episodes, seed=0, progress=advance)
    total, wins = Counter(o["kind"] for o in outcomes), Counter(o["kind"] for o in outcomes if o["success"])
    table = Table(title="scripted expert, force-test success")
    table.add_column("object")
    table.add_column("episodes", justify="right")
    table.add_column("success", justify="right")
    for kind in sorted(total):
        table.add_row(kind, str(total[kind]), f"{wins[kind] / total[kind]:.1%}")
    table.add_row("all", str(len(outcomes)), f"{sum(wins.values()) / len(outcomes):.1%}")
    console.print(table)
    (out / "expert.json").write_text(json.dumps(outcomes, indent=1))
    picture = grasp_picture(out / "hand_objects.png")

    console.rule("lift stage: scripted reach expert + scripted grasp skill in vrdemo/GraspAndLift-v0")
    with progress_bar("expert episodes", lift_episodes, unit="episodes") as advance:
        lift_outcomes = run_lift_expert(LiftEnvConfig(), lift_episodes, seed=0, num_envs=32, progress=advance)
    table = Table(title="scripted lift expert")
    for column in ("task", "episodes", "success", "correct activation", "p_grasp"):
        table.add_column(column, justify="left" if column == "task" else "right")
    for task in ("top", "side", "all"):
        rows = [o for o in lift_outcomes if task in (o["task"], "all")]
        if not rows:
            continue
        wins = sum(o["success"] for o in rows)
        correct = sum(o["correct"] for o in rows)
        table.add_row(task, str(len(rows)), f"{wins / len(rows):.1%}", f"{correct / len(rows):.1%}", f"{wins / correct:.1%}" if correct else "-")
    console.print(table)
    (out / "lift_expert.json").write_text(json.dumps(lift_outcomes, indent=1))
    lift_pictures = [zones_picture(out / "lift_zones.png"), lift_picture(out / "lift_grasps.png")]

    from vrdemo.evaluation.pipeline_report import write_pipeline_report
    from vrdemo.evaluation.protocol import PAPER_SEEDS, run_eval, write_report_files
    from vrdemo.policies.run import train_stage

    runs, evals = {}, {}
    for stage, steps in (("hand", hand_steps), ("lift", lift_steps)):
        console.rule(f"vrdemo {'train' if stage == 'hand' else 'finetune'} --stage {stage} --steps {steps:,}")
        from vrdemo.paths import PROJECT_ROOT

        # Many (augmented) demonstrations: the lift config made for them (20 pretraining epochs, not 200).
        many = PROJECT_ROOT / "policies" / "lift-many-demos.yaml" if stage == "lift" and lift_augment else None
        cfg = _train_config(stage, many, steps, None, None, None, None)
        cfg.eval_episodes = eval_episodes
        skill = runs["hand"].version / "hand.pt" if stage == "lift" else None
        with progress_bar(f"{stage} training", steps, unit="steps") as advance:
            report = train_stage(cfg, dataset=Path(datasets[stage]), skill=skill, progress=lambda n, row: advance(n),
                                 run_name=f"demo-{time.strftime('%Y%m%d-%H%M%S')}")
        runs[stage] = report
        state = "reused (trained before with this config and data)" if report.reused else f"{report.wall_s / 60:.1f} min"
        console.print(f"{report.version}: {report.eval_success:.1%} success at seed 1241 ({state})")
        console.rule(f"vrdemo eval --stage {stage} --policy {report.version} --episodes {eval_episodes}")
        with progress_bar("seeds", len(PAPER_SEEDS), unit="tests") as advance:
            evals[f"{stage} stage"] = run_eval(stage, report.version, eval_episodes, PAPER_SEEDS, progress=advance)
        write_report_files(evals[f"{stage} stage"], out / f"eval_{stage}")
        console.print(evals[f"{stage} stage"].markdown())
    index = write_pipeline_report(out, datasets, reports, runs, evals)
    console.print(
        f"outputs: [bold]{index}[/] (the whole run: training curves, evaluation tables); datasets {datasets['hand']} and "
        f"{datasets['lift']}; dataset reports {', '.join(map(str, reports))}; policies {runs['hand'].version} and "
        f"{runs['lift'].version}; {out}/eval_hand and {out}/eval_lift; {out}/expert.json and {out}/lift_expert.json; "
        f"{picture}, " + ", ".join(map(str, lift_pictures))
    )


def run() -> None:
    from vrdemo.readers.raw_log import LogError

    try:
        app()
    except (ConfigError, LogError) as exc:
        console.print(f"[bold red]error:[/] {exc}", highlight=False)
        sys.exit(2)


if __name__ == "__main__":
    run()

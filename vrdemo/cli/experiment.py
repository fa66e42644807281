"""`vrdemo experiment`: the paper's experiments end to end (Table I, sweeps), trials run on Ray."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

from vrdemo.cli.common import ConfigError, command, console, dataset_errors, fail, option_overrides
from vrdemo.envs import stages

app = typer.Typer(help="The paper's experiments, end to end.", no_args_is_help=True)


ADDRESS_HELP = "Ray cluster to run the trials on: auto, HOST:PORT or ray://HOST:PORT (default: an embedded local Ray started here)."
STORE_HELP = "Store root the trials write to (default: $VRDEMO_HOME or the project folder); on a cluster, a shared filesystem mounted at the same path on every node."
THREADS_HELP = "CPUs per trial, the MuJoCo threads it uses; trials run side by side on the rest."
RETRIES_HELP = "Times a trial whose worker or node died is started again (from its last checkpoint)."
RECORD_HELP = "Also write the rows as a run record, docs/results/NAME.json (merged into it if it exists)."


def _experiment_store(store: Optional[Path]) -> None:
    """--store: every part of the experiment (dataset lookup, trials, records) uses that root."""
    import os

    if store is None:
        return
    import re

    if re.match(r"[A-Za-z][A-Za-z0-9+.-]+:/", str(store)):  # s3://... (a Path has made it s3:/...)
        fail(
            f"--store {store}: a directory is needed (a shared filesystem on a cluster: NFS, EFS, a mounted bucket); URIs are not read directly"
        )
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


def _write_record(experiment_json: Path, record: Optional[Path]) -> None:
    """--record: the experiment's rows as a run record, with this command line and machine."""
    if record is None:
        return
    from vrdemo.evaluation.records import command_line, from_experiment, run_provenance, write_record

    data = json.loads(experiment_json.read_text())
    try:
        provenance = run_provenance([command_line()], f"run: {experiment_json}", data.get("code"))
        console.print(f"wrote {write_record(from_experiment(data, provenance), record)}")
    except ConfigError as exc:
        fail(str(exc))


def _experiment_report(markdown: Path, record: Path, written: str) -> None:
    console.print(markdown.read_text())
    trials = json.loads(record.read_text())["trials"]
    skipped = sum(t["skipped"] for t in trials)
    failed = [t for t in trials if t["state"] == "failed"]
    console.print(
        f"{len(trials)} trials: {len(trials) - skipped - len(failed)} run now, {skipped} finished earlier (skipped), {len(failed)} failed"
    )
    console.print(f"wrote {written}")
    if failed:
        raise typer.Exit(1)


@command(app, "table1")
def experiment_table1(
    steps: Optional[int] = typer.Option(
        None, help="Training steps per combination (default: policies/hand.yaml's max_steps)."
    ),
    episodes: int = typer.Option(200, help="Evaluation episodes per seed."),
    dataset: Optional[Path] = typer.Option(None, help="Demonstrations (default: the newest hand dataset)."),
    out: Path = typer.Option(
        Path("outputs/table1"), help="Folder for table1.md, table1.json and table1_curves.png."
    ),
    only: Optional[list[str]] = typer.Option(
        None, "--only", help="Run only these rows (their names as in the table)."
    ),
    train_seeds: int = typer.Option(
        1,
        "--train-seeds",
        min=1,
        help="Training seeds per combination (the config's seed, +1, ...): mean ± std over them, each seed's figure beside.",
    ),
    address: Optional[str] = typer.Option(None, help=ADDRESS_HELP),
    store: Optional[Path] = typer.Option(None, help=STORE_HELP),
    threads_per_trial: int = typer.Option(1, min=1, help=THREADS_HELP),
    max_retries: int = typer.Option(3, min=0, help=RETRIES_HELP),
    record: Optional[Path] = typer.Option(None, help=RECORD_HELP),
) -> None:
    """Train and evaluate the paper's Table I combinations on Ray; the paper's numbers beside ours."""
    from vrdemo.evaluation.experiment_ray import RayRunner
    from vrdemo.evaluation.table1 import run_table1
    from vrdemo.policies.config import load_train_config
    from vrdemo.policies.run import latest_dataset

    _experiment_store(store)
    stack, on_status = _experiment_display()
    try:
        base = load_train_config(stages.HAND.name, None, option_overrides({"--steps": ("max_steps", steps)}))
        data = dataset or latest_dataset(stages.HAND.name)
        with stack:
            run_table1(
                base,
                data,
                out,
                episodes,
                on_status=on_status,
                only=only,
                train_seeds=train_seeds,
                runner=RayRunner(address, threads_per_trial, max_retries),
            )
    except (ConfigError,) + dataset_errors() as exc:
        fail(str(exc))
    _write_record(out / "table1.json", record)
    _experiment_report(
        out / "table1.md",
        out / "table1.json",
        f"{out / 'table1.md'}, {out / 'table1.json'} and {out / 'table1_curves.png'}",
    )


@command(app, "sweep")
def experiment_sweep(
    grid: Path = typer.Argument(
        ...,
        help="Grid file (YAML): stage, base config, grid of config keys to value lists, train_seeds; see docs/experiments.md.",
    ),
    out: Optional[Path] = typer.Option(
        None,
        help="Folder for sweep.md, sweep.json and sweep_curves.png (default: outputs/sweeps/<grid file name>).",
    ),
    address: Optional[str] = typer.Option(None, help=ADDRESS_HELP),
    store: Optional[Path] = typer.Option(None, help=STORE_HELP),
    threads_per_trial: int = typer.Option(1, min=1, help=THREADS_HELP),
    max_retries: int = typer.Option(3, min=0, help=RETRIES_HELP),
    record: Optional[Path] = typer.Option(None, help=RECORD_HELP),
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
    except (ConfigError,) + dataset_errors() as exc:
        fail(str(exc))
    _write_record(folder / "sweep.json", record)
    _experiment_report(
        folder / "sweep.md",
        folder / "sweep.json",
        f"{folder / 'sweep.md'}, {folder / 'sweep.json'} and {folder / 'sweep_curves.png'}",
    )

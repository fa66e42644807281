"""The `vrdemo` command line, one module per command group, each thin: parse, call the library, print.

data (ingest, calibrate, inspect, validate, quality, augment, versions, synth), train (train, finetune),
evaluate (eval, render, demo), record, config, and the groups bench, experiment, edit, viz and report. The table
below is the order `vrdemo --help` lists the commands in. `vrdemo` (pyproject's script) is `run`;
`python -m vrdemo.cli` is the same.
"""

from vrdemo.cli import bench, config, data, edit, evaluate, experiment, record, report, train, viz
from vrdemo.cli.common import app, command, run

COMMANDS = (
    ("ingest", data.ingest_command),
    ("calibrate", data.calibrate_command),
    ("inspect", data.inspect_command),
    ("validate", data.validate_command),
    ("quality", data.quality_command),
    ("augment", data.augment_command),
    ("versions", data.versions_command),
    ("train", train.train_command),
    ("finetune", train.finetune_command),
    ("eval", evaluate.eval_command),
    ("synth", data.synth_command),
    ("record", record.record_command),
    ("render", evaluate.render),
    ("demo", evaluate.demo),
    ("config", config.config_command),
)
for name, function in COMMANDS:
    command(app, name)(function)
app.add_typer(bench.app, name="bench")
app.add_typer(experiment.app, name="experiment")
app.add_typer(edit.app, name="edit")
app.add_typer(viz.app, name="viz")
app.add_typer(report.app, name="report")

__all__ = ["app", "run"]

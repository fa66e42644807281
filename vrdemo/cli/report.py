"""`vrdemo report`: the generated docs pages (results, the command reference) and run records."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from vrdemo.cli.common import ConfigError, command, console, fail
from vrdemo.paths import PROJECT_ROOT

app = typer.Typer(
    help="Generated docs: results from run records, the command reference.", no_args_is_help=True
)

CHECK_HELP = "Write nothing; exit 1 if the page on disk differs from what would be written."


@command(app, "results")
def report_results(
    root: Path = typer.Option(
        PROJECT_ROOT, help="The project folder: records in docs/results/, pages written there."
    ),
    check: bool = typer.Option(False, "--check", help=CHECK_HELP),
) -> None:
    """Build docs/results.md and README.md's results table from the run records in docs/results/."""
    from vrdemo.evaluation.results_page import build_pages, write_pages

    try:
        if check:
            pages = build_pages(root)
            stale = [
                relative
                for relative, text in (("docs/results.md", pages.results), ("README.md", pages.readme))
                if (root / relative).read_text() != text
            ]
            if stale:
                console.print(
                    f"out of date with docs/results/*.json: {', '.join(stale)}; run `vrdemo report results`"
                )
                raise typer.Exit(1)
            console.print("docs/results.md and README.md's table are up to date")
            return
        written = write_pages(root)
    except ConfigError as exc:
        fail(str(exc))
    console.print("wrote " + ", ".join(map(str, written)))


@command(app, "record")
def report_record(
    run_json: list[Path] = typer.Argument(
        ...,
        help="A run's JSON: eval.json (vrdemo eval), table1.json or sweep.json (vrdemo experiment); "
        "with --train-seeds, the eval.json of each training seed.",
    ),
    out: Path = typer.Option(
        ..., help="The record to write, docs/results/NAME.json (merged into it if it exists)."
    ),
    name: Optional[str] = typer.Option(None, help="An eval's row name (default: the policy version's name)."),
    commands: Optional[list[str]] = typer.Option(
        None, "--command", help="The command line that made the run (repeatable, in order)."
    ),
    train_seeds: bool = typer.Option(
        False,
        "--train-seeds",
        help="The evals test one training recipe's seeds (each policy's seed read from the policy): "
        "one row, mean ± std over the seeds.",
    ),
    minutes: Optional[list[float]] = typer.Option(
        None, help="With --train-seeds: each seed's training wall time in minutes, in the evals' order."
    ),
) -> None:
    """Write a run record from a run's JSON file written earlier."""
    from vrdemo.evaluation.records import from_run_json, seed_evals_record, write_record

    try:
        if train_seeds:
            if not name:
                raise ConfigError("--train-seeds needs --name: the row's name")
            record = seed_evals_record(run_json, name, commands, minutes)
        elif len(run_json) > 1 or minutes:
            raise ConfigError(
                "several evals (or --minutes) make one row only with --train-seeds; record one run at a time otherwise"
            )
        else:
            record = from_run_json(run_json[0], name, commands)
        path = write_record(record, out)
    except ConfigError as exc:
        fail(str(exc))
    console.print(f"wrote {path}")


@command(app, "cli")
def report_cli(
    out: Path = typer.Option(PROJECT_ROOT / "docs" / "cli.md", help="The page to write."),
    check: bool = typer.Option(False, "--check", help=CHECK_HELP),
) -> None:
    """Write docs/cli.md, every command and option, from the command line itself."""
    text = cli_reference()
    if check:
        if not out.is_file() or out.read_text() != text:
            console.print(f"{out} is out of date with the command line; run `vrdemo report cli`")
            raise typer.Exit(1)
        console.print(f"{out} is up to date")
        return
    part = out.with_name(f".{out.name}.part")
    part.write_text(text)
    part.replace(out)
    console.print(f"wrote {out}")


# ------------------------------------------------------------------ the command reference
def _commands(group, path: list[str]):
    """(path, click command) for every command under a click group, in `--help`'s order."""
    ctx = typer.Context(group)
    for name in group.list_commands(ctx):
        sub = group.get_command(ctx, name)
        if sub is None or sub.hidden:
            continue
        if hasattr(sub, "list_commands"):
            yield from _commands(sub, [*path, name])
        else:
            yield [*path, name], sub


def _default(param) -> str:
    default = param.default
    if default is None or default is False or getattr(param, "is_flag", False) and not default:
        return ""
    if isinstance(default, Path):
        try:
            default = default.relative_to(PROJECT_ROOT)  # the project folder, wherever it is checked out
        except ValueError:
            pass
    if isinstance(default, (list, tuple)):
        return " ".join(map(str, default))
    return str(default)


def _value_kind(annotation) -> str:
    """A parameter's value as the help shows it: INT, PATH, hand|lift (Optional and list taken off)."""
    import typing

    args = [a for a in typing.get_args(annotation) if a is not type(None)]
    if typing.get_origin(annotation) is typing.Literal:
        return "\\|".join(map(str, typing.get_args(annotation)))
    if typing.get_origin(annotation) is not None and args:
        return _value_kind(args[0])
    return getattr(annotation, "__name__", str(annotation)).upper()


def _param_row(param) -> list[str]:
    if param.param_type_name == "argument":
        name = (param.name or "").upper()
    else:
        name = ", ".join([*param.opts, *param.secondary_opts])
    kind = "" if getattr(param, "is_flag", False) else _value_kind(param.type_descriptor.annotation)
    if getattr(param, "multiple", False):
        kind += " …"
    default = _default(param)
    meaning = _text(getattr(param, "help", None))
    if param.required:
        meaning = ("**required.** " + meaning).strip()
    return [f"`{name}`", kind, f"`{default}`" if default else "", meaning]


def cli_reference() -> str:
    """docs/cli.md: every `vrdemo` command, its one-line purpose, usage and options, from the click tree."""
    import typer.main

    from vrdemo.cli import app as root_app

    group = typer.main.get_command(root_app)
    entries = list(_commands(group, ["vrdemo"]))
    out = [
        "# Command reference",
        "",
        "<!-- generated by `vrdemo report cli` from the command line itself: edit the commands' help, not this page -->",
        "",
        "Every `vrdemo` command and its options, as `vrdemo COMMAND --help` gives them. A list option takes",
        "its values after one flag or with the flag repeated (`--seeds 1241 824 3567` or",
        "`--seeds 1241 --seeds 824 --seeds 3567`). The topic pages ([index](index.md)) say how the commands",
        "fit together.",
        "",
        "| command | what it does |",
        "|---|---|",
    ]
    for path, cmd in entries:
        title = " ".join(path)
        out.append(f"| [`{title}`](#{'-'.join(path)}) | {_first_line(cmd)} |")
    for path, cmd in entries:
        params = [p for p in cmd.params if p.name != "help" and not getattr(p, "hidden", False)]
        usage = [*path, "[OPTIONS]"] + [
            (p.name or "").upper() + ("..." if p.nargs == -1 else "")
            for p in params
            if p.param_type_name == "argument"
        ]
        out += ["", f"## {' '.join(path)}", "", _text(cmd.help), "", "```", " ".join(usage), "```"]
        if params:
            out += ["", "| option | value | default | meaning |", "|---|---|---|---|"]
            out += ["| " + " | ".join(_param_row(p)) + " |" for p in params]
    return "\n".join(out) + "\n"


def _text(help_text: str | None) -> str:
    """Help text as one markdown line: <placeholders> kept visible, | kept inside a table cell."""
    text = " ".join((help_text or "").split())
    return text.replace("<", "&lt;").replace(">", "&gt;").replace("|", "\\|")


def _first_line(cmd) -> str:
    return _text((cmd.help or "").strip().split("\n")[0])

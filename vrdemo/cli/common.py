"""What every command module shares: the root app, the console, errors, the stage choice, list options, --set."""

from __future__ import annotations

import errno
import sys
import typing
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from typer.core import TyperCommand

import vrdemo
from vrdemo.config import ConfigError
from vrdemo.envs import stages

app = typer.Typer(
    name="vrdemo",
    help="VR demonstrations to robot skills: BarrettHand grasping and WAM grasp-and-lift in MuJoCo.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
console = Console()

STAGES = stages.names()
# --stage takes one of the registered stages' names; typer shows them in the help (<hand|lift>) and refuses the rest
Stage = typing.Literal[STAGES]  # type: ignore[valid-type]

SET_HELP = "Override one config key, KEY=VALUE (e.g. ppo.learning_rate=3e-4, network.lstm=false); repeatable; every key: docs/config.md."


def fail(message: str) -> None:
    from rich.markup import escape

    console.print(
        f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True
    )  # paths stay whole; [brackets] are text
    raise typer.Exit(2)


def dataset_errors():
    from vrdemo.dataset.loading import DatasetError

    return (DatasetError, ConfigError)


def input_errors() -> tuple[type[Exception], ...]:
    """What bad input and a refusing disk raise anywhere below the commands: each is one line for the
    user (`error_message`) and exit status 2, never a traceback. A version being written when one
    comes is removed by the store (versions.build_version), so nothing is left half-written."""
    from vrdemo.dataset.loading import DatasetError
    from vrdemo.jsonsafe import JSONInputError
    from vrdemo.readers.hand_captures import CaptureError
    from vrdemo.readers.raw_log import LogError
    from vrdemo.store.lerobot_io import NonFiniteError

    return (ConfigError, LogError, DatasetError, JSONInputError, CaptureError, NonFiniteError, OSError)


# What a refusing disk means, in a user's words (the system's own words follow in brackets).
OS_REASONS = {
    errno.ENOSPC: "no space left on the device",
    errno.EDQUOT: "the disk quota is used up",
    errno.EACCES: "permission denied (not writable or not readable by you)",
    errno.EPERM: "operation not permitted",
    errno.EROFS: "on a read-only file system",
    errno.ENOTDIR: "a file stands where a folder is needed",
    errno.EEXIST: "exists already (a file where a folder is needed?)",
    errno.EISDIR: "a folder stands where a file is needed",
    errno.ENOENT: "no such file or folder",
}


def error_message(exc: Exception) -> str:
    """One line for an error of `input_errors()`."""
    if not isinstance(exc, OSError):
        return " ".join(str(exc).split())
    where = exc.filename if exc.filename is not None else "the disk"
    if exc.errno == errno.ENOTDIR and exc.filename is not None:
        # Name the file in the way, not the folder that could not be made beneath it.
        where = next((str(p) for p in Path(exc.filename).parents if p.exists() and not p.is_dir()), where)
    reason = OS_REASONS.get(exc.errno or 0)
    system = exc.strerror or type(exc).__name__
    said = f"{where}: {reason} ({system})" if reason else f"{where}: {system}"
    return _as_store_write(said, where)


def _as_store_write(said: str, where: str) -> str:
    """A failure inside a version being built names the store: the hidden folder is gone already."""
    from vrdemo.store.versions import BUILDING_PREFIX

    parts = Path(where).parts
    hidden = next((i for i, part in enumerate(parts) if part.startswith(BUILDING_PREFIX)), None)
    if hidden is None:
        return said
    store = Path(*parts[:hidden])
    return said.replace(where, str(store), 1) + "; the version being written there was removed"


def _version(value: bool) -> None:
    if value:
        print(f"vrdemo {vrdemo.__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """vrdemo: turn Meta Quest demonstrations into robot-hand skills."""


def spread_list_options(command, args: list[str]) -> list[str]:
    """`--seeds 1241 824 3567` as `--seeds 1241 --seeds 824 --seeds 3567`, for every repeatable option.

    A value that follows a list option's value belongs to it until the next option; numbers only
    for a list of numbers. Where that would leave a required positional argument without its
    value, the last value a list of words took goes back to the arguments (`edit filter --task top DATASET`);
    an argument between two lists of words is ambiguous: give the arguments first, or repeat the flag.
    """
    options = {}
    for param in command.params:
        if param.param_type_name == "option":
            options.update({name: param for name in [*param.opts, *param.secondary_opts]})
    required = sum(1 for p in command.params if p.param_type_name == "argument" and p.required)
    spread, moved, positional, i = [], [], 0, 0
    while i < len(args):
        token = args[i]
        if token == "--":
            positional += len(args) - i - 1
            spread += args[i:]
            break
        name, equals, _ = token.partition("=")
        option = options.get(token) or (options.get(name) if token.startswith("--") and equals else None)
        if option is None:
            positional += not token.startswith("-")
            spread.append(token)
            i += 1
            continue
        if equals:  # --seeds=1241 824
            spread.append(token)
            i += 1
            token = name
        elif option.is_flag or option.count or i + 1 == len(args):
            spread.append(token)
            i += 1
            continue
        else:
            spread += args[i : i + 2]
            i += 2
        if option.multiple:
            while i < len(args) and _is_list_value(option, args[i]):
                moved.append((_takes_numbers(option), len(spread)))
                spread += [token, args[i]]
                i += 1
    # values a list of words took from the arguments go back first, the last first (a list of numbers took only numbers)
    back = (
        sorted(moved, key=lambda m: (not m[0], m[1]))[len(moved) - max(0, required - positional) :]
        if required > positional
        else []
    )
    for _, at in sorted(back, reverse=True):
        del spread[at]  # the flag goes; its value stays where it was, a positional argument again
    return spread


def _takes_numbers(option) -> bool:
    return (typing.get_args(option.type_descriptor.annotation) or (str,))[0] in (int, float)


def _is_list_value(option, token: str) -> bool:
    if _takes_numbers(option):
        try:
            float(token)
            return True
        except ValueError:
            return False
    return not token.startswith("-") or token == "-"


class ListOptionsCommand(TyperCommand):
    """A command whose list options take their values either way: `--seeds 1 2 3` or `--seeds 1 --seeds 2 --seeds 3`;
    an error of `input_errors()` that the command leaves is its one-line message and exit 2."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except input_errors() as exc:
            fail(error_message(exc))

    def parse_args(self, ctx, args):
        try:
            return super().parse_args(ctx, spread_list_options(self, args))
        except typer.BadParameter as exc:
            choices = _choices(exc.param) if exc.param is not None else []
            if choices:  # --stage, --kind...: as the commands' own bad-input errors, on stdout, exit 2
                assert exc.param is not None  # the choices are its
                flag = exc.param.opts[0]
                fail(f"{flag} must be one of {', '.join(choices)}, got {_given(args, flag)!r}")
            raise


def _given(args: list[str], flag: str) -> str:
    """The value given to `flag` last (--flag VALUE or --flag=VALUE)."""
    value = ""
    for k, token in enumerate(args):
        if token == flag and k + 1 < len(args):
            value = args[k + 1]
        elif token.startswith(flag + "="):
            value = token.split("=", 1)[1]
    return value


def _choices(param) -> list[str]:
    """The values of a choice option (a Literal, maybe Optional); [] for any other."""
    annotation = param.type_descriptor.annotation
    if typing.get_origin(annotation) is not typing.Literal:
        annotation = next(
            (a for a in typing.get_args(annotation) if typing.get_origin(a) is typing.Literal), None
        )
    return [str(c) for c in typing.get_args(annotation)] if annotation is not None else []


def command(typer_app: typer.Typer, name: str, **kwargs):
    """typer_app.command(name) with list options that take several values after one flag."""
    return typer_app.command(name, cls=ListOptionsCommand, **kwargs)


def option_overrides(options: dict[str, tuple[str, object]]) -> list[tuple[str, object, str]]:
    """The config overrides of options given by name ({"--steps": ("max_steps", steps)}), None: not given."""
    return [(key, value, f"{flag} {value}") for flag, (key, value) in options.items() if value is not None]


CAMERAS_HELP = (
    "Render these MuJoCo cameras of the scene into video features observation.images.<name> "
    "(repeatable or comma-separated; hand: side, front; lift: overview, side, front, wrist); "
    "size: --set cameras.width=W --set cameras.height=H."
)


def camera_overrides(cameras: Optional[list[str]]) -> list[tuple[str, object, str]]:
    """--cameras NAME (repeated, or NAME,NAME) as the ingest config's `cameras.names` override."""
    if not cameras:
        return []
    names = [n.strip() for item in cameras for n in item.split(",") if n.strip()]
    return [("cameras.names", names, f"--cameras {','.join(names)}")]


def parse_sets(sets: Optional[list[str]]) -> list[tuple[str, str, str]]:
    """--set KEY=VALUE options as (key, text, where); the config parses each text by its field's type."""
    pairs = []
    for item in sets or []:
        key, equals, value = item.partition("=")
        if not equals or not key.strip():
            raise ConfigError(f"--set {item}: expected KEY=VALUE (e.g. ppo.learning_rate=3e-4)")
        pairs.append((key.strip(), value, f"--set {item}"))
    return pairs


async def serve_until_stopped(runner) -> None:
    """Keep a web server (an aiohttp runner) up until Ctrl-C or SIGTERM, then shut it down."""
    import asyncio
    import signal

    stop = asyncio.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        asyncio.get_running_loop().add_signal_handler(signum, stop.set)
    try:
        await stop.wait()
    finally:
        await runner.cleanup()


def run() -> None:
    try:
        app()
    except input_errors() as exc:  # raised outside a command (while typer sets up)
        try:
            fail(error_message(exc))
        except typer.Exit as done:
            sys.exit(done.exit_code)

"""`vrdemo viz`: look at a dataset, an HTML report (the default) or a local web app over all its episodes."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from typer.core import TyperGroup

from vrdemo.cli.common import command, console, dataset_errors, fail, serve_until_stopped


class _VizGroup(TyperGroup):
    """`vrdemo viz DATASET` is still the report (`viz report`); `vrdemo viz serve DATASET` is the web app."""

    def parse_args(self, ctx, args):
        if args and args[0] not in self.commands and args[0] not in ("--help", "-h"):
            args = ["report", *args]
        return super().parse_args(ctx, args)


app = typer.Typer(
    cls=_VizGroup,
    help="Look at a dataset: an HTML report (default) or a local web app over all episodes (serve).",
    no_args_is_help=True,
)


@command(app, "report")
def viz_command(
    dataset: Path = typer.Argument(..., help="A dataset version folder."),
    episode: Optional[list[int]] = typer.Option(
        None, "--episode", help="Episode(s) to show (default: the first 12)."
    ),
    out: Path = typer.Option(Path("."), help="Folder for the HTML report."),
    video: bool = typer.Option(
        False, "--video", help="Also replay each shown episode in MuJoCo and embed an MP4."
    ),
) -> None:
    """Write a self-contained HTML report: overview and per-episode plots (and videos)."""
    from vrdemo.dataset.report import write_report
    from vrdemo.progress import progress_bar

    try:
        with progress_bar("episodes", len(episode) if episode else None, unit="episodes") as advance:
            path = write_report(dataset, out, episodes=episode or None, video=video, progress=advance)
    except dataset_errors() as exc:
        fail(str(exc))
    console.print(f"wrote {path}")


@command(app, "serve")
def viz_serve_command(
    dataset: Path = typer.Argument(..., help="A dataset version folder."),
    port: int = typer.Option(8766, help="Port on localhost (0: any free one)."),
) -> None:
    """A local web app over every episode: sortable quality scores, plots, 3D replay, flags, a filtered version in one click."""
    import asyncio

    from vrdemo.dataset.serve import BUNDLE, VizServer, start_server

    try:
        server = VizServer(dataset)
    except dataset_errors() as exc:
        fail(str(exc))
    if not BUNDLE.is_file():
        fail(f"the web app is not built ({BUNDLE} is missing): run `make web` (needs Node.js 20 and npm)")

    async def serve() -> None:
        try:
            runner, bound = await start_server(server, "127.0.0.1", port)
        except OSError as exc:
            fail(
                f"cannot listen on 127.0.0.1:{port}: {exc.strerror or exc} (another program has the port? give --port)"
            )
        console.print(
            f"[bold]vrdemo viz serve[/]: {server.ds.root}, {server.ds.num_episodes} episodes; flags go to {server.flags_file}",
            soft_wrap=True,
        )
        console.print(
            f"  open [bold]{server.url(bound)}[/]  (this computer only; the token in the URL is the session's key)",
            soft_wrap=True,
        )
        console.print("  Ctrl-C stops", soft_wrap=True)
        await serve_until_stopped(runner)

    asyncio.run(serve())

"""The `vrdemo` command line: parse, call the library, print."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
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
console = Console()


def _fail(message: str) -> None:
    console.print(f"[bold red]error:[/] {message}", highlight=False)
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
    console.print(f"ratio batched / (raw x threads): [bold]{result.ratio:.2f}[/]  (target >= {target:.2f})")
    console.print(f"machine: {machine_line()}")
    if json_out:
        payload = dict(result.__dict__, ratio=result.ratio, machine=machine_line())
        json_out.write_text(json.dumps(payload, indent=2))


@app.command("render")
def render(
    out: Path = typer.Option(Path("hand_objects.png"), help="PNG to write."),
    seed: int = typer.Option(0, help="Seed of the scenes."),
) -> None:
    """Render the scripted expert's grasp of each object type to one PNG."""
    from vrdemo.envs.hand_pictures import grasp_picture

    try:
        grasp_picture(out, seed=seed)
    except ConfigError as exc:
        _fail(str(exc))
    console.print(f"wrote {out}")


@app.command("demo")
def demo(
    out: Path = typer.Option(Path("outputs/demo"), help="Folder for the demo's outputs."),
    episodes: int = typer.Option(150, help="Scripted-expert episodes to run."),
) -> None:
    """Run the pipeline's stages that exist on a small budget and say where the outputs are."""
    from collections import Counter

    from vrdemo.envs.hand_config import HandEnvConfig
    from vrdemo.envs.hand_expert import run_expert
    from vrdemo.envs.hand_pictures import grasp_picture
    from vrdemo.progress import progress_bar

    out.mkdir(parents=True, exist_ok=True)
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
    console.print(f"outputs: {out}/expert.json (episode outcomes), {picture} (the grasps, rendered)")


def run() -> None:
    try:
        app()
    except ConfigError as exc:
        console.print(f"[bold red]error:[/] {exc}", highlight=False)
        sys.exit(2)


if __name__ == "__main__":
    run()

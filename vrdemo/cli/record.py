"""`vrdemo record`: record demonstrations live from a Quest Browser (WebXR)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional, cast

import typer

from vrdemo.cli.common import (
    CAMERAS_HELP,
    SET_HELP,
    ConfigError,
    Stage,
    camera_overrides,
    console,
    fail,
    parse_sets,
    serve_until_stopped,
)


def record_command(
    stage: Stage = typer.Option(
        "hand", help="hand (hand tracking drives the BarrettHand) or lift (a controller drives the arm)."
    ),
    port: int = typer.Option(8765, help="Port of the page and its WebSocket."),
    out: Path = typer.Option(Path("raw_logs"), help="Folder for the raw logs, one per episode."),
    operator: str = typer.Option("operator", help="Operator name written into the logs."),
    hand: str = typer.Option("right", help="The driving hand / controller: left or right."),
    seed: int = typer.Option(0, help="Seed of the scene draws (episode i: seed + i)."),
    scenes: Optional[Path] = typer.Option(
        None, help="Scenes to record in order: a JSON/YAML list, or a folder of raw logs."
    ),
    lan: bool = typer.Option(
        False,
        "--lan",
        help="Serve on the local network with HTTPS (self-signed certificate) instead of localhost only.",
    ),
    host: Optional[str] = typer.Option(None, help="Bind address (default 127.0.0.1; 0.0.0.0 with --lan)."),
    token: Optional[str] = typer.Option(
        None,
        help="Session token the page needs (at least 16 URL-safe characters); default: a random one, in the printed URLs.",
    ),
    no_token: bool = typer.Option(
        False, "--no-token", help="No token: the origin check alone. Localhost only; refused with --lan."
    ),
    allow_origin: Optional[list[str]] = typer.Option(
        None,
        "--allow-origin",
        help="Also let a page from this origin (http(s)://host[:port]) connect, with the token; repeatable.",
    ),
    calibration: Optional[Path] = typer.Option(
        None,
        help="YAML of this operator's hand feature ranges {feature: [low, high]}, written into every log header.",
    ),
    config: Optional[Path] = typer.Option(
        None,
        help="Ingest config YAML (retarget mapping, calibration, controller) the live robot follows; ingest the logs with the same one.",
    ),
    calibrate: bool = typer.Option(
        False,
        "--calibrate",
        help="Hand stage: walk through the calibration poses (flat, fist, spread, pinch, thumb_across) instead, and write calibrations/<operator>.yaml.",
    ),
    session_log: bool = typer.Option(
        False,
        "--session-log",
        help="Write the session's kept episodes into one raw log (episode_start/episode_end markers) instead of one log per episode.",
    ),
    set_: Optional[list[str]] = typer.Option(
        None, "--set", help=SET_HELP + " Of the ingest config (give ingest the same)."
    ),
    cameras: Optional[list[str]] = typer.Option(
        None,
        "--cameras",
        help=CAMERAS_HELP
        + " The logs hold no images: the cameras are rendered when ingest builds the dataset, and the command printed at the end passes them on.",
    ),
    max_message_bytes: Optional[int] = typer.Option(
        None,
        help="Messages larger than this get a notice and are ignored, the connection kept "
        "(default: the record config's max_message_bytes).",
    ),
    idle_timeout: Optional[float] = typer.Option(
        None,
        help="Seconds without a message after which the operator's connection is closed, the episode "
        "kept (default: the record config's idle_timeout_s).",
    ),
    policy: Optional[Path] = typer.Option(
        None,
        help="A trained policy (policies/<stage>/vN) drives each episode; the operator takes over where it goes wrong "
        "(hand: close the hand, or hold T on the page; lift: hold the grip) and hands back on release. "
        "The logs record who acted and the policy's proposals: ingest them, then train --corrections.",
    ),
    skill: Optional[Path] = typer.Option(
        None, help="Lift stage with --policy: the hand skill (default: the one the policy was trained with)."
    ),
    corrector: Optional[int] = typer.Option(
        None,
        help="Hand stage with --policy: record this many episodes headless with the synthetic corrector "
        "(it takes over where it foresees the policy's grasp fail; docs/record.md) instead of serving a headset; "
        "the scenes are --scenes in order, or drawn with --seed.",
    ),
) -> None:
    """Record demonstrations live from a Quest Browser (WebXR): serve the page, drive the env, write raw logs."""
    import asyncio
    import logging

    from vrdemo.config import load_config
    from vrdemo.envs import stages
    from vrdemo.ingest.calibration import read_feature_ranges
    from vrdemo.ingest.pipeline import IngestConfig
    from vrdemo.readers import LogError
    from vrdemo.record.config import RecordConfig
    from vrdemo.record.server import WEB_ROOT, RecordServer, start_server
    from vrdemo.record.session import RecordSession

    if corrector is not None:
        _run_corrector(stage, policy, corrector, out, operator, seed, scenes)
        return
    try:
        ranges = read_feature_ranges(calibration) if calibration is not None else {}
        limits: dict[str, Any] = {  # only those given: the rest keep the config's defaults
            key: value
            for key, value in (("max_message_bytes", max_message_bytes), ("idle_timeout_s", idle_timeout))
            if value is not None
        }
        settings = RecordConfig(
            stage=stage,
            port=port,
            out=str(out),
            operator=operator,
            hand=hand,
            seed=seed,
            calibration=cast(dict[str, tuple[float, float]], ranges),  # each read as [low, high]
            scenes=str(scenes) if scenes else None,
            https=lan,
            host=host or ("0.0.0.0" if lan else "127.0.0.1"),
            token="" if no_token else token,
            allow_origins=list(allow_origin or []),
            calibrate=calibrate,
            session_log=session_log,
            policy=str(policy) if policy else None,
            skill=str(skill) if skill else None,
            **limits,
        )
        ingest_config = load_config(IngestConfig, config, parse_sets(set_) + camera_overrides(cameras))
        ingest_config.cameras.check_names(stages.get(stage), ingest_config.env_config(stage))
        session = RecordSession(settings, ingest_config)
    except (ConfigError, LogError) as exc:
        fail(str(exc))
    if not (WEB_ROOT / "dist" / "app.js").is_file():
        fail(
            f"the web app is not built ({WEB_ROOT / 'dist'} is missing): run `make web` (needs Node.js 20 and npm)"
        )
    context, address = None, "localhost"
    if settings.https:
        from vrdemo.record.tls import ensure_certificate, server_context
        from vrdemo.webguard import lan_address

        address = lan_address()
        folder = (
            Path(settings.cert_dir) if settings.cert_dir else Path.home() / ".cache" / "vrdemo" / "record"
        )
        try:
            context = server_context(*ensure_certificate(folder, address))
        except (RuntimeError, OSError) as exc:
            fail(f"HTTPS certificate: {exc}")

    # refusals (a foreign page, a missing token) are warnings, shown with the origin they came from
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(name)s: %(message)s")

    async def serve() -> None:
        server = RecordServer(settings, session)
        try:
            runner, bound = await start_server(server, settings.host, settings.port, context)
        except OSError as exc:
            fail(f"cannot listen on {settings.host}:{settings.port}: {exc.strerror or exc}")
        console.print(f"[bold]vrdemo record[/]: {stage} stage, operator {operator}, logs to [bold]{out}/[/]")
        if policy is not None:
            console.print(
                f"  {policy} drives; take over where it goes wrong, release to hand back", soft_wrap=True
            )
        if context is None:
            page = server.page_url("localhost", bound)
            console.print(
                f"  headset over USB:  [bold]adb reverse tcp:{bound} tcp:{bound}[/], then open [bold]{page}[/] in the Quest Browser",
                soft_wrap=True,
            )
            console.print(f"  this computer:     {page}  (a second tab watches)", soft_wrap=True)
            console.print(
                f"  emulated headset:  {server.page_url('localhost', bound, emulate='quest3')}",
                soft_wrap=True,
            )
        else:
            console.print(
                f"  headset on the LAN: open [bold]{server.page_url(address, bound)}[/] in the Quest Browser and accept the self-signed certificate",
                soft_wrap=True,
            )
        if server.guard.token:
            console.print(
                "  The token in these URLs is this session's key: only a page holding it can record.",
                soft_wrap=True,
            )
        named = ingest_config.cameras.names
        then = f"vrdemo ingest {out}" + (f" --cameras {','.join(named)}" if named else "")
        console.print("  Ctrl-C stops; then: " + f"[bold]{then}[/]", soft_wrap=True)
        await serve_until_stopped(runner)

    asyncio.run(serve())
    where = (
        ", ".join(str(p) for p in dict.fromkeys(session.saved))
        if settings.session_log and session.saved
        else f"{out}/"
    )
    console.print(
        f"saved {len(session.saved)} episodes to {where}"
        + (f", {len(session.discarded)} discarded (in {out}/discarded/)" if session.discarded else "")
    )


def _run_corrector(stage, policy, episodes, out, operator, seed, scenes) -> None:
    """`--corrector N`: the synthetic corrector records N episodes of the policy, headless."""
    import json

    from vrdemo.envs import stages
    from vrdemo.readers import LogError
    from vrdemo.record.corrector import corrector_config, run_corrector

    if policy is None or stage != stages.HAND.name:
        fail("--corrector records the hand stage with a --policy to correct")
    if episodes < 1:
        fail("--corrector: at least 1 episode")
    from vrdemo.progress import progress_bar

    try:
        config = corrector_config(out, policy, scenes, operator=operator, seed=seed)
        with progress_bar("corrected episodes", episodes, unit="episodes") as advance:
            rows = run_corrector(config, episodes, seed=seed, progress=advance)
    except (ConfigError, LogError) as exc:
        fail(str(exc))
    held = sum(r.operator_decisions for r in rows)
    summary = {
        "episodes": len(rows),
        "success": sum(r.success for r in rows) / len(rows),
        "takeovers": sum(r.takeover is not None for r in rows),
        "operator_decisions": held,
        "episodes_detail": [r.to_dict() for r in rows],
    }
    Path(out).mkdir(parents=True, exist_ok=True)
    (Path(out) / "corrections.json").write_text(json.dumps(summary, indent=1))
    console.print(
        f"{len(rows)} episodes, {summary['success']:.0%} success live; the corrector took over in {summary['takeovers']} "
        f"({held} decisions of operator control); logs in {out}/, then: [bold]vrdemo ingest {out}[/]"
    )

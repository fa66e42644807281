"""`vrdemo bench`: the benchmarks (env, ingest, augment, record, train, experiment); results go to docs/benchmarks.md."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from vrdemo.cli.common import ConfigError, Stage, command, console, dataset_errors, fail
from vrdemo.envs import stages

app = typer.Typer(help="Benchmarks; record their results in docs/benchmarks.md.", no_args_is_help=True)


@command(app, "env")
def bench_env(
    stage: Stage = typer.Option("hand", help="Stage whose env to measure: hand or lift."),
    envs: int = typer.Option(128, help="Number of batched envs."),
    threads: Optional[int] = typer.Option(None, help="Threads for batched stepping (default: all cores)."),
    seconds: float = typer.Option(4.0, help="Seconds per measurement."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Also write the result as JSON here."),
) -> None:
    """Decision steps per second: 1 env, N batched envs, and raw MuJoCo on the same model."""
    from vrdemo.bench.machine import machine_line
    from vrdemo.bench.stage_benches import ENV_TARGETS, bench_stage_env
    from vrdemo.progress import rate_bar

    try:
        with rate_bar("stepping", unit="decisions") as advance:
            result, ik = bench_stage_env(stage, envs, threads, seconds, progress=advance)
    except ConfigError as exc:
        fail(str(exc))
    table = Table(title=f"vrdemo bench env --stage {stage}")
    table.add_column("measure")
    table.add_column("decisions/s", justify="right")
    table.add_row(
        "raw MuJoCo, 1 thread (mj_step loop / steps per decision)", f"{result.raw_decisions_per_s:,.0f}"
    )
    table.add_row("env, 1 slot, 1 thread", f"{result.single_env_decisions_per_s:,.0f}")
    table.add_row(
        f"env, {result.batched_envs} batched, {result.threads} threads",
        f"{result.batched_decisions_per_s:,.0f}",
    )
    if result.sync_vector_envs:
        table.add_row(
            f"gymnasium SyncVectorEnv of {result.sync_vector_envs} single envs (the alternative)",
            f"{result.sync_vector_decisions_per_s:,.0f}",
        )
    table.add_row(
        f"raw x {result.threads} threads (the target's baseline)",
        f"{result.raw_decisions_per_s * result.threads:,.0f}",
    )
    console.print(table)
    console.print(f"physics steps per decision (force test included): {result.substeps:.2f}")
    if ik is not None:
        console.print(
            f"IK (CCD J1-J4 + closed-form wrist, {ik['sweeps']} sweeps): {ik['ms_per_call']:.2f} ms per call for {ik['arms_per_call']} arms; "
            f"over {ik['decisions']:,} expert decisions the solved palm is {ik['error_median_mm']:.2f} mm (median), "
            f"{ik['error_p99_mm']:.1f} mm (99th pct) from the target, {ik['within_2mm']:.1%} within 2 mm; "
            f"palm normal off by <= {ik['normal_error_p99_deg']:.1f} deg (99th pct)"
        )
    console.print(
        f"ratio batched / (raw x threads): [bold]{result.ratio:.2f}[/]  (target >= {ENV_TARGETS[stage]:.2f})"
    )
    console.print(f"machine: {machine_line()}")
    if json_out:
        payload = dict(result.__dict__, ratio=result.ratio, machine=machine_line(), ik=ik)
        json_out.write_text(json.dumps(payload, indent=2))


@command(app, "ingest")
def bench_ingest_command(
    stage: Stage = typer.Option("hand", help="Stage whose shipped samples to ingest: hand or lift."),
    repeats: int = typer.Option(3, help="Timed runs (after one warm-up); the fastest is reported."),
    log_seconds: float = typer.Option(
        12.0, help="Length of the realistic hand logs (the paper's demonstrations took ~12 s)."
    ),
    session_frames: int = typer.Option(
        100_000, help="Frames of the long session log whose reading is timed (100,000: 23 min at 72 Hz)."
    ),
    cameras: Optional[list[str]] = typer.Option(
        None,
        "--cameras",
        help="Only measure cameras: the samples ingested with these cameras and without, in turn (repeatable or comma-separated).",
    ),
    size: int = typer.Option(128, help="With --cameras: the images' width and height in pixels."),
) -> None:
    """Raw-log frames read and ingested per second and the real-time factor: samples, realistic-length logs, a long session log."""
    from vrdemo.bench.ingest_bench import bench_ingest, bench_realistic, bench_session_read
    from vrdemo.bench.machine import machine_line
    from vrdemo.progress import progress_bar

    if cameras:
        _bench_cameras(stage, cameras, size, repeats)
        return

    with progress_bar("ingest runs", 2 * (repeats + 1) + repeats, unit="runs") as advance:
        runs = [
            (f"{stage} samples", bench_ingest(stage, repeats, progress=advance)),
            (f"hand, {log_seconds:g} s logs", bench_realistic(log_seconds, repeats, progress=advance)),
        ]
        session = bench_session_read(session_frames, repeats, progress=advance)
    for label, result in runs:
        steps = ", ".join(f"{k} {v:.2f} s" for k, v in result["timings"].items())
        console.print(
            f"{label}: {result['logs']} logs, {result['frames']:,} frames ({result['recorded_seconds']:.1f} s recorded) "
            f"in {result['seconds']:.2f} s: [bold]{result['frames_per_second']:,.0f} frames/s, {result['real_time_factor']:.0f}x real time[/] "
            f"({steps}; {result['cpu_seconds']:.2f} CPU-s)",
            soft_wrap=True,
        )
    console.print(
        f"session log read: {session['frames']:,} frames ({session['megabytes']:.0f} MB, {session['recorded_seconds'] / 60:.1f} min recorded) "
        f"in {session['seconds']:.2f} s: [bold]{session['frames_per_second']:,.0f} frames/s, {session['real_time_factor']:.0f}x real time[/] "
        f"({session['frames_per_cpu_second']:,.0f} frames per CPU-second); "
        f"{session['episodes_split']} of {session['episodes_marked']} marked episodes split out",
        soft_wrap=True,
    )
    console.print(
        "targets: reading >= 30,000 frames/s; whole ingest of realistic-length hand logs >= 100x real time"
    )
    console.print(f"machine: {machine_line()}")


def _bench_cameras(stage: str, cameras: list[str], size: int, repeats: int) -> None:
    from vrdemo.bench.ingest_bench import bench_cameras
    from vrdemo.bench.machine import machine_line
    from vrdemo.cli.common import camera_overrides
    from vrdemo.config import apply_overrides
    from vrdemo.envs.render import CameraConfig
    from vrdemo.progress import progress_bar

    try:
        names = camera_overrides(cameras)[0][1]
        config = apply_overrides(CameraConfig(), [("names", names), ("width", size), ("height", size)])
        config.check_names(stages.get(stage))
        with progress_bar("ingest runs", 2 * (repeats + 1), unit="runs") as advance:
            r = bench_cameras(stage, config, repeats, progress=advance)
    except ConfigError as exc:
        fail(str(exc))
    plain = ", ".join(f"{s:.2f}" for s in r["plain_seconds"])
    with_cameras = ", ".join(f"{s:.2f}" for s in r["camera_seconds"])
    console.print(
        f"{stage} samples, cameras {', '.join(r['cameras'])} at {size}x{size}: {r['frames']:,} frames, {r['images']:,} images",
        soft_wrap=True,
    )
    console.print(
        f"rendered (stepped again + drawn): [bold]{r['rendered_images_per_second']:,.0f} images/s[/] ({r['render_seconds']:.2f} s); "
        f"encoded (lerobot's PNG staging + AV1): [bold]{r['encoded_images_per_second']:,.0f} images/s[/] ({r['encode_seconds']:.2f} s)",
        soft_wrap=True,
    )
    console.print(
        f"ingest without cameras: {plain} s; with: {with_cameras} s (runs in turn; CPU-s of the fastest: "
        f"{r['plain_cpu_seconds']:.2f} without, {r['camera_cpu_seconds']:.2f} with)",
        soft_wrap=True,
    )
    console.print(f"machine: {machine_line()}")


@command(app, "augment")
def bench_augment_command(
    stage: Stage = typer.Option(
        "lift", help="Stage whose shipped samples seed the augmentation: hand or lift."
    ),
    total: int = typer.Option(600, help="Accepted episodes to generate."),
) -> None:
    """Accepted augmented demonstrations per minute (draw, physics replay, LeRobot write)."""
    from vrdemo.bench.augment_bench import bench_augment
    from vrdemo.bench.machine import machine_line
    from vrdemo.progress import progress_bar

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


@command(app, "record")
def bench_record_command(
    stage: Stage = typer.Option("hand", help="Stage to record: hand or lift."),
    episodes: int = typer.Option(3, help="Sample logs fed through the server at their own pace."),
    faults: bool = typer.Option(
        False,
        "--faults",
        help="Instead: a 5,000 messages/s flood for 10 s (status latency, memory, the episode kept, discarding) and 150 slow-loris connections.",
    ),
) -> None:
    """Input-to-render latency of `vrdemo record` on localhost (round trip and the server's share)."""
    from vrdemo.bench.machine import machine_line
    from vrdemo.bench.record_bench import bench_record
    from vrdemo.progress import progress_bar

    if faults:
        from vrdemo.bench.record_faults import flood, slow_loris
        from vrdemo.paths import PROJECT_ROOT

        f = flood(PROJECT_ROOT)
        console.print(
            f"flood: {f['rate']:,} messages/s taken for 10 s; /status.json p50 {f['status_p50_ms']:.1f} ms, "
            f"p95 {f['status_p95_ms']:.1f} ms, max {f['status_max_ms']:.1f} ms (target p95 <= 50 ms); memory "
            f"{f['memory_before_mb']:.0f} -> {f['memory_peak_mb']:.0f} MB (+{f['memory_growth_mb']:.1f}, target <= 20); "
            f"episode {'saved' if f['episode_saved'] else 'LOST'}, connection {f['connection']}; discarding a flooded "
            f"episode: longest status answer {f['discard_status_max_ms']:.0f} ms",
            soft_wrap=True,
        )
        s = slow_loris(PROJECT_ROOT)
        console.print(
            f"slow-loris: {s['closed_within_10s']} of {s['connections']} connections closed within 10 s "
            f"(the last after {s['last_closed_s']:.1f} s)",
            soft_wrap=True,
        )
        console.print(f"machine: {machine_line()}")
        return

    with progress_bar("episodes", episodes, unit="episodes") as advance:
        result = bench_record(stage, episodes, progress=advance)
    for key, label in (
        ("server_ms", "server (frame in -> state out)"),
        ("round_trip_ms", "round trip (frame sent -> state received)"),
    ):
        p = result[key]
        console.print(
            f"{label}: p50 {p['p50']:.1f} ms, p95 {p['p95']:.1f} ms, p99 {p['p99']:.1f} ms, max {p['max']:.1f} ms",
            soft_wrap=True,
        )
    console.print(
        f"{result['episodes']} episodes, {result['frames']:,} frames at 72 Hz, {result['successes']} successes, "
        f"{result['dropped_backlog']} frames dropped from the backlog (target: server p95 < 30 ms)",
        soft_wrap=True,
    )
    console.print(f"machine: {machine_line()}")


@command(app, "train")
def bench_train_command(
    stage: Stage = typer.Option("hand", help="hand or lift."),
    envs: int = typer.Option(64, help="Batched environments of vrdemo's loop."),
    updates: int = typer.Option(3, help="Timed PPO updates of one buffer each (after one warm-up)."),
    sb3: bool = typer.Option(
        True, help="Hand stage: also time SB3 RecurrentPPO (needs pip install -e '.[bench]')."
    ),
    dataset: Optional[Path] = typer.Option(
        None, help="Demonstrations for GAIL and BC (default: the stage's newest dataset)."
    ),
    config: Optional[Path] = typer.Option(
        None,
        help="A training config of the stage to time (default: the hand's built-in defaults; the lift's policies/lift.yaml), e.g. policies/lift-many-demos.yaml.",
    ),
    skill: Optional[Path] = typer.Option(
        None, help="Lift stage: the hand skill in the env's slot (default: the newest hand policy version)."
    ),
) -> None:
    """Steps/s of the training loop and where its time goes, of the env alone, and (hand) of SB3 RecurrentPPO, in one run."""
    import os

    from vrdemo.bench.machine import machine_line
    from vrdemo.bench.train_bench import sb3_recurrent_rate, vrdemo_loop_rate
    from vrdemo.policies.config import load_train_config
    from vrdemo.policies.run import latest_dataset
    from vrdemo.progress import progress_bar

    spec = stages.get(stage)
    try:
        demos = dataset or latest_dataset(spec.name)
        base = load_train_config(spec.name, config) if (config or spec.uses_skill) else None
        skill_path = _bench_skill(skill) if spec.uses_skill else None
        neural = None
        if skill_path is not None:
            from vrdemo.policies.skill import PolicySkill

            neural = PolicySkill(skill_path, envs, seed=0)  # a wrong or foreign file fails here
    except ConfigError as exc:
        fail(str(exc))
    with progress_bar("updates", updates, unit="updates") as advance:
        loop = vrdemo_loop_rate(
            envs,
            updates,
            demos,
            progress=advance,
            base=base,
            stage=spec.name,
            skill=neural,
        )
    threads = os.cpu_count() or 1
    if spec.uses_skill:
        from vrdemo.bench.lift_bench import env_rate as lift_env_rate
        from vrdemo.envs.lift.config import LiftEnvConfig
        from vrdemo.policies.skill import PolicySkill

        assert skill_path is not None  # found above for a stage with a skill
        env_only = lift_env_rate(
            LiftEnvConfig(), envs, threads, 4.0, skill=PolicySkill(skill_path, envs, seed=0)
        )
        scripted = lift_env_rate(LiftEnvConfig(), envs, threads, 4.0)
    else:
        from vrdemo.bench.env_bench import env_rate
        from vrdemo.envs.hand.config import HandEnvConfig

        env_only, scripted = env_rate(HandEnvConfig(), envs, threads, seconds=4.0), None
    console.print(
        f"vrdemo loop ({spec.name}, {envs} envs, {loop['algorithm']}, {'LSTM' if loop['lstm'] else 'no LSTM'}, "
        f"{loop['hidden_units']} units, critic {loop['critic']}): [bold]{loop['steps_per_s']:,.0f} steps/s[/] "
        f"({loop['steps']:,} steps in {loop['seconds']:.1f} s: rollout {loop['rollout_s']:.1f} s, update {loop['update_s']:.1f} s "
        f"on {loop['update_threads']} threads)",
        soft_wrap=True,
    )
    console.print(_parts_table(loop))
    target = 0.5 if spec.uses_skill else 0.6
    what = "with the neural skill in its slot" if spec.uses_skill else "driven by the scripted expert"
    console.print(
        f"env alone ({envs} batched, {what}): {env_only:,.0f} decisions/s; loop / env = [bold]{loop['steps_per_s'] / env_only:.2f}[/] (target >= {target:.2f})"
    )
    if scripted is not None:
        console.print(f"env alone with the scripted grasp skill: {scripted:,.0f} decisions/s")
    if sb3 and not spec.uses_skill:
        with console.status("SB3 RecurrentPPO (2 subprocess envs, one update of 16,000 steps)"):
            ref = sb3_recurrent_rate()
        if "error" in ref:
            console.print(f"[yellow]SB3 skipped:[/] {ref['error']}")
        else:
            console.print(
                f"SB3 RecurrentPPO: {ref['steps_per_s']:,.0f} steps/s ({ref['steps']:,} steps in {ref['seconds']:.1f} s); "
                f"vrdemo / SB3 = [bold]{loop['steps_per_s'] / ref['steps_per_s']:.1f}x[/] (target >= 15x)"
            )
    console.print(f"machine: {machine_line()}")


def _bench_skill(skill: Optional[Path]) -> Path:
    from vrdemo.paths import policy_store
    from vrdemo.policies.checkpoint import policy_file
    from vrdemo.store.versions import versions

    if skill is not None:
        return policy_file(skill, stages.HAND.name)
    found = versions(policy_store(stages.HAND.name))
    if not found:
        raise ConfigError(
            "the lift stage's loop runs a hand policy in its skill slot: pass --skill policies/hand/vN/hand.pt "
            "(none in the store yet; `vrdemo train --stage hand` makes one)"
        )
    return found[-1] / f"{stages.HAND.name}.pt"


def _parts_table(loop: dict) -> Table:
    """Where the loop's seconds went: the rollout's parts, then the update's (thread sums where they overlap)."""
    table = Table(title="where the time goes (s; update parts summed over the threads they ran on)")
    for column in ("part", "seconds", "share of the loop"):
        table.add_column(column, justify="left" if column == "part" else "right")
    for half, parts in (("rollout", loop["rollout_parts"]), ("update", loop["update_parts"])):
        for name, seconds in parts.items():
            if seconds > 0:
                table.add_row(f"{half}: {name}", f"{seconds:.2f}", f"{seconds / loop['seconds']:.0%}")
    return table


@command(app, "experiment")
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
        data = dataset or latest_dataset(stages.HAND.name)
        with progress_bar("trials (by hand, in one process, on Ray)", 3 * trials, unit="trials") as advance:
            result = bench_experiment(data, trials, steps, envs, progress=advance)
    except (ConfigError,) + dataset_errors() as exc:
        fail(str(exc))
    console.print(
        f"{trials} trials x {steps:,} steps, {envs} envs, one after another with {result['cores']} threads each: "
        f"`vrdemo train` + `vrdemo eval` {result['hand_s']:.1f} s ({result['hand_cores']:.2f} cores used), "
        f"in one process {result['serial_s']:.1f} s ({result['serial_cores']:.2f} cores)",
        soft_wrap=True,
    )
    console.print(
        f"embedded Ray, 1 thread each, {result['peak_running']} at once: {result['ray_s']:.1f} s "
        f"(the trials used {result['ray_cores']:.2f} cores)"
    )
    console.print(
        f"Ray / by hand = [bold]{result['ratio']:.3f}[/] (target <= 1.05); Ray / one process = {result['ratio_in_process']:.3f}; "
        f"same figures: {result['same_figures']}"
        + (f"; failed: {result['failed']}" if result["failed"] else "")
    )
    console.print(f"machine: {machine_line()}")

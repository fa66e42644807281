"""Evaluation commands: eval (the paper's test of a policy), render (a stage's scene to pictures), demo (the whole pipeline)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from vrdemo.cli.common import ConfigError, Stage, console, fail, parse_sets


def eval_command(
    policy: Path = typer.Option(
        ...,
        help="A policy version folder (policies/hand/vN) or its .pt file, or a LeRobot pretrained_model folder (lerobot-train's checkpoints/N/pretrained_model).",
    ),
    stage: Stage = typer.Option("hand", help="hand or lift."),
    episodes: int = typer.Option(200, help="Episodes per seed (the paper: 200)."),
    seeds: Optional[list[int]] = typer.Option(
        None, "--seeds", help="Seeds of the tests (default: the paper's 1241 824 3567)."
    ),
    objects: Optional[list[str]] = typer.Option(
        None,
        "--objects",
        help="Hand stage: object kinds (cube, cylinder, sphere), object .xml files, a folder of them (each in its own subfolder, as ../shared/objects/), or 'novel' (bottle, donut, hammer).",
    ),
    expert: Optional[bool] = typer.Option(
        None,
        "--expert/--no-expert",
        help="The stage's scripted expert takes the same test, a column beside the policy's (the lift's with the scripted grasp skill; default: on with --objects).",
    ),
    friction: Optional[float] = typer.Option(
        None, help="Object friction (the paper's novel-object test: 0.6)."
    ),
    set_: Optional[list[str]] = typer.Option(
        None,
        "--set",
        help="Override one key of the stage's env config, KEY=VALUE (e.g. spawn.custom_stand_prob=0.5: the novel objects also stand in the paper's awkward pose); repeatable; every key: docs/config.md.",
    ),
    skill: Optional[Path] = typer.Option(
        None, help="Lift stage: the hand skill (default: the one the policy was trained with)."
    ),
    video: int = typer.Option(
        0,
        "--video",
        help="Also render this many scenes to MP4: failed ones first, then the first test's first scenes; each file names its outcome.",
    ),
    out: Optional[Path] = typer.Option(
        None, help="Folder for eval.md, eval.json and videos (default: outputs/eval/<stage>-<version>)."
    ),
    record: Optional[Path] = typer.Option(
        None,
        help="Also write the figures as a run record, docs/results/NAME.json (merged into it if it exists).",
    ),
) -> None:
    """The paper's test: success mean +- std over seeds, per object or task; failed scenes kept for replay."""
    from vrdemo.evaluation.protocol import (
        PAPER_SEEDS,
        is_lerobot_policy,
        object_kinds,
        report_name,
        run_eval,
        write_report_files,
    )
    from vrdemo.progress import progress_bar

    seeds = seeds or list(PAPER_SEEDS)
    if expert is None:
        expert = bool(objects)
    if video and is_lerobot_policy(policy):
        fail(
            f"{policy}: --video renders vrdemo's own policies; lerobot-eval writes a LeRobot policy's videos"
        )
    try:
        with progress_bar("tests", len(seeds) * (2 if expert else 1), unit="tests") as advance:
            report = run_eval(
                stage,
                policy,
                episodes,
                seeds,
                object_kinds(objects),
                friction,
                skill,
                progress=advance,
                expert=expert,
                env_overrides=parse_sets(set_),
            )
    except ConfigError as exc:
        fail(str(exc))
    name = report_name(policy)
    folder = out or Path("outputs") / "eval" / f"{stage}-{name}"
    md, js = write_report_files(report, folder)
    console.print(
        eval_table(report, f"{stage} stage, {episodes} episodes x seeds {' '.join(map(str, seeds))}")
    )
    console.print(
        f"{len(report.failures)} failed episodes, their scenes in {js} (replay: reset(options={{'scene': ...}}))"
    )
    if video:
        from vrdemo.evaluation.videos import report_videos

        videos = report_videos(report, video, folder / "videos", skill)
        console.print(f"videos: {', '.join(str(v.path) for v in videos)}")
        for v in videos:
            if v.success != v.wanted:
                console.print(
                    f"  {v.path.name}: no {'success' if v.wanted else 'failure'} in {v.attempts} rollouts of this scene "
                    "(actions are sampled); it shows the last"
                )
    console.print(f"wrote {md} and {js}")
    if record is not None:
        from vrdemo.evaluation.records import command_line, from_eval, run_provenance, write_record

        try:
            written = write_record(
                from_eval(
                    report.to_dict(),
                    name,
                    run_provenance([command_line()], f"run: {js}"),
                    " ".join(objects) if objects else None,
                    friction,
                ),
                record,
            )
        except ConfigError as exc:
            fail(str(exc))
        console.print(f"wrote {written}")


def eval_table(report, title: str) -> Table:
    """The report on the console: one row of columns, or with the expert beside it a row per object (task)."""
    from vrdemo.envs import stages
    from vrdemo.evaluation.protocol import percent_pm

    table = Table(title=title)
    if report.expert:
        key = stages.get(report.stage).group_key
        for column in (key, "policy", "scripted expert"):
            table.add_column(column, justify="left" if column == key else "right")
        for name, value in [*report.rows(), *report.extra.items()]:
            table.add_row(
                name, percent_pm(value), percent_pm(report.expert[name]) if name in report.expert else "–"
            )
        return table
    for column in ["all", *report.groups, *report.extra]:
        table.add_column(column, justify="right")
    table.add_row(*[percent_pm(v) for v in [report.overall, *report.groups.values(), *report.extra.values()]])
    return table


def render(
    out: Path = typer.Option(Path("."), help="Folder for the PNGs."),
    stage: Stage = typer.Option(
        "hand",
        help="hand: the scripted grasp of each object type; lift: the scene, the grasp zones and the expert's grasps.",
    ),
    seed: int = typer.Option(0, help="Seed of the scenes."),
) -> None:
    """Render a stage's scene and its scripted expert to PNG pictures."""
    from vrdemo.envs.pictures import stage_pictures

    try:
        written = stage_pictures(stage, out, seed)
    except ConfigError as exc:
        fail(str(exc))
    console.print("wrote " + ", ".join(map(str, written)))


def demo(
    out: Path = typer.Option(Path("outputs/demo"), help="Folder for the demo's outputs."),
    episodes: int = typer.Option(150, help="Hand-stage scripted-expert episodes to run."),
    lift_episodes: int = typer.Option(64, help="Lift-stage scripted-expert episodes to run."),
    hand_steps: int = typer.Option(
        65_536, help="Training steps of the hand policy (policies/hand.yaml otherwise)."
    ),
    lift_steps: int = typer.Option(
        65_536, help="Training steps of the lift policy (the paper needed 40M; this only shows the loop)."
    ),
    lift_augment: int = typer.Option(
        300,
        help="Augmented lift demonstrations made from the 30 samples before the lift is trained (0: train on the 30).",
    ),
    eval_episodes: int = typer.Option(100, help="Evaluation episodes per seed (the paper: 200)."),
) -> None:
    """The whole pipeline on the shipped samples with a small budget; says where the outputs are."""
    from vrdemo.evaluation.demo import DemoBudget, run_demo

    budget = DemoBudget(episodes, lift_episodes, hand_steps, lift_steps, lift_augment, eval_episodes)
    console.print(run_demo(out, budget, console).summary(out))

"""`vrdemo demo` (`make demo`): the whole pipeline on the shipped samples with a small budget.

Ingest both stages' samples, augment the lift's 30, run both scripted experts,
train the hand policy and the lift policy on it, test both with the paper's
protocol, and write one HTML page of it all. Each step prints what it did to the
console it is given (as `vrdemo` would, one command after another).
"""

from __future__ import annotations

import json
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from rich.console import Console
from rich.table import Table

from vrdemo.envs import stages
from vrdemo.progress import progress_bar

HAND, LIFT = stages.HAND.name, stages.LIFT.name


@dataclass
class DemoBudget:
    """How much of each step the demo runs (the `vrdemo demo` options)."""

    episodes: int = 150  # hand-stage scripted-expert episodes
    lift_episodes: int = 64  # lift-stage scripted-expert episodes
    hand_steps: int = 65_536  # training steps of the hand policy
    lift_steps: int = 65_536  # training steps of the lift policy
    lift_augment: int = 300  # augmented lift demonstrations made from the 30 samples (0: train on the 30)
    eval_episodes: int = 100  # evaluation episodes per seed


@dataclass
class DemoOutputs:
    index: Path  # the HTML page of the whole run
    datasets: dict[str, str]  # stage -> the dataset version trained on
    reports: list[Path]  # the dataset reports
    runs: dict  # stage -> RunReport
    expert_files: list[Path]  # the experts' outcomes (JSON)
    pictures: list[Path] = field(default_factory=list)

    def summary(self, out: Path) -> str:
        """Where everything is (rich markup)."""
        return (
            f"outputs: [bold]{self.index}[/] (the whole run: training curves, evaluation tables); datasets {self.datasets[HAND]} and "
            f"{self.datasets[LIFT]}; dataset reports {', '.join(map(str, self.reports))}; policies {self.runs[HAND].version} and "
            f"{self.runs[LIFT].version}; {out}/eval_{HAND} and {out}/eval_{LIFT}; "
            + " and ".join(map(str, self.expert_files))
            + "; "
            + ", ".join(map(str, self.pictures))
        )


def run_demo(out: Path, budget: DemoBudget, console: Console) -> DemoOutputs:
    out.mkdir(parents=True, exist_ok=True)
    datasets, reports = ingest_samples(out, console)
    if budget.lift_augment:
        datasets[LIFT] = augment_lift(datasets[LIFT], budget.lift_augment, console)
    pictures = [hand_expert(out, budget.episodes, console)]
    pictures += lift_expert(out, budget.lift_episodes, console)
    runs, evals = train_and_test(out, datasets, budget, console)

    from vrdemo.evaluation.pipeline_report import write_pipeline_report

    index = write_pipeline_report(out, datasets, reports, runs, evals)
    return DemoOutputs(
        index, datasets, reports, runs, [out / "expert.json", out / "lift_expert.json"], pictures
    )


def ingest_samples(out: Path, console: Console) -> tuple[dict[str, str], list[Path]]:
    """Each stage's shipped samples as a dataset version (reused if there), summarised, with a report of 3 episodes."""
    from vrdemo.dataset.loading import open_dataset
    from vrdemo.dataset.report import write_report
    from vrdemo.dataset.summary import render, summarize
    from vrdemo.ingest.pipeline import ingest
    from vrdemo.paths import samples_dir

    datasets, reports = {}, []
    for stage in (HAND, LIFT):
        console.rule(f"{stage} stage: vrdemo ingest {samples_dir(stage)}")
        with progress_bar("reading logs", None, unit="logs") as advance:
            report = ingest([samples_dir(stage)], progress=advance)
        state = (
            "already there, reused"
            if report.reused
            else f"{report.successes}/{report.episodes} episodes replayed successfully in {report.seconds:.1f} s"
        )
        console.print(f"{report.version}: {state}")
        datasets[stage] = str(report.version)
        console.rule(f"vrdemo inspect {report.version}")
        render(summarize(open_dataset(report.version)), console)
        reports.append(write_report(report.version, out, episodes=[0, 1, 2]))
    return datasets, reports


def augment_lift(dataset: str, total: int, console: Console) -> str:
    """`total` augmented lift demonstrations from the dataset's; returns the new version."""
    from vrdemo.augment import AugmentConfig, augment

    console.rule(f"lift stage: vrdemo augment {dataset} --total {total}")
    with progress_bar("accepted", total, unit="episodes") as advance:
        augmented = augment(dataset, AugmentConfig(total=total), progress=advance)
    state = (
        "already there, reused"
        if augmented.reused
        else f"{augmented.generated} generated in {augmented.seconds:.1f} s"
    )
    console.print(f"{augmented.version}: {state}")
    return str(augmented.version)


def hand_expert(out: Path, episodes: int, console: Console) -> Path:
    """The hand stage's scripted expert: success per object (expert.json) and the picture of its grasps."""
    from vrdemo.envs.hand.config import HandEnvConfig
    from vrdemo.envs.hand.expert import run_expert
    from vrdemo.envs.hand.pictures import grasp_picture

    console.rule("hand stage: scripted expert in vrdemo/ProximityGrasp-v0")
    with progress_bar("expert episodes", episodes, unit="episodes") as advance:
        outcomes = run_expert(HandEnvConfig(), episodes, seed=0, progress=advance)
    total, wins = (
        Counter(o["object"] for o in outcomes),
        Counter(o["object"] for o in outcomes if o["success"]),
    )
    table = Table(title="scripted expert, force-test success")
    table.add_column("object")
    table.add_column("episodes", justify="right")
    table.add_column("success", justify="right")
    for kind in sorted(total):
        table.add_row(kind, str(total[kind]), f"{wins[kind] / total[kind]:.1%}")
    table.add_row("all", str(len(outcomes)), f"{sum(wins.values()) / len(outcomes):.1%}")
    console.print(table)
    (out / "expert.json").write_text(json.dumps(outcomes, indent=1))
    return grasp_picture(out / "hand_objects.png")


def lift_expert(out: Path, episodes: int, console: Console) -> list[Path]:
    """The lift stage's scripted reach expert with the scripted grasp skill: rates per task (lift_expert.json) and pictures."""
    from vrdemo.envs.lift.config import LiftEnvConfig
    from vrdemo.envs.lift.expert import run_lift_expert
    from vrdemo.envs.lift.pictures import lift_picture, zones_picture

    console.rule("lift stage: scripted reach expert + scripted grasp skill in vrdemo/GraspAndLift-v0")
    with progress_bar("expert episodes", episodes, unit="episodes") as advance:
        lift_outcomes = run_lift_expert(LiftEnvConfig(), episodes, seed=0, num_envs=32, progress=advance)
    table = Table(title="scripted lift expert")
    for column in ("task", "episodes", "success", "correct activation", "p_grasp"):
        table.add_column(column, justify="left" if column == "task" else "right")
    for task in ("top", "side", "all"):
        rows = [o for o in lift_outcomes if task in (o["task"], "all")]
        if not rows:
            continue
        wins = sum(o["success"] for o in rows)
        correct = sum(o["correct"] for o in rows)
        table.add_row(
            task,
            str(len(rows)),
            f"{wins / len(rows):.1%}",
            f"{correct / len(rows):.1%}",
            f"{wins / correct:.1%}" if correct else "-",
        )
    console.print(table)
    (out / "lift_expert.json").write_text(json.dumps(lift_outcomes, indent=1))
    return [zones_picture(out / "lift_zones.png"), lift_picture(out / "lift_grasps.png")]


def train_and_test(
    out: Path, datasets: dict[str, str], budget: DemoBudget, console: Console
) -> tuple[dict, dict]:
    """Train the hand policy, then the lift policy on it as its skill; test each with the paper's protocol."""
    from vrdemo.evaluation.protocol import PAPER_SEEDS, run_eval, write_report_files
    from vrdemo.paths import PROJECT_ROOT
    from vrdemo.policies.config import load_train_config
    from vrdemo.policies.run import EVAL_SEED, RunReport, train_stage

    runs: dict[str, RunReport] = {}
    evals = {}
    for stage, steps in ((HAND, budget.hand_steps), (LIFT, budget.lift_steps)):
        console.rule(
            f"vrdemo {'finetune' if stages.get(stage).uses_skill else 'train'} --stage {stage} --steps {steps:,}"
        )
        # Many (augmented) demonstrations: the lift config made for them (60 pretraining epochs: a short run's
        # success follows them, docs/results.md "make demo's lift budget").
        many = PROJECT_ROOT / "policies" / "lift-fast.yaml" if stage == LIFT and budget.lift_augment else None
        overrides = [("max_steps", steps), ("eval_episodes", budget.eval_episodes)]
        cfg = load_train_config(stage, many, overrides)
        skill = runs[HAND].version / "hand.pt" if stage == LIFT else None
        with progress_bar(f"{stage} training", steps, unit="steps") as advance:
            report = train_stage(
                cfg,
                dataset=Path(datasets[stage]),
                skill=skill,
                progress=lambda n, row: advance(n),
                run_name=f"demo-{time.strftime('%Y%m%d-%H%M%S')}",
            )
        runs[stage] = report
        state = (
            "reused (trained before with this config and data)"
            if report.reused
            else f"{report.wall_s / 60:.1f} min"
        )
        console.print(f"{report.version}: {report.eval_success:.1%} success at seed 1241 ({state})")
        console.rule(
            f"vrdemo eval --stage {stage} --policy {report.version} --episodes {budget.eval_episodes}"
        )
        # The training's own check is this test at its first seed: its episodes are taken, not run again.
        known = {EVAL_SEED: report.check} if report.check else None
        with progress_bar("seeds", len(PAPER_SEEDS), unit="tests") as advance:
            evals[f"{stage} stage"] = run_eval(
                stage, report.version, budget.eval_episodes, PAPER_SEEDS, progress=advance, known=known
            )
        write_report_files(evals[f"{stage} stage"], out / f"eval_{stage}")
        console.print(evals[f"{stage} stage"].markdown())
    return runs, evals

"""Training commands: train (a stage from its demonstrations) and finetune (a stage that runs another's policy as its skill)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from vrdemo.cli.common import (
    SET_HELP,
    ConfigError,
    Stage,
    console,
    dataset_errors,
    fail,
    option_overrides,
    parse_sets,
)


def train_config(stage: str, config: Optional[Path], steps, envs, seed, algorithm, bc_strength, sets=None):
    """The stage's training config with the command's overrides: the named options first, then each --set."""
    from vrdemo.policies.config import load_train_config

    named = option_overrides(
        {
            "--steps": ("max_steps", steps),
            "--envs": ("num_envs", envs),
            "--seed": ("seed", seed),
            "--algorithm": ("algorithm", algorithm),
            "--bc-strength": ("bc.strength", bc_strength),
        }
    )
    return load_train_config(stage, config, named + parse_sets(sets))


CORRECTIONS_HELP = (
    "A corrections dataset (episodes a policy drove, the operator taking over: vrdemo record --policy, "
    "then ingest); its operator frames join the demonstrations (weight: --set corrections.weight=N). Repeatable."
)
PARENT_HELP = (
    "Start from this policy (policies/<stage>/vN or its .pt: usually the one corrected) instead of a fresh "
    "network; with --corrections and no --dataset, its demonstrations are the ones aggregated."
)


def _policy_path(stage: str, parent: Optional[Path]) -> Optional[Path]:
    return parent / f"{stage}.pt" if parent is not None and parent.is_dir() else parent


def _run_training(cfg, dataset, skill, resume, run_name, corrections=None, parent=None) -> None:
    from vrdemo.policies.run import train_stage
    from vrdemo.progress import status_bar

    try:
        with status_bar("training", cfg.max_steps, unit="steps") as update:
            done = 0

            def progress(n: int, row: dict) -> None:
                nonlocal done
                done += n
                gail = f"  gail reward {row['reward/gail']:.4f}" if "reward/gail" in row else ""
                update(
                    done,
                    f"mean reward (= success) {row['env/success_recent']:.2f}{gail}  episodes {int(row['env/episodes']):,}",
                )

            report = train_stage(
                cfg,
                dataset=dataset,
                skill=skill,
                resume=resume,
                progress=progress,
                run_name=run_name,
                corrections=list(corrections or []),
                parent=_policy_path(cfg.stage, parent),
            )
    except (ConfigError,) + dataset_errors() as exc:
        fail(str(exc))
    if report.reused:
        console.print(
            f"[bold]{report.version}[/] was trained with this config, data, skill and code already: {report.eval_success:.1%} success; nothing trained"
        )
        return
    if report.pretrain:
        p = report.pretrain
        console.print(
            f"BC pretraining: action accuracy {p.get('pretrain/train_accuracy', 0):.1%} on {p.get('pretrain/episodes')} demo episodes, "
            f"{p.get('pretrain/val_accuracy', float('nan')):.1%} on {p.get('pretrain/val_episodes')} held out"
        )
    groups = ", ".join(f"{k} {v:.1%}" for k, v in report.eval_by_group.items())
    trained = (
        f"after {report.steps:,} steps in {report.wall_s / 60:.1f} min"
        if report.steps
        else "after BC pretraining only (no RL steps)"
    )
    console.print(f"evaluation: {report.eval_success:.1%} success ({groups}) {trained}")
    for line in _advice(cfg, report):
        console.print(f"[yellow]{line}[/]")
    console.print(
        f"wrote [bold]{report.version}[/] (run log and checkpoint: {report.run_dir}; tensorboard --logdir {report.run_dir / 'tensorboard'})"
    )


def train_command(
    stage: Stage = typer.Option("hand", help="Stage to train (hand; the lift stage is `vrdemo finetune`)."),
    dataset: Optional[Path] = typer.Option(
        None, help="Demonstrations (default: the stage's newest dataset version)."
    ),
    config: Optional[Path] = typer.Option(
        None, help="Training config YAML (default: policies/<stage>.yaml)."
    ),
    steps: Optional[int] = typer.Option(
        None, help="Environment steps (overrides max_steps); 0: BC pretraining only."
    ),
    envs: Optional[int] = typer.Option(None, help="Batched environments (overrides num_envs)."),
    seed: Optional[int] = typer.Option(None, help="Seed (overrides the config's)."),
    algorithm: Optional[str] = typer.Option(None, help="ppo, ppo+bc, ppo+gail or ppo+gail+bc."),
    bc_strength: Optional[float] = typer.Option(
        None, help="BC strength during PPO (the paper's ablation: 0.1, 0.2, 0.3)."
    ),
    resume: Optional[str] = typer.Option(
        None, help="Continue a killed run: its folder under runs/, or 'last'."
    ),
    run: Optional[str] = typer.Option(
        None, help="Name of the run folder (default: algorithm, seed and time)."
    ),
    corrections: Optional[list[Path]] = typer.Option(None, "--corrections", help=CORRECTIONS_HELP),
    parent: Optional[Path] = typer.Option(None, help=PARENT_HELP),
    set_: Optional[list[str]] = typer.Option(None, "--set", help=SET_HELP),
) -> None:
    """BC pretraining, then PPO + GAIL + annealed BC; writes policies/<stage>/vN/ with <stage>.pt."""
    try:
        cfg = train_config(stage, config, steps, envs, seed, algorithm, bc_strength, set_)
    except ConfigError as exc:
        fail(str(exc))
    _run_training(cfg, dataset, None, resume, run, corrections, parent)


def finetune_command(
    skill: Path = typer.Option(..., help="The hand skill: policies/hand/vN/hand.pt."),
    stage: Stage = typer.Option("lift", help="Stage to train (lift)."),
    dataset: Optional[Path] = typer.Option(
        None, help="Demonstrations (default: the stage's newest dataset version)."
    ),
    config: Optional[Path] = typer.Option(None, help="Training config YAML (default: policies/lift.yaml)."),
    steps: Optional[int] = typer.Option(
        None, help="Environment steps (overrides max_steps); 0: BC pretraining only."
    ),
    envs: Optional[int] = typer.Option(None, help="Batched environments (overrides num_envs)."),
    seed: Optional[int] = typer.Option(None, help="Seed (overrides the config's)."),
    algorithm: Optional[str] = typer.Option(None, help="ppo, ppo+bc, ppo+gail or ppo+gail+bc."),
    bc_strength: Optional[float] = typer.Option(None, help="BC strength during PPO."),
    resume: Optional[str] = typer.Option(
        None, help="Continue a killed run: its folder under runs/, or 'last'."
    ),
    run: Optional[str] = typer.Option(None, help="Name of the run folder."),
    corrections: Optional[list[Path]] = typer.Option(None, "--corrections", help=CORRECTIONS_HELP),
    parent: Optional[Path] = typer.Option(None, help=PARENT_HELP),
    set_: Optional[list[str]] = typer.Option(None, "--set", help=SET_HELP),
) -> None:
    """Train the lift stage with a frozen hand skill in the env's skill slot."""
    from vrdemo.envs import stages

    spec = stages.get(stage)
    if not spec.uses_skill:
        with_skill = [name for name in stages.names() if stages.get(name).uses_skill]
        fail(
            f"finetune trains a stage that runs another stage's policy as its skill ({', '.join(with_skill)}); "
            f"{stage} runs none: use `vrdemo train --stage {stage}`"
        )
    try:
        from vrdemo.policies.checkpoint import load_policy

        load_policy(
            skill, stage=spec.skill_stage
        )  # a wrong or foreign file fails here, before anything starts
        cfg = train_config(stage, config, steps, envs, seed, algorithm, bc_strength, set_)
    except ConfigError as exc:
        fail(str(exc))
    _run_training(cfg, dataset, skill, resume, run, corrections, parent)


def _advice(cfg, report) -> list[str]:
    """What the run's diagnostics suggest trying, when it did not learn (vrdemo.policies.diagnostics.advice)."""
    import json

    from vrdemo.policies.diagnostics import advice

    metrics = report.version / "metrics.json"
    history = json.loads(metrics.read_text()).get("history", []) if metrics.exists() else []
    return advice(cfg, history, report.eval_success)

"""A whole training run: demos, trainer, checkpoints, evaluation, and the new policy version.

`runs/<stage>/<run>/` holds what a run writes while it trains (TensorBoard
events, `checkpoint.pt` for --resume); when it finishes, `policies/<stage>/vN/`
is built aside and renamed into place with the policy file (`hand.pt` /
`lift.pt`), the resolved config, the metrics and curves, and a manifest naming
the dataset (path and fingerprint) and, for the lift stage, the skill file's
sha256 as a parent.
"""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

import vrdemo
from vrdemo.config import ConfigError, to_dict
from vrdemo.envs import stages
from vrdemo.paths import dataset_store, policy_store, store_root
from vrdemo.policies.checkpoint import save_policy
from vrdemo.policies.config import TrainConfig, saved_train_config
from vrdemo.policies.demos import aggregate, load_demos
from vrdemo.policies.episodes import evaluate
from vrdemo.policies.trainer import Trainer
from vrdemo.store.manifest import Manifest, fingerprint_of, publish
from vrdemo.store.versions import find_fingerprint, versions

EVAL_SEED = 1241  # the first of the paper's test seeds


@dataclass
class RunReport:
    version: Path
    run_dir: Path
    steps: int
    wall_s: float
    pretrain: dict
    eval_success: float
    eval_by_group: dict
    reused: bool = False
    check: list[dict] | None = None  # the post-training check's episodes (seed EVAL_SEED); None when reused


class UnfinishedRun(ConfigError):
    """A new run was asked for in a folder that holds a killed run's checkpoint (continue it with resume=run_dir)."""

    def __init__(self, message: str, run_dir: Path):
        super().__init__(message)
        self.run_dir = run_dir


def latest_dataset(stage: str) -> Path:
    found = versions(dataset_store(stage))
    if not found:
        raise ConfigError(
            f"no {stage}-stage dataset in {dataset_store(stage)}; run `vrdemo ingest datasets/samples/{stage}` first, or pass --dataset"
        )
    return found[-1]


def runs_root(stage: str) -> Path:
    return store_root() / "runs" / stage


def resolve_run(stage: str, resume: str) -> Path:
    if resume == "last":
        root = runs_root(stage)
        candidates = (
            sorted(
                (p for p in root.iterdir() if (p / "checkpoint.pt").is_file()),
                key=lambda p: p.stat().st_mtime,
            )
            if root.is_dir()
            else []
        )
        if not candidates:
            raise ConfigError(f"no {stage}-stage run with a checkpoint under {root} to resume")
        return candidates[-1]
    path = Path(resume)
    if not (path / "checkpoint.pt").is_file():
        raise ConfigError(f"{path}: no checkpoint.pt to resume from")
    return path


def saved_run(run_dir: Path) -> dict:
    """A run folder's config.yaml: {train: the config, dataset: path or None, skill: path or None}.
    safe_load builds no objects: a tag (`!!python/object`) is refused, as is any other shape."""
    path = run_dir / "config.yaml"
    if not path.is_file():
        raise ConfigError(f"{path}: missing; the run cannot be resumed without the config it began with")
    try:
        saved = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: not a run's config ({' '.join(str(exc).split())})") from None
    if not isinstance(saved, dict) or not isinstance(saved.get("train"), dict):
        raise ConfigError(f"{path}: not a run's config (a mapping with its train: section)")
    for key in ("dataset", "skill", "parent"):
        if saved.get(key) is not None and not isinstance(saved[key], str):
            raise ConfigError(f"{path}: {key}: expected a path, got {saved[key]!r}")
    listed = saved.get("corrections") or []
    if not isinstance(listed, list) or not all(isinstance(c, str) for c in listed):
        raise ConfigError(f"{path}: corrections: expected a list of paths, got {listed!r}")
    return saved


def _groups(outcomes: list[dict], key: str) -> dict:
    out = {}
    for value in sorted({o[key] for o in outcomes}):
        rows = [o["success"] for o in outcomes if o[key] == value]
        out[value] = float(np.mean(rows))
    return out


def train_stage(
    config: TrainConfig,
    dataset: str | Path | None = None,
    skill: str | Path | None = None,
    resume: str | None = None,
    progress=None,
    run_name: str | None = None,
    threads: int | None = None,
    corrections: list[Path] | tuple = (),
    parent: Path | None = None,
) -> RunReport:
    """`threads`: MuJoCo threads of the training and evaluation envs (default: all cores; results do not depend on it).

    `corrections`: datasets of episodes a policy drove with the operator taking over (vrdemo record
    --policy); their operator frames join the demonstrations (demos.aggregate, weighted by
    config.corrections.weight). `parent`: a policy file (the one corrected) the network starts from
    instead of its initialisation; BC pretraining and RL then go on from it."""
    stage = config.stage
    spec = stages.get(stage)
    key = spec.group_key
    if spec.uses_skill and skill is None:
        raise ConfigError(
            f"the {stage} stage needs a {spec.skill_stage} skill: --skill policies/{spec.skill_stage}/vN/{spec.skill_stage}.pt"
        )
    if resume:
        run_dir = resolve_run(stage, resume)
        saved = saved_run(run_dir)
        # Read through the dataclass: a field the run's config.yaml lacks takes the value it had when the run began.
        if to_dict(saved_train_config(saved["train"], str(run_dir / "config.yaml"))) != to_dict(config):
            raise ConfigError(
                f"{run_dir}: it was started with another config; resume it with the same options (see its config.yaml)"
            )
        dataset = Path(saved["dataset"]) if saved.get("dataset") else None
        skill = Path(saved["skill"]) if saved.get("skill") else None
        corrections = [Path(c) for c in saved.get("corrections") or []]
        parent = Path(saved["parent"]) if saved.get("parent") else None
    else:
        if dataset is None and corrections:
            # HG-DAgger aggregates with what the parent learned from, never the newest version (a corrections set itself)
            dataset = _parent_dataset(parent) if parent is not None else None
            if dataset is None:
                raise ConfigError(
                    "--corrections: name the demonstrations they join with --dataset (or a --parent whose dataset is there)"
                )
        dataset = (
            Path(dataset)
            if dataset
            else (latest_dataset(stage) if config.algorithm != "ppo" or config.pretrain.epochs > 0 else None)
        )
        run_dir = runs_root(stage) / (
            run_name
            or f"{config.algorithm.replace('+', '-')}-seed{config.seed}-{time.strftime('%Y%m%d-%H%M%S')}"
        )
    demos = load_demos(dataset, stage) if dataset else None
    if dataset is not None and any(Path(c).resolve() == Path(dataset).resolve() for c in corrections):
        raise ConfigError(f"{dataset}: given as the demonstrations and as corrections; name each once")
    corrected = [
        load_demos(c, stage, operator_only=True, successful_only=config.corrections.successful_only)
        for c in corrections
    ]
    if corrected:
        if demos is None:
            raise ConfigError("--corrections are aggregated with demonstrations: pass --dataset too")
        demos = aggregate(demos, corrected, config.corrections.weight)
    parent_net, parent_sha = _parent_network(parent, config) if parent is not None else (None, None)
    skill_sha = None
    if skill is not None:
        from vrdemo.policies.skill import file_sha256

        skill_sha = file_sha256(skill)
    # Training is deterministic (tested by --resume): the same config, data, skill and code
    # find the version they made before instead of training it again.
    fingerprint = fingerprint_of(
        {
            "config": to_dict(config),
            "dataset": demos.fingerprint if demos else None,
            "skill": skill_sha,
            "parent": parent_sha,
            "code": vrdemo.code_revision(),
        }
    )
    existing = find_fingerprint(policy_store(stage), fingerprint) if not resume else None
    if existing is not None:
        metrics = json.loads((existing / "metrics.json").read_text())
        return RunReport(
            existing,
            run_dir,
            metrics["steps"],
            metrics["wall_s"],
            metrics["pretrain"],
            metrics["eval"]["success"],
            metrics["eval"].get(f"by_{key}", {}),
            reused=True,
        )
    if not resume:
        if (run_dir / "checkpoint.pt").is_file():
            raise UnfinishedRun(
                f"{run_dir} holds an unfinished run; continue it with --resume {run_dir} (or pick another --run name)",
                run_dir,
            )
        shutil.rmtree(run_dir, ignore_errors=True)  # a run that died before its first checkpoint
        run_dir.mkdir(parents=True)
        (run_dir / "config.yaml").write_text(
            yaml.safe_dump(
                {
                    "train": to_dict(config),
                    "dataset": str(dataset) if dataset else None,
                    "skill": str(skill) if skill else None,
                    "corrections": [str(c) for c in corrections],
                    "parent": str(parent) if parent else None,
                },
                sort_keys=False,
            )
        )
    slot_skill = eval_skill = None
    if spec.uses_skill:
        from vrdemo.policies.skill import PolicySkill

        assert skill is not None  # required above; a resumed run reads it back from its config.yaml
        slot_skill = PolicySkill(skill, config.num_envs, seed=config.seed)
        eval_skill = PolicySkill(skill, 50, seed=EVAL_SEED)
    trainer = Trainer(config, demos, skill=slot_skill, log_dir=run_dir / "tensorboard", nthread=threads)
    try:
        if resume:
            trainer.load(run_dir / "checkpoint.pt")
        else:
            if parent_net is not None:
                trainer.net.load_state_dict(parent_net.state_dict())
            trainer.pretrain()
        trainer.train(checkpoint=run_dir / "checkpoint.pt", progress=progress)
        trainer.save(run_dir / "checkpoint.pt")
        outcomes = evaluate(
            trainer.net, stage, config.eval_episodes, EVAL_SEED, skill=eval_skill, nthread=threads
        )
    finally:
        trainer.close()
    success = float(np.mean([o["success"] for o in outcomes]))
    groups = _groups(outcomes, key)
    metrics = {
        "pretrain": trainer.pretrain_report,
        "history": trainer.state.history,
        "steps": trainer.state.steps,
        "wall_s": trainer.state.wall,
        "eval": {"seed": EVAL_SEED, "episodes": len(outcomes), "success": success, f"by_{key}": groups},
    }
    metrics["eval"].update(spec.rates(outcomes))
    meta = {
        "fingerprint": fingerprint,
        "algorithm": config.algorithm,
        "steps": trainer.state.steps,
        "dataset": str(dataset) if dataset else None,
        "dataset_fingerprint": demos.fingerprint if demos else None,
        "skill": str(skill) if skill else None,
        "skill_sha256": slot_skill.sha256 if slot_skill else None,
        "corrections": [str(c) for c in corrections],
        "corrections_fingerprints": [c.fingerprint for c in corrected],
        "parent_policy": str(parent) if parent else None,
        "parent_sha256": parent_sha,
        "code_version": vrdemo.code_revision(),
        "config": to_dict(config),
        "eval_success": success,
    }
    summary = f"{config.algorithm}, {trainer.state.steps:,} steps, {trainer.state.wall / 60:.1f} min: {success:.1%} success ({len(outcomes)} episodes, seed {EVAL_SEED})"
    parents = [(p, f) for p, f in ((meta["dataset"], meta["dataset_fingerprint"]),) if p]
    parents += list(zip(meta["corrections"], meta["corrections_fingerprints"]))
    parents += [
        (p, f) for p, f in ((meta["skill"], meta["skill_sha256"]), (meta["parent_policy"], parent_sha)) if p
    ]
    manifest = Manifest(
        operation="train",
        fingerprint=fingerprint,
        stage=stage,
        parameters=meta["config"],
        code_version=meta["code_version"],
        parents=[p for p, _ in parents],
        parent_fingerprints=[f for _, f in parents],
        summary=summary,
        details={k: v for k, v in meta.items() if k not in ("fingerprint", "config", "code_version")}
        | {"run": str(run_dir)},
    )

    def write_files(folder: Path) -> None:
        folder.mkdir(parents=True)
        save_policy(folder / f"{stage}.pt", trainer.net, stage, trainer.env.obs_dim, meta)
        (folder / "config.yaml").write_text(yaml.safe_dump(to_dict(config), sort_keys=False))
        (folder / "metrics.json").write_text(json.dumps(metrics, indent=1))
        if (run_dir / "tensorboard").is_dir():
            shutil.copytree(run_dir / "tensorboard", folder / "tensorboard")
        _curve(metrics, folder / "training_curve.png", config)

    # Not `derive`: the store's lock is not held while training, so runs of one stage train at once
    # (each publish takes the next free vN).
    version = publish(policy_store(stage), manifest, write_files)
    return RunReport(
        version,
        run_dir,
        trainer.state.steps,
        trainer.state.wall,
        trainer.pretrain_report,
        success,
        groups,
        check=outcomes,
    )


def _parent_dataset(parent: Path) -> Path | None:
    from vrdemo.policies.checkpoint import load_policy

    _, meta = load_policy(parent)
    named = meta.get("dataset")
    return Path(named) if isinstance(named, str) and Path(named).is_dir() else None


def _parent_network(parent: Path, config: TrainConfig):
    """The parent policy's network and its file's sha256; refused unless it is this stage's and
    built as this run's network is (its weights are copied in)."""
    from vrdemo.policies.checkpoint import load_policy
    from vrdemo.policies.skill import file_sha256

    net, _ = load_policy(parent, stage=config.stage)
    if to_dict(net.config) != to_dict(config.network):
        raise ConfigError(
            f"{parent}: its network ({to_dict(net.config)}) is not the one this run builds "
            f"({to_dict(config.network)}); train from it with the config it was trained with"
        )
    return net, file_sha256(parent)


def _curve(metrics: dict, path: Path, config: TrainConfig) -> None:
    """Success of recent training episodes against steps (the paper's Fig. 5 / 7 style)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    history = metrics["history"]
    if not history:
        return
    steps = [h["steps"] for h in history]
    fig, ax = plt.subplots(figsize=(6, 3.2), dpi=110)
    ax.plot(
        steps, [h.get("env/success_recent", 0) for h in history], label="success (last 200 training episodes)"
    )
    if any("schedule/bc_strength" in h for h in history):
        ax.plot(
            steps,
            [h.get("schedule/bc_strength", 0) / max(config.bc.strength, 1e-9) for h in history],
            ":",
            label="BC strength (relative)",
        )
    ax.set_xlabel("environment steps")
    ax.set_ylim(0, 1.02)
    ax.set_title(f"{config.stage} stage, {config.algorithm}", fontsize=10)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)

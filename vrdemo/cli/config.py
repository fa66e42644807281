"""`vrdemo config`: the effective typed config of a command (file, stage defaults, --set), and docs/config.md."""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Literal, Optional, TypeAlias

import typer

from vrdemo.cli.common import SET_HELP, ConfigError, Stage, fail, parse_sets

# kind -> (class, what reads it); the order of docs/config.md
CONFIGS = {
    "train": (
        "vrdemo.policies.config:TrainConfig",
        "`vrdemo train` / `finetune --config` (default: the stage's `policies/<stage>.yaml`), `experiment sweep`'s base",
    ),
    "ingest": (
        "vrdemo.ingest.pipeline:IngestConfig",
        "`vrdemo ingest --config` and `vrdemo record --config` (e.g. `datasets/ingest.yaml`)",
    ),
    "augment": ("vrdemo.augment:AugmentConfig", "`vrdemo augment --config`"),
    "env": (
        None,
        "the stage's env (`--stage`): the `hand_env` / `lift_env` sections of an ingest config; evaluation and training use the defaults",
    ),
    "sweep": ("vrdemo.evaluation.experiment_sweep:SweepConfig", "`vrdemo experiment sweep GRID.yaml`"),
    "record": ("vrdemo.record.config:RecordConfig", "`vrdemo record` (built from its options)"),
    "quality": ("vrdemo.dataset.quality:QualityConfig", "`vrdemo quality` (its defaults)"),
}
Kind: TypeAlias = Literal[tuple(CONFIGS)]  # type: ignore[valid-type]


def config_class(kind: str, stage: str | None = None) -> type:
    from vrdemo.envs import stages

    target = CONFIGS[kind][0]
    if target is None:
        return stages.get(stage or stages.names()[0]).sim_config
    module, name = target.split(":")
    return getattr(importlib.import_module(module), name)


def effective_config(kind: str, file: Optional[Path], stage: Optional[str], sets: list[tuple]):
    """What the command would run with: FILE (or the stage's default / the class's defaults), then each --set."""
    from vrdemo.config import load_config

    if kind == "train":
        from vrdemo.envs import stages
        from vrdemo.policies.config import load_train_config

        if file is not None:  # the file says its stage; --stage, if given, must agree
            from vrdemo.config import load_yaml

            stage = stage or load_yaml(config_class("train"), file).stage
        return load_train_config(stage or stages.names()[0], file, sets)
    if stage is not None and kind != "env":
        raise ConfigError(f"--stage applies to the train and env configs, not {kind}")
    return load_config(config_class(kind, stage), file, sets)


def reference_page() -> str:
    """docs/config.md: every config class's keys, defaults and meanings, from the dataclasses' field docs."""
    from vrdemo.config import reference_markdown
    from vrdemo.envs import stages

    parts = [
        "# Configs",
        "",
        "Every config in vrdemo is a dataclass loaded from YAML; unknown keys and bad values are errors naming the file and the key.",
        "This page is generated from the dataclasses' field docs (`vrdemo config --reference > docs/config.md`; a test keeps it in sync).",
        "",
        "- `vrdemo config --show [--stage S | FILE] [--kind K] [--set KEY=VALUE ...]` prints the effective config as YAML:",
        "  FILE (or the stage's default, or the defaults) with the overrides applied.",
        "- `--set KEY=VALUE` (repeatable; also `--set A=1 B=2`) overrides one key of the config a command loads:",
        "  `vrdemo train`, `finetune`, `ingest`, `augment`, `record` (its ingest config) and `eval` (the stage's env config). KEY is dotted (`ppo.learning_rate`); VALUE is parsed by the",
        "  key's type (`3e-4` a number, `false` a bool, `[cube, sphere]` a list, `null` for an optional key). Each override is",
        "  checked as it is applied, in the order given, so an unknown key, a bad value or an invalid result (`ppo.batch_size`",
        "  above `ppo.buffer_size`) stops the command with exit 2 and names the key. The commands' own options",
        "  (`--steps`, `--envs`, `--seed`, `--algorithm`, `--bc-strength`; `augment`'s `--seed`, `--per-demo`, `--total`) are",
        "  overrides of the same kind, applied before the `--set` ones.",
        "",
    ]
    for kind, (_, used_by) in CONFIGS.items():
        classes = (
            [stages.get(name).sim_config for name in stages.names()]
            if kind == "env"
            else [config_class(kind)]
        )
        for cls in dict.fromkeys(classes):
            title = f"`{kind}`" + (f" ({cls.__name__})" if kind == "env" else "")
            doc = (
                (cls.__doc__ or "").strip().splitlines()[0]
                if cls.__doc__ and not cls.__doc__.startswith(cls.__name__ + "(")
                else ""
            )
            parts += [
                f"## {title}: `{cls.__module__}.{cls.__name__}`",
                "",
                f"Read by {used_by}." + (f" {doc}" if doc else ""),
                "",
                reference_markdown(cls),
                "",
            ]
    return "\n".join(parts)


def config_command(
    file: Optional[Path] = typer.Argument(
        None, help="A config YAML (default: the stage's, or the defaults)."
    ),
    show: bool = typer.Option(
        False,
        "--show",
        help="Print the effective config as YAML: FILE or the stage's default, with the overrides.",
    ),
    stage: Optional[Stage] = typer.Option(
        None,
        help="The stage whose default config to show (train: policies/<stage>.yaml; env: its env config).",
    ),
    kind: Kind = typer.Option("train", help="Which config: " + ", ".join(CONFIGS) + "."),
    set_: Optional[list[str]] = typer.Option(None, "--set", help=SET_HELP),
    reference: bool = typer.Option(
        False, "--reference", help="Print docs/config.md: every config's keys, defaults and meanings."
    ),
) -> None:
    """The typed configs: the effective one a command would run with (--show), or the reference of every key (--reference)."""
    import yaml

    from vrdemo.config import to_dict

    if reference:
        print(reference_page(), end="")
        return
    if not show:
        fail("give --show (the effective config) or --reference (every key); see vrdemo config --help")
    try:
        cfg = effective_config(kind, file, stage, parse_sets(set_))
    except ConfigError as exc:
        fail(str(exc))
    source = file or (stages_default(kind, stage) or "the defaults")
    sets = " ".join(f"--set {item}" for item in set_ or [])
    print(f"# {type(cfg).__name__} from {source}" + (f" with {sets}" if sets else ""))
    print(yaml.safe_dump(to_dict(cfg), sort_keys=False, default_flow_style=None, width=120), end="")


def stages_default(kind: str, stage: Optional[str]) -> Optional[str]:
    """The file a kind's config comes from when none is given (train: the stage's policies/<stage>.yaml)."""
    from vrdemo.envs import stages

    if kind != "train":
        return None
    path = stages.get(stage or stages.names()[0]).train_config
    return str(path) if path.is_file() else None

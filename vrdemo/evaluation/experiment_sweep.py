"""`vrdemo experiment sweep GRID.yaml`: any training config keys x values x training seeds, either stage.

A grid file (docs/experiments.md) names the stage, the config the grid changes, and
`grid:`, a mapping of training config keys (dotted, as in docs/training.md:
`ppo.learning_rate`, `bc.strength`, `max_steps`) to lists of values. Every
combination of values is a grid point; each point is trained with `train_seeds`
seeds and tested with the paper's protocol. The grid is checked whole before
anything runs: an unknown key, an empty list of values or a value of the wrong type
is refused with the file and the key named. `variants:` names sets of changes to the
base (an ablation: one change at a time); each variant is a grid point of its own,
crossed with `grid:` when both are given.
"""

from __future__ import annotations

import copy
import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vrdemo.config import ConfigError, close_keys, describe, field, load_yaml, to_dict, value_at, with_values
from vrdemo.envs import stages
from vrdemo.evaluation.experiment import (
    Outcome,
    Row,
    Trial,
    curves,
    failures_text,
    per_seed_text,
    pm,
    run_experiment,
    spread_note,
)
from vrdemo.evaluation.protocol import PAPER_SEEDS
from vrdemo.paths import store_root
from vrdemo.policies.config import TrainConfig
from vrdemo.policies.run import latest_dataset

NOT_IN_GRID = {
    "stage": "the grid file's own `stage:` sets it",
    "seed": "use `train_seeds:` (seeds base seed, +1, ...)",
}


@dataclass
class SweepConfig:
    """A grid file (docs/experiments.md)."""

    stage: str = field(stages.HAND.name, doc="hand or lift.")
    base: str | None = field(
        None,
        doc="Training config YAML the grid changes (default: policies/<stage>.yaml); relative paths are relative to the grid file.",
    )
    dataset: str | None = field(
        None, doc="Demonstrations (default: the stage's newest dataset version in the store)."
    )
    skill: str | None = field(
        None, doc="Lift stage: the hand skill, policies/hand/vN/hand.pt (required there)."
    )
    train_seeds: int = field(1, doc="Training seeds per grid point: the base config's seed, seed + 1, ...")
    episodes: int = field(200, doc="Test episodes per test seed (the paper: 200).")
    eval_seeds: list[int] = field(
        factory=lambda: list(PAPER_SEEDS), doc="Test seeds (the paper's 1241, 824, 3567)."
    )
    grid: dict[str, Any] = field(
        factory=dict,
        doc="Training config keys (dotted, e.g. ppo.learning_rate) to lists of values; every combination is a grid point.",
    )
    variants: dict[str, Any] = field(
        factory=dict,
        doc="Named sets of changes to the base ({name: {dotted key: value}}, {} for the base itself): one grid point each, crossed with grid when both are given; an ablation is one variant per change.",
    )

    def validate(self) -> None:
        if self.stage not in stages.names():
            raise ConfigError(f"stage must be one of {', '.join(stages.names())}, got {self.stage!r}")
        if self.train_seeds < 1 or self.episodes < 1 or not self.eval_seeds:
            raise ConfigError("train_seeds and episodes must be at least 1, eval_seeds not empty")
        if not self.grid and not self.variants:
            raise ConfigError(
                "grid: no keys and no variants; give a training config key with a list of values, or variants"
            )
        spec = stages.get(self.stage)
        if spec.uses_skill and not self.skill:
            raise ConfigError(
                f"a {self.stage}-stage sweep needs `skill:` (policies/{spec.skill_stage}/vN/{spec.skill_stage}.pt)"
            )


def config_keys() -> list[str]:
    return [key for key, _, _ in describe(TrainConfig)]


def _check_key(key: str, where: str) -> None:
    known = config_keys()
    if key in NOT_IN_GRID:
        raise ConfigError(f"{where} {key!r} cannot be swept here: {NOT_IN_GRID[key]}")
    if key not in known:
        near = close_keys(key, known)
        hint = (
            f"; did you mean {', '.join(near)}?"
            if near
            else f"; the keys (vrdemo/policies/config.py): {', '.join(known)}"
        )
        raise ConfigError(f"{where} {key!r} is not a training config key{hint}")


def check_variants(variants: dict[str, Any], base: TrainConfig, where: str) -> None:
    """Refuse a variant that is not a mapping, or one with an unknown key or a value of the wrong type."""
    for name, changes in variants.items():
        if changes is None:
            continue
        if not isinstance(changes, dict):
            raise ConfigError(
                f"{where}: variant {name!r}: expected a mapping of config keys to values, got {changes!r}"
            )
        for key in changes:
            _check_key(key, f"{where}: variant {name!r}: key")
        try:
            with_values(base, changes)
        except ConfigError as exc:
            raise ConfigError(f"{where}: variant {name!r}: {exc}") from None


def check_grid(grid: dict[str, Any], base: TrainConfig, where: str) -> None:
    """Refuse an unknown key, an empty list of values or a value of the wrong type, naming the key."""
    for key, values in grid.items():
        _check_key(key, f"{where}: grid key")
        if not isinstance(values, list):
            raise ConfigError(f"{where}: grid key {key!r}: expected a list of values, got {values!r}")
        if not values:
            raise ConfigError(f"{where}: grid key {key!r} has no values")
        twice = [v for i, v in enumerate(values) if v in values[:i]]
        if twice:
            raise ConfigError(f"{where}: grid key {key!r}: the value {twice[0]!r} is given twice")
        for value in values:
            try:
                with_values(base, {key: value})
            except ConfigError as exc:
                raise ConfigError(f"{where}: grid key {key!r}, value {value!r}: {exc}") from None


def grid_points(
    grid: dict[str, list], base: TrainConfig, where: str, variants: dict[str, Any] | None = None
) -> list[tuple[str, TrainConfig]]:
    """(label, config) of every variant x combination, in the grid file's order."""
    points = []
    keys = list(grid)
    unnamed: dict[str | None, Any] = {None: None}  # no variants: the base config's grid, unnamed
    for name, changes in (variants or unnamed).items():
        for values in itertools.product(*(grid[k] for k in keys)):
            label = _point_label(name, keys, values)
            try:
                points.append((label, with_values(base, {**(changes or {}), **dict(zip(keys, values))})))
            except (
                ConfigError
            ) as exc:  # each value was fine alone, this combination is not (batch_size > buffer_size, say)
                raise ConfigError(f"{where}: grid point {label}: {exc}") from None
    return points


def load_sweep(path: Path) -> tuple[SweepConfig, TrainConfig]:
    sweep = load_yaml(SweepConfig, path)
    base_path = Path(sweep.base) if sweep.base else stages.get(sweep.stage).train_config
    if not base_path.is_absolute() and sweep.base:
        base_path = path.parent / base_path
    base = (
        load_yaml(TrainConfig, base_path)
        if base_path.is_file() or sweep.base
        else TrainConfig(stage=sweep.stage)
    )
    if base.stage != sweep.stage:
        raise ConfigError(
            f"{path}: base {base_path} is a {base.stage}-stage config, the sweep's stage is {sweep.stage}"
        )
    check_variants(sweep.variants, base, str(path))
    check_grid(sweep.grid, base, str(path))
    return sweep, base


def sweep_trials(path: Path, name: str | None = None) -> tuple[SweepConfig, list[Trial]]:
    """Every grid point x training seed of the grid file, checked whole before anything runs."""
    sweep, base = load_sweep(path)
    name = name or path.stem
    dataset = sweep.dataset or str(latest_dataset(sweep.stage))
    trials = []
    for label, cfg in grid_points(sweep.grid, base, str(path), sweep.variants):
        for offset in range(sweep.train_seeds):
            seeded = copy.deepcopy(cfg)
            seeded.seed = base.seed + offset
            trials.append(
                Trial(name, label, seeded, dataset, sweep.skill, sweep.episodes, tuple(sweep.eval_seeds))
            )
    return sweep, trials


def run_sweep(
    path: Path, out: Path, runner=None, store: Path | None = None, on_status=None
) -> tuple[list[Outcome], list[Row]]:
    """Run the grid (default: on an embedded local Ray); write sweep.md, sweep.json and sweep_curves.png under `out`."""
    from vrdemo.evaluation.experiment_ray import RayRunner

    sweep, trials = sweep_trials(path)
    store = Path(store or store_root()).resolve()
    out.mkdir(parents=True, exist_ok=True)
    outcomes, rows = run_experiment(
        path.stem, trials, store, runner or RayRunner(), out / "sweep.json", on_status
    )
    (out / "sweep.md").write_text(markdown(path, sweep, outcomes, rows) + failures_text(outcomes))
    curves(rows, out / "sweep_curves.png", f"{sweep.stage} stage: {path.name}")
    return outcomes, rows


def markdown(path: Path, sweep: SweepConfig, outcomes: list[Outcome], rows: list[Row]) -> str:
    keys = list(sweep.grid)
    named = bool(sweep.variants)
    group_keys = sorted({g for r in rows for g in r.groups})
    extra_keys = sorted({g for r in rows for g in r.extra})
    by_seed = sweep.train_seeds > 1
    head = (
        (["variant", "changes"] if named else [])
        + keys
        + ["all"]
        + group_keys
        + extra_keys
        + (["per training seed"] if by_seed else [])
        + ["minutes", "versions"]
    )
    lines = [
        f"Sweep `{path.name}`, {sweep.stage} stage, {sweep.episodes} episodes per test seed ({spread_note(outcomes)})",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    config_of = {o.trial.group: o.trial.config for o in outcomes}
    variant_of = {label: name for label, name in _variant_labels(sweep)}
    for r in rows:
        cfg = config_of[r.group]
        cells = []
        if named:
            name = variant_of.get(r.group, r.group)
            changes = sweep.variants.get(name) or {}
            cells += [name, ", ".join(f"{k}={v}" for k, v in changes.items()) or "(the base)"]
        cells += (
            [str(to_dict(value_at(cfg, k))) for k in keys]
            + [pm(r.overall)]
            + [pm(r.groups.get(g)) for g in group_keys]
        )
        cells += [pm(r.extra.get(g)) for g in extra_keys]
        if by_seed:
            cells.append(per_seed_text(r) + (f" ({r.failed} failed)" if r.failed else ""))
        cells += [f"{r.minutes:.1f}", ", ".join(f"`{v}`" for v in r.versions) or "—"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _point_label(name: str | None, keys: list[str], values: tuple) -> str:
    """A grid point's row: its variant's name (if any), then key=value of each grid key."""
    return ", ".join(([name] if name is not None else []) + [f"{k}={v}" for k, v in zip(keys, values)])


def _variant_labels(sweep: SweepConfig) -> list[tuple[str, str]]:
    """(row label, variant name) for every variant x grid combination."""
    keys = list(sweep.grid)
    return [
        (_point_label(name, keys, values), name)
        for name in sweep.variants
        for values in itertools.product(*(sweep.grid[k] for k in keys))
    ]

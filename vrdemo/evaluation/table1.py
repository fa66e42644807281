"""`vrdemo experiment table1`: the paper's ablation of the hand stage (Table I, Fig. 5).

Trains the six combinations (PPO, PPO+GAIL, PPO+BC 0.1, PPO+GAIL+BC 0.1/0.2/0.3),
PPO+GAIL+BC 0.1 without the LSTM and, as a baseline the paper does not give, BC
pretraining alone (no reinforcement learning), each with K training seeds, evaluates each
run with the paper's protocol, and writes a table in Table I's layout with the
paper's numbers beside ours (with K > 1: mean ± std over the training seeds, each
seed's figure beside), one JSON file with every trial, and the training curves as
one PNG. BC pretraining belongs to BC: the combinations without BC start from
scratch, as the paper's did. The runs are the trials of an experiment
(`experiment.py`), run on Ray (`experiment_ray.py`): as many at once as the cores
allow, each its own policy version, the finished ones skipped when it runs again.
"""

from __future__ import annotations

import copy
from pathlib import Path

from vrdemo.evaluation.experiment import Row, Trial, curves, failures_text, per_seed_text, pm, run_experiment
from vrdemo.evaluation.paper import TABLE1
from vrdemo.evaluation.protocol import PAPER_SEEDS
from vrdemo.paths import store_root
from vrdemo.policies.config import NetworkConfig, TrainConfig

BC_ONLY = "BC pretraining only"  # max_steps 0: what the demonstrations give before any RL
PAPER = {  # Table I's means (all, spheres, cubes, cylinders); None where the paper gives none
    name: (figure.overall[0], *(figure.groups.get(k, (None,))[0] for k in ("sphere", "cube", "cylinder")))
    for name, figure in TABLE1.items()
} | {BC_ONLY: (None, None, None, None)}
COMBINATIONS = [
    ("PPO+GAIL+BC (0.1)", "ppo+gail+bc", 0.1, True),
    ("PPO+BC (0.1)", "ppo+bc", 0.1, True),
    ("PPO+GAIL+BC (0.3)", "ppo+gail+bc", 0.3, True),
    ("PPO+GAIL+BC (0.2)", "ppo+gail+bc", 0.2, True),
    ("PPO+GAIL", "ppo+gail", 0.1, True),
    ("PPO", "ppo", 0.1, True),
    ("PPO+GAIL+BC (0.1), no LSTM", "ppo+gail+bc", 0.1, False),
    (BC_ONLY, "ppo+gail+bc", 0.1, True),
]


def combination_config(base: TrainConfig, algorithm: str, bc_strength: float, lstm: bool) -> TrainConfig:
    cfg = copy.deepcopy(base)  # nested configs too: each combination gets its own
    cfg.algorithm = algorithm
    cfg.bc.strength = bc_strength
    if not cfg.uses_bc:
        cfg.pretrain.epochs = 0
    if not lstm:
        cfg.network = NetworkConfig(
            hidden_units=cfg.network.hidden_units, num_layers=cfg.network.num_layers, lstm=False
        )
    cfg.validate()
    return cfg


def table1_trials(
    base: TrainConfig,
    dataset: Path,
    episodes: int = 200,
    seeds=PAPER_SEEDS,
    only: list[str] | None = None,
    train_seeds: int = 1,
) -> list[Trial]:
    """Every combination (or those in `only`) x training seeds base.seed, base.seed + 1, ..."""
    trials = []
    for name, algorithm, strength, lstm in COMBINATIONS:
        if only and name not in only:
            continue
        for offset in range(train_seeds):
            cfg = combination_config(base, algorithm, strength, lstm)
            cfg.seed = base.seed + offset
            if name == BC_ONLY:
                cfg.max_steps = 0
            trials.append(Trial("table1", name, cfg, str(dataset), None, episodes, tuple(seeds)))
    return trials


def run_table1(
    base: TrainConfig,
    dataset: Path,
    out: Path,
    episodes: int = 200,
    seeds=PAPER_SEEDS,
    on_status=None,
    only: list[str] | None = None,
    train_seeds: int = 1,
    runner=None,
    store: Path | None = None,
) -> list[Row]:
    """Run the trials (default: on an embedded local Ray) and write table1.md, table1.json and table1_curves.png."""
    from vrdemo.evaluation.experiment_ray import RayRunner

    trials = table1_trials(base, dataset, episodes, seeds, only, train_seeds)
    store = Path(store or store_root()).resolve()
    out.mkdir(parents=True, exist_ok=True)
    outcomes, rows = run_experiment(
        "table1", trials, store, runner or RayRunner(), out / "table1.json", on_status
    )
    (out / "table1.md").write_text(markdown(rows, episodes, seeds, train_seeds) + failures_text(outcomes))
    curves(rows, out / "table1_curves.png", "hand stage: the paper's combinations")
    return rows


def markdown(rows: list[Row], episodes: int, seeds, train_seeds: int = 1) -> str:
    spread = (
        "mean ± std over test seeds"
        if train_seeds == 1
        else f"mean ± std over {train_seeds} training seeds of each one's mean over the test seeds"
    )
    by_seed = train_seeds > 1
    lines = [
        f"Hand stage, {episodes} episodes × test seeds {', '.join(map(str, seeds))} (ours: {spread}; the paper's in parentheses)",
        "",
        "| Training | all objects | spheres | cubes | cylinders |"
        + (" per training seed |" if by_seed else "")
        + " minutes | version |",
        "|---|---|---|---|---|" + ("---|" if by_seed else "") + "---|---|",
    ]
    for r in rows:
        paper = PAPER[r.group]
        cells = [f"{pm(r.overall)} ({paper[0]}%)" if paper[0] is not None else pm(r.overall)]
        for j, key in enumerate(("sphere", "cube", "cylinder"), start=1):
            ours = r.groups.get(key)
            cells.append(f"{pm(ours)} ({paper[j]}%)" if paper[j] is not None else pm(ours))
        if by_seed:
            cells.append(per_seed_text(r) + (f" ({r.failed} failed)" if r.failed else ""))
        versions = ", ".join(f"`{v}`" for v in r.versions) or "—"
        lines.append(f"| {r.group} | " + " | ".join(cells) + f" | {r.minutes:.1f} | {versions} |")
    return "\n".join(lines) + "\n"

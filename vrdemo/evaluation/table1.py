"""`vrdemo experiment table1`: the paper's ablation of the hand stage (Table I, Fig. 5).

Trains the six combinations (PPO, PPO+GAIL, PPO+BC 0.1, PPO+GAIL+BC 0.1/0.2/0.3)
and PPO+GAIL+BC 0.1 without the LSTM, evaluates each with the paper's protocol,
and writes a table in Table I's layout with the paper's numbers beside ours and
the training curves as one PNG. BC pretraining belongs to BC: the combinations
without BC start from scratch, as the paper's did. Each combination is its own
policy version; one already trained with the same config, data and code is found
and reused, so an interrupted experiment resumes where it stopped. The runs go one
after another: each already uses both cores (MuJoCo's rollout threads).
"""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass
from pathlib import Path

from vrdemo.evaluation.protocol import PAPER_SEEDS, run_eval
from vrdemo.policies.config import NetworkConfig, TrainConfig
from vrdemo.config import ConfigError
from vrdemo.policies.run import runs_root, train_stage

PAPER = {  # Table I (all, spheres, cubes, cylinders) and the no-LSTM variant (all only)
    "PPO+GAIL+BC (0.1)": (88.5, 78.9, 92.0, 96.4),
    "PPO+BC (0.1)": (84.5, 75.9, 94.8, 88.6),
    "PPO+GAIL+BC (0.3)": (72.5, 54.5, 84.7, 79.9),
    "PPO+GAIL+BC (0.2)": (72.2, 51.2, 72.7, 93.3),
    "PPO+GAIL": (63.2, 46.9, 73.5, 70.4),
    "PPO": (60.8, 41.7, 63.4, 80.1),
    "PPO+GAIL+BC (0.1), no LSTM": (82.0, None, None, None),
}
COMBINATIONS = [
    ("PPO+GAIL+BC (0.1)", "ppo+gail+bc", 0.1, True),
    ("PPO+BC (0.1)", "ppo+bc", 0.1, True),
    ("PPO+GAIL+BC (0.3)", "ppo+gail+bc", 0.3, True),
    ("PPO+GAIL+BC (0.2)", "ppo+gail+bc", 0.2, True),
    ("PPO+GAIL", "ppo+gail", 0.1, True),
    ("PPO", "ppo", 0.1, True),
    ("PPO+GAIL+BC (0.1), no LSTM", "ppo+gail+bc", 0.1, False),
]


@dataclass
class Row:
    name: str
    version: str
    minutes: float
    overall: tuple[float, float]
    groups: dict


def combination_config(base: TrainConfig, algorithm: str, bc_strength: float, lstm: bool) -> TrainConfig:
    cfg = copy.deepcopy(base)  # nested configs too: each combination gets its own
    cfg.algorithm = algorithm
    cfg.bc.strength = bc_strength
    if not cfg.uses_bc:
        cfg.pretrain.epochs = 0
    if not lstm:
        cfg.network = NetworkConfig(hidden_units=cfg.network.hidden_units, num_layers=cfg.network.num_layers, lstm=False)
    cfg.validate()
    return cfg


def run_table1(base: TrainConfig, dataset: Path, out: Path, episodes: int = 200, seeds=PAPER_SEEDS, progress=None, only: list[str] | None = None) -> list[Row]:
    rows = []
    for name, algorithm, strength, lstm in COMBINATIONS:
        if only and name not in only:
            continue
        cfg = combination_config(base, algorithm, strength, lstm)
        name_of_run = f"table1-{algorithm.replace('+', '-')}-bc{strength}-{'lstm' if lstm else 'mlp'}-s{cfg.seed}-{cfg.max_steps}"
        try:
            run = train_stage(cfg, dataset=dataset, run_name=name_of_run)
        except ConfigError as exc:
            if "unfinished run" not in str(exc):
                raise
            run = train_stage(cfg, dataset=dataset, resume=str(runs_root("hand") / name_of_run))  # the experiment was interrupted here
        report = run_eval("hand", run.version, episodes, seeds)
        rows.append(Row(name, str(run.version), run.wall_s / 60, report.overall, report.groups))
        if progress is not None:
            progress(1)
    out.mkdir(parents=True, exist_ok=True)
    (out / "table1.md").write_text(markdown(rows, episodes, seeds))
    (out / "table1.json").write_text(json.dumps([r.__dict__ for r in rows], indent=1))
    curves(rows, out / "table1_curves.png")
    return rows


def _pm(v: tuple[float, float] | None) -> str:
    return "—" if v is None else f"{100 * v[0]:.1f}% ± {100 * v[1]:.1f}"


def markdown(rows: list[Row], episodes: int, seeds) -> str:
    lines = [f"Hand stage, {episodes} episodes × seeds {', '.join(map(str, seeds))} (ours: mean ± std over seeds; the paper's in parentheses)", "",
             "| Training | all objects | spheres | cubes | cylinders | minutes | version |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        paper = PAPER[r.name]
        cells = [f"{_pm(r.overall)} ({paper[0]}%)"]
        for j, key in enumerate(("sphere", "cube", "cylinder"), start=1):
            ours = r.groups.get(key)
            cells.append(f"{_pm(ours)} ({paper[j]}%)" if paper[j] is not None else _pm(ours))
        lines.append(f"| {r.name} | " + " | ".join(cells) + f" | {r.minutes:.1f} | `{r.version}` |")
    return "\n".join(lines) + "\n"


def curves(rows: list[Row], path: Path) -> None:
    """Success of recent training episodes against steps for every combination (the paper's Fig. 5)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.8), dpi=110)
    for r in rows:
        history = json.loads((Path(r.version) / "metrics.json").read_text())["history"]
        ax.plot([h["steps"] for h in history], [h.get("env/success_recent", 0) for h in history], label=r.name)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("success (last 200 episodes)")
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=6, loc="lower right")
    ax.set_title("hand stage: the paper's combinations", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)

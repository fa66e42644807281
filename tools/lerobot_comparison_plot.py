"""The picture of docs/results.md's comparison with LeRobot's policies: success under the paper's test
against lerobot-train's updates (its checkpoints, each tested by `vrdemo eval`), beside vrdemo's
recipes as levels.

    .venv/bin/python tools/lerobot_comparison_plot.py --out docs/img/NAME.png --title TITLE \
        --curve "ACT=runs/act-hand15-s*" --level "BC pretraining only=runs/bc-hand15-s*"

A run folder is what tools/lerobot_comparison.sh writes: eval/eval.json (the last checkpoint) and
eval-<step>/eval.json (the earlier ones). A curve is the mean over its runs (the training seeds) at
each step, with the seeds' range shaded; a level is the mean of its runs' eval/eval.json.
"""

from __future__ import annotations

import argparse
import glob
import json
import sys
from pathlib import Path

import numpy as np


def _success(path: Path) -> float:
    return float(json.loads(path.read_text())["overall"][0])


def _final_step(run: Path) -> int:
    config = run / "train" / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
    return int(json.loads(config.read_text())["steps"])


def curve_points(runs: list[Path]) -> dict[int, list[float]]:
    """step -> each run's success at that step."""
    points: dict[int, list[float]] = {}
    for run in runs:
        points.setdefault(_final_step(run), []).append(_success(run / "eval" / "eval.json"))
        for folder in run.glob("eval-*"):
            points.setdefault(int(folder.name.split("-")[1]), []).append(_success(folder / "eval.json"))
    return dict(sorted(points.items()))


def _runs(pattern: str) -> list[Path]:
    runs = sorted(Path(p) for p in glob.glob(pattern) if (Path(p) / "eval" / "eval.json").is_file())
    if not runs:
        sys.exit(f"{pattern}: no run folder with eval/eval.json")
    return runs


def _seeds(runs: list[Path]) -> str:
    return "1 seed" if len(runs) == 1 else f"{len(runs)} seeds"


def _named(spec: str) -> tuple[str, str]:
    name, sep, pattern = spec.partition("=")
    if not sep:
        sys.exit(f"{spec!r}: expected NAME=GLOB")
    return name, pattern


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--title", required=True)
    parser.add_argument("--curve", action="append", default=[], help="NAME=GLOB of lerobot-train runs")
    parser.add_argument("--level", action="append", default=[], help="NAME=GLOB of vrdemo runs")
    args = parser.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.8), dpi=110)
    for i, spec in enumerate(args.curve):
        name, pattern = _named(spec)
        runs = _runs(pattern)
        points = curve_points(runs)
        steps = np.array(list(points))
        values = [np.array(v) for v in points.values()]
        ax.plot(
            steps, [100 * v.mean() for v in values], "o-", color=f"C{i}", label=f"{name} ({_seeds(runs)})"
        )
        if len(runs) > 1:
            ax.fill_between(
                steps,
                [100 * v.min() for v in values],
                [100 * v.max() for v in values],
                color=f"C{i}",
                alpha=0.2,
            )
    for j, spec in enumerate(args.level):
        name, pattern = _named(spec)
        runs = _runs(pattern)
        level = 100 * np.mean([_success(r / "eval" / "eval.json") for r in runs])
        ax.axhline(
            level, ls="--", color=f"C{len(args.curve) + j}", label=f"{name} ({_seeds(runs)}): {level:.1f}%"
        )
    ax.set_xlabel("lerobot-train updates (batch 32)")
    ax.set_ylabel("success, the paper's test (%)")
    ax.set_ylim(0, 100)
    ax.legend(fontsize=7, loc="center left")
    ax.set_title(args.title, fontsize=10)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

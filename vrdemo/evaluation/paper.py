"""The paper's published figures, in percent: what vrdemo's results are compared with.

*Incremental Learning of Robotic Manipulation Tasks through Virtual Reality Demonstrations*,
Table I (the hand stage's ablation, 2 x 128 + LSTM) and section IV (novel objects at friction
0.6; the lift stage after 40M steps). A run record's row names one of these keys (`paper`), and
the results page prints the figure beside ours.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class PaperFigure:
    """One published success rate: mean ± std in percent (std None where the paper gives none)."""

    source: str  # where in the paper
    overall: tuple[float, float | None]
    groups: dict[str, tuple[float, float | None]] = field(default_factory=dict)  # per object or task
    extra: dict[str, tuple[float, float | None]] = field(default_factory=dict)  # the stage's rates


def _table1(overall, sphere, cube, cylinder) -> PaperFigure:
    return PaperFigure("Table I", overall, {"sphere": sphere, "cube": cube, "cylinder": cylinder})


TABLE1 = {  # the rows' names as `vrdemo experiment table1` names its combinations
    "PPO+GAIL+BC (0.1)": _table1((88.5, 0.5), (78.9, 2.6), (92.0, 5.3), (96.4, 1.8)),
    "PPO+BC (0.1)": _table1((84.5, 1.8), (75.9, 4.2), (94.8, 3.3), (88.6, 3.5)),
    "PPO+GAIL+BC (0.3)": _table1((72.5, 1.3), (54.5, 3.6), (84.7, 3.5), (79.9, 1.7)),
    "PPO+GAIL+BC (0.2)": _table1((72.2, 3.0), (51.2, 9.3), (72.7, 6.1), (93.3, 0.3)),
    "PPO+GAIL": _table1((63.2, 2.8), (46.9, 5.5), (73.5, 5.0), (70.4, 7.2)),
    "PPO": _table1((60.8, 3.8), (41.7, 0.9), (63.4, 8.5), (80.1, 0.8)),
    # section IV-A: "88.5% vs 82%" without the recurrent layer, no spread or per-object split given
    "PPO+GAIL+BC (0.1), no LSTM": PaperFigure("section IV-A", (82.0, None)),
}

PAPER: dict[str, PaperFigure] = {
    **{f"table1/{name}": figure for name, figure in TABLE1.items()},
    # bottles and hammers including the "awkward" poses; the donut's own figure is not given
    "novel/friction 0.6": PaperFigure(
        "section IV-A", (75.3, 1.5), {"bottle": (66.5, 4.0), "hammer": (71.5, 6.9)}
    ),
    "novel/friction 0.6, without awkward poses": PaperFigure("section IV-A", (90.0, 2.2)),
    # 40M steps, 30 human demonstrations; p_grasp = successes / correctly activated grasps
    "lift": PaperFigure(
        "section IV-B", (83.8, None), {"side": (83.7, None), "top": (83.8, None)}, {"p_grasp": (95.4, None)}
    ),
}

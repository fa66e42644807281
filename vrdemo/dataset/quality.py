"""`vrdemo quality`: per-episode scores, a ranking, and the outliers with their reasons.

Scores (docs/datasets.md explains each):

- idle share, idle lead-in and idle tail: decisions where every branch keeps
  (discrete actions) or the action moved less than `idle_fraction` of its
  range (continuous), over agent-controlled decisions; lead-in and tail count
  the idle decisions before the first and after the last move (lift: before
  the activation, which ends the operator's control);
- flicker: increase <-> decrease reversals per second of agent control, per
  branch (consecutive non-keep actions of opposite direction; keeps between
  them do not break a reversal), or, for continuous actions, sign reversals of
  the per-decision change of each dimension;
- tracking loss: held decisions and untracked frames (vrdemo's per-episode metadata);
- live vs replay: `vrdemo record` logs what the operator saw (`live_outcome`);
  an episode whose replay ends otherwise disagrees;
- replay failure (vrdemo's replay outcome, else LeRobot's `next.success`);
- duration and path length (the operator's command: the hand's theta in rad,
  the lift's controller in m) against the dataset's own distribution (robust z);
- lift: the distance of the palm from the task's grasp zone when the operator
  activated the grasp (0 inside it).

Outliers are episodes with an absolute reason (replay failed, live and replay
disagree, tracking loss above `max_tracking_loss`, an activation outside the
zone) or a score beyond `outlier_z` robust standard deviations (at least
MIN_SPREAD) from the dataset's median (idle share, idle lead-in/tail, flicker and tracking loss on
the high side, duration and path length on both sides; only with at least
`min_episodes` episodes). Episodes rank by their number of reasons, then by
the sum of their positive robust z-scores.
"""

from __future__ import annotations

import shlex
from dataclasses import dataclass

import numpy as np

from vrdemo.config import ConfigError, field
from vrdemo.dataset.loading import Dataset, stage_frames
from vrdemo.dataset.stages import get as dataset_stage

KEEP, INCREASE, DECREASE = 0, 1, 2
DISTRIBUTION_SCORES = {  # score -> which side of the median is bad
    "idle_share": "high",
    "idle_lead_s": "high",
    "idle_tail_s": "high",
    "flicker_per_s": "high",
    "tracking_loss": "high",
    "duration_s": "both",
    "path_length": "both",
}
# The smallest spread a score's distribution is given: a dataset whose episodes nearly agree
# (scripted ones do) would otherwise make a difference of a decision or two an outlier.
MIN_SPREAD = {
    "idle_share": 0.02,
    "idle_lead_s": 0.05,
    "idle_tail_s": 0.05,
    "flicker_per_s": 0.25,
    "tracking_loss": 0.02,
    "duration_s": 0.05,
}
MIN_RELATIVE_SPREAD = 0.02  # path length: 2% of the median


@dataclass
class QualityConfig:
    """When an episode is an outlier (defaults documented in docs/datasets.md)."""

    outlier_z: float = field(
        3.5,
        doc="A score this many robust standard deviations (1.4826 MAD) from the dataset's median marks an outlier (Iglewicz & Hoaglin's 3.5).",
    )
    min_episodes: int = field(
        5, doc="Below this many episodes no score is judged against the dataset's distribution."
    )
    max_tracking_loss: float = field(
        0.1,
        doc="Share of decisions that held a stale input (tracking lost, frames dropped) above which an episode is an outlier.",
    )
    idle_fraction: float = field(
        0.005,
        doc="Continuous actions: a decision whose action changed by less than this fraction of each dimension's range in the dataset is idle.",
    )

    def validate(self) -> None:
        if (
            self.outlier_z <= 0
            or self.min_episodes < 2
            or not 0 <= self.max_tracking_loss <= 1
            or self.idle_fraction < 0
        ):
            raise ConfigError(
                "quality: outlier_z > 0, min_episodes >= 2, 0 <= max_tracking_loss <= 1, idle_fraction >= 0"
            )


def _branch_sizes(ds: Dataset, width: int) -> list[int]:
    spec = ds.stage_spec
    if spec is not None and len(spec.branches) == width:
        return list(spec.branches)
    return [3] * width


def hands_over(ds: Dataset, control: np.ndarray) -> bool:
    """The episode handed over to its stage's grasp skill (an agent-control gap), so its idle tail is the skill's, not the operator's."""
    spec = ds.stage_spec
    return spec is not None and spec.uses_skill and not control.all()


def idle_mask(
    action: np.ndarray, continuous: bool, scale: np.ndarray | None = None, idle_fraction: float = 0.0
) -> np.ndarray:
    """(K,) bool: the decision commanded nothing (every branch keeps, or the action stood still)."""
    if not continuous:
        return np.all(action == KEEP, axis=1)
    assert scale is not None, "a continuous action's idle steps are judged against its range"
    change = np.abs(np.diff(action, axis=0, prepend=action[:1]))
    return np.all(change <= idle_fraction * scale, axis=1)


def idle_runs(idle: np.ndarray, activated: bool = False) -> tuple[int, int]:
    """Idle decisions before the first and after the last non-idle one (all of them if none moves).

    `activated`: the last decision is the lift's grasp activation, which ends the
    reach; the tail is then the idle run just before it (the operator's hesitation).
    """
    if activated and len(idle) and not idle[-1]:
        reach = idle[:-1]
        return idle_runs(reach) if (~reach).any() else (len(reach), 0)
    moving = np.flatnonzero(~idle)
    if len(moving) == 0:
        return len(idle), len(idle)
    return int(moving[0]), int(len(idle) - 1 - moving[-1])


def reversals(directions: np.ndarray) -> int:
    """Increase <-> decrease reversals of one branch: consecutive non-keep actions that differ."""
    moves = directions[directions != KEEP]
    return int(np.sum(moves[1:] != moves[:-1])) if len(moves) > 1 else 0


def continuous_reversals(values: np.ndarray, threshold: float) -> int:
    """Sign reversals of a dimension's per-decision change, ignoring changes below `threshold`."""
    change = np.diff(values)
    signs = np.sign(change[np.abs(change) > threshold])
    return int(np.sum(signs[1:] != signs[:-1])) if len(signs) > 1 else 0


def path_length(command: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(command, axis=0), axis=1))) if len(command) > 1 else 0.0


def _success(ds: Dataset, frames: dict, meta: dict) -> bool | None:
    if "replay_success" in meta:
        return bool(meta["replay_success"])
    if "next.success" in frames:
        return bool(np.any(frames["next.success"]))
    return None


def episode_scores(ds: Dataset, episode: int, config: QualityConfig, scale: np.ndarray | None) -> dict:
    """The scores of one episode (None where a score does not apply to this dataset)."""
    frames = ds.episode_frames(episode)
    position = int(np.flatnonzero(ds.episodes["episode_index"] == episode)[0])
    meta = ds.vrdemo_episodes[position] if position < len(ds.vrdemo_episodes) else {}
    dt = 1 / ds.fps
    n = len(frames["index"])
    out: dict = {"episode": int(episode), "frames": n, "duration_s": n * dt}
    read = stage_frames(ds, frames)
    action = read.commands
    if action is not None:
        control = frames.get("agent_control", np.ones(n, bool)).astype(bool).reshape(-1)
        controlled = action[control]
        continuous = not np.issubdtype(action.dtype, np.integer)
        idle = idle_mask(
            controlled.astype(float) if continuous else controlled, continuous, scale, config.idle_fraction
        )
        lead, tail = idle_runs(idle, activated=hands_over(ds, control))
        seconds = max(len(controlled) * dt, dt)
        names = ds.features[ds.discrete_key if read.discrete is not None else "action"].get("names")
        names = (
            list(names)
            if isinstance(names, list) and len(names) == action.shape[1]
            else [f"action[{j}]" for j in range(action.shape[1])]
        )
        if continuous:
            assert scale is not None  # `assess` gives a continuous action's range
            flicker = {
                names[j]: continuous_reversals(controlled[:, j], config.idle_fraction * scale[j]) / seconds
                for j in range(action.shape[1])
            }
        else:
            sizes = _branch_sizes(ds, action.shape[1])
            flicker = {
                names[j]: reversals(controlled[:, j]) / seconds
                for j in range(action.shape[1])
                if sizes[j] == 3
            }
        out.update(
            idle_share=float(idle.mean()) if len(idle) else 0.0,
            idle_lead=lead,
            idle_tail=tail,
            idle_lead_s=lead * dt,
            idle_tail_s=tail * dt,
            flicker_per_s=max(flicker.values()) if flicker else 0.0,
            flicker_by_branch=flicker,
        )
    if "held_decisions" in meta:
        out["held_decisions"] = int(meta["held_decisions"])
        out["untracked_frames"] = int(meta.get("untracked_frames", 0))
        out["tracking_loss"] = out["held_decisions"] / max(n, 1)
    if "intervention" in frames:
        out.update(interventions(frames["intervention"].astype(bool).reshape(-1)))
    out["replay_success"] = _success(ds, frames, meta)
    live = meta.get("live_outcome")
    out["live_success"] = bool(live["success"]) if isinstance(live, dict) and "success" in live else None
    command = read.continuous
    if command is not None:
        width = dataset_stage(ds.stage).position_command
        if width:
            command = command[frames.get("agent_control", np.ones(n, bool)).astype(bool).reshape(-1), :width]
        out["path_length"] = path_length(command.astype(float))
    for name, score in dataset_stage(ds.stage).scores.items():
        out[name] = score(ds, frames, meta)
    return out


STRIP = 20  # characters of the `where` strip: the episode in equal parts


def interventions(flags: np.ndarray) -> dict:
    """Where the operator held control in an episode a policy drove: the share of its decisions,
    the first one, and a strip of the episode in STRIP parts ('#' the operator held part of it)."""
    n = len(flags)
    held = np.flatnonzero(flags)
    parts = np.array_split(flags, min(STRIP, n)) if n else []
    return {
        "intervention_share": float(flags.mean()) if n else 0.0,
        "intervention_first": int(held[0]) if len(held) else None,
        "intervention_where": "".join("#" if p.any() else "." for p in parts),
    }


def robust_z(values: np.ndarray, min_spread: float = 0.0) -> np.ndarray:
    """(x - median) / (1.4826 MAD); the mean absolute deviation (x 1.2533) stands in where the MAD
    is 0, and the spread is at least `min_spread`."""
    median = np.median(values)
    spread = 1.4826 * np.median(np.abs(values - median))
    if spread == 0:
        spread = 1.2533 * np.mean(np.abs(values - median))
    spread = max(spread, min_spread)
    if spread == 0:
        return np.zeros_like(values)
    return (values - median) / spread


SCORE_LABELS = {
    "idle_share": "idle share",
    "idle_lead_s": "idle lead-in",
    "idle_tail_s": "idle tail",
    "flicker_per_s": "flicker",
    "tracking_loss": "tracking loss",
    "duration_s": "duration",
    "path_length": "path length",
}


def _describe(score: str, value: float, median: float, z: float) -> str:
    unit = {
        "idle_share": "{:.0%}",
        "tracking_loss": "{:.0%}",
        "flicker_per_s": "{:.2f}/s",
        "path_length": "{:.3g}",
    }.get(score, "{:.2f} s")
    return f"{SCORE_LABELS[score]} {unit.format(value)} (dataset median {unit.format(median)}, z {z:+.1f})"


def assess(ds: Dataset, config: QualityConfig | None = None) -> dict:
    """Scores of every episode, ranked worst first, with the outliers' reasons (what --json prints)."""
    config = config or QualityConfig()
    config.validate()
    scale = None
    action = stage_frames(ds).commands
    if action is not None and not np.issubdtype(action.dtype, np.integer):
        flat = action.astype(float)
        scale = np.maximum(flat.max(axis=0) - flat.min(axis=0), 1e-12)
    rows = [episode_scores(ds, int(e), config, scale) for e in ds.episodes["episode_index"]]
    for row in rows:
        row["reasons"], row["badness"] = [], 0.0
        if row["replay_success"] is False:
            row["reasons"].append("replay failed")
        if (
            row["live_success"] is not None
            and row["replay_success"] is not None
            and row["live_success"] != row["replay_success"]
        ):
            row["reasons"].append(
                f"the operator saw it {'succeed' if row['live_success'] else 'fail'} live, its replay {'succeeded' if row['replay_success'] else 'failed'}"
            )
        if row.get("tracking_loss", 0) > config.max_tracking_loss:
            row["reasons"].append(
                f"tracking loss: {row['held_decisions']} held decisions ({row['tracking_loss']:.0%} > {config.max_tracking_loss:.0%})"
            )
        if (row.get("activation_distance") or 0) > 0:
            row["reasons"].append(
                f"activated the grasp {row['activation_distance'] * 100:.1f} cm outside the task's zone"
            )
    judged = len(rows) >= config.min_episodes
    if judged:
        for score, side in DISTRIBUTION_SCORES.items():
            present = [r for r in rows if r.get(score) is not None]
            if len(present) < config.min_episodes:
                continue
            values = np.array([r[score] for r in present], float)
            median = float(np.median(values))
            z = robust_z(values, MIN_SPREAD.get(score, MIN_RELATIVE_SPREAD * abs(median)))
            for r, v, zi in zip(present, values, z):
                r.setdefault("z", {})[score] = float(zi)
                bad = zi > config.outlier_z if side == "high" else abs(zi) > config.outlier_z
                r["badness"] += max(float(zi), 0.0) if side == "high" else abs(float(zi))
                if bad and not (
                    score == "tracking_loss" and any(x.startswith("tracking loss") for x in r["reasons"])
                ):
                    r["reasons"].append(_describe(score, float(v), median, float(zi)))
    ranked = sorted(rows, key=lambda r: (-len(r["reasons"]), -r["badness"], r["episode"]))
    for rank, row in enumerate(ranked, start=1):
        row["rank"] = rank
        row["outlier"] = bool(row["reasons"])
    outliers = [r["episode"] for r in ranked if r["outlier"]]
    return {
        "path": str(ds.root),
        "stage": ds.stage,
        "episodes": len(rows),
        "judged_against_distribution": judged,
        "config": {
            "outlier_z": config.outlier_z,
            "min_episodes": config.min_episodes,
            "max_tracking_loss": config.max_tracking_loss,
        },
        "outliers": outliers,
        "filter_command": filter_command(ds, outliers),
        "ranking": ranked,
    }


def filter_command(ds: Dataset, drop: list[int]) -> str | None:
    """The `vrdemo edit filter` command that writes a version without `drop`."""
    if not drop:
        return None
    return " ".join(["vrdemo edit filter", shlex.quote(str(ds.root))] + [f"--drop {e}" for e in sorted(drop)])


def render(result: dict, console, top: int | None = None) -> None:
    """A rich table of the ranking (worst first), the outliers' reasons and the filter command."""
    from rich.table import Table

    rows = result["ranking"] if top is None else result["ranking"][:top]
    table = Table(title=f"{result['path']}: {result['episodes']} episodes, worst first")
    columns = [
        ("rank", "rank", "{}"),
        ("episode", "episode", "{}"),
        ("duration", "duration_s", "{:.2f} s"),
        ("idle", "idle_share", "{:.0%}"),
        ("lead-in", "idle_lead_s", "{:.2f} s"),
        ("tail", "idle_tail_s", "{:.2f} s"),
        ("flicker", "flicker_per_s", "{:.2f}/s"),
        ("held", "held_decisions", "{}"),
        ("untracked", "untracked_frames", "{}"),
        ("path", "path_length", "{:.3g}"),
        ("zone", "activation_distance", "{:.3f} m"),
        ("replay", "replay_success", "{}"),
        ("live", "live_success", "{}"),
        ("operator", "intervention_share", "{:.0%}"),
        ("where", "intervention_where", "{}"),
    ]
    columns = [c for c in columns if any(r.get(c[1]) is not None for r in result["ranking"])]
    for label, _, _ in columns:
        table.add_column(label, justify="right")
    table.add_column("reasons")
    for r in rows:
        cells = []
        for _, key, fmt in columns:
            value = r.get(key)
            cells.append(
                "-"
                if value is None
                else ("ok" if value is True else "fail" if value is False else fmt.format(value))
            )
        table.add_row(*cells, "; ".join(r["reasons"]), style="red" if r["outlier"] else None)
    console.print(table)
    if not result["judged_against_distribution"]:
        console.print(
            f"(fewer than {result['config']['min_episodes']} episodes: only absolute reasons mark outliers)"
        )
    for r in result["ranking"]:
        if r["outlier"]:
            console.print(
                f"episode {r['episode']}: {'; '.join(r['reasons'])}", highlight=False, soft_wrap=True
            )
    if result["filter_command"]:
        console.print(f"{len(result['outliers'])} outlier(s); a version without them:")
        console.print(result["filter_command"], highlight=False, soft_wrap=True, markup=False)
    else:
        console.print("no outliers")

"""Experiments: many training runs (trials), each evaluated, reported as one table and one JSON file.

A trial is an ordinary training run, `train_stage` (the code path of `vrdemo train`),
followed by the paper's test, `run_eval`. Its key is a hash of its config, data,
skill, test protocol and the code, so two trials with the same key give the same
figures (training is deterministic). A trial runs in the store its experiment names:
the policy version, metrics and TensorBoard go where `vrdemo train` puts them, the
run folder `runs/<stage>/<experiment>-<group>-s<seed>-<key>` holds its checkpoints,
and when it finishes it writes its record, `experiments/trials/<key>.json` (config,
version, figures). Running an experiment again skips every trial with a record. A
trial started again after its worker died finds its run folder's checkpoint and
resumes from it, which gives the figures of an uninterrupted run (resume is bit-exact).

Where the trials run is `experiment_ray` (Ray tasks); this module knows nothing of Ray.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, cast

import numpy as np

import vrdemo
from vrdemo.config import to_dict
from vrdemo.evaluation.protocol import PAPER_SEEDS, run_eval
from vrdemo.policies.checkpoint import load_training_state
from vrdemo.policies.config import TrainConfig
from vrdemo.policies.run import UnfinishedRun, train_stage


@dataclass
class Trial:
    """One training run and its test; `group` is the table row it belongs to (its training seeds aggregate)."""

    experiment: str
    group: str
    config: TrainConfig
    dataset: str | None = None
    skill: str | None = None
    episodes: int = 200
    eval_seeds: tuple[int, ...] = PAPER_SEEDS

    @property
    def label(self) -> str:
        return f"{self.group}, seed {self.config.seed}"

    def key(self, code: str) -> str:
        identity = {
            "config": to_dict(self.config),
            "dataset": self.dataset,
            "skill": self.skill,
            "episodes": self.episodes,
            "eval_seeds": list(self.eval_seeds),
            "code": code,
        }
        return hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()[:16]

    def run_name(self, key: str) -> str:
        slug = re.sub(r"[^a-z0-9.]+", "-", self.group.lower()).strip("-")
        return f"{self.experiment}-{slug}-s{self.config.seed}-{key[:8]}"


@dataclass
class Outcome:
    """What became of one trial: its record (done), or the error it failed with."""

    trial: Trial
    key: str
    state: str  # done, failed
    record: dict | None = None
    error: str | None = None
    skipped: bool = False  # done by an earlier run of the experiment
    attempts: int = 0


def record_path(store: Path, key: str) -> Path:
    return Path(store) / "experiments" / "trials" / f"{key}.json"


def finished_record(store: Path, key: str) -> dict | None:
    """The record of a finished trial whose policy version still exists, else None."""
    path = record_path(store, key)
    try:
        record = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return record if Path(record.get("version", "")).is_dir() else None


def write_json(path: Path, data) -> None:
    """Written aside, then renamed into place: a reader sees the old file or the whole new one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=1)
    os.replace(tmp, path)


def run_trial(
    trial: Trial,
    key: str,
    store: str,
    threads: int | None = None,
    on_event: Callable[[dict], None] | None = None,
) -> dict:
    """Train (or resume, or reuse) and test one trial in `store`; write and return its record."""
    os.environ["VRDEMO_HOME"] = str(
        store
    )  # a worker process serves trials of any experiment: this one's store
    emit = on_event or (lambda event: None)
    run_name = trial.run_name(key)
    cpu_started = time.process_time()  # all this process's threads: what the trial used of its cores

    def progress(n: int, row: dict) -> None:
        emit({"steps": row["steps"], "success_recent": row.get("env/success_recent", 0.0)})

    resumed_from = 0
    try:
        report = train_stage(
            trial.config,
            dataset=trial.dataset,
            skill=trial.skill,
            run_name=run_name,
            progress=progress,
            threads=threads,
        )
    except UnfinishedRun as unfinished:  # a worker running this trial died: go on from its last checkpoint
        resumed_from = int(load_training_state(unfinished.run_dir / "checkpoint.pt")["train"]["steps"])
        emit({"resumed_from": resumed_from, "steps": resumed_from})
        report = train_stage(trial.config, resume=str(unfinished.run_dir), progress=progress, threads=threads)
    emit({"steps": trial.config.max_steps, "phase": "test"})
    test = run_eval(
        trial.config.stage,
        report.version,
        trial.episodes,
        trial.eval_seeds,
        skill=trial.skill,
        threads=threads,
    )
    record = {
        "key": key,
        "experiment": trial.experiment,
        "group": trial.group,
        "train_seed": trial.config.seed,
        "stage": trial.config.stage,
        "config": to_dict(trial.config),
        "dataset": trial.dataset,
        "skill": trial.skill,
        "version": str(report.version),
        "run": str(report.run_dir),
        "reused": report.reused,
        "resumed_from_step": resumed_from,
        "train": {
            "steps": report.steps,
            "minutes": report.wall_s / 60,
            "success": report.eval_success,
            "by_group": report.eval_by_group,
        },
        "cpu_s": time.process_time() - cpu_started,
        "test": {k: v for k, v in test.to_dict().items() if k != "failures"},
        "code": vrdemo.code_revision(),
        "finished": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    write_json(record_path(Path(store), key), record)
    return record


# --------------------------------------------------------------- aggregation
@dataclass
class Row:
    """A group's figures over its training seeds: mean ± std of each seed's mean over the test seeds
    (with one training seed: that seed's mean ± std over the test seeds, as `vrdemo eval` reports)."""

    group: str
    overall: tuple[float, float]
    groups: dict[str, tuple[float, float]]
    extra: dict[str, tuple[float, float]]
    per_seed: list[dict]  # train_seed, version, overall (mean, std over test seeds), minutes
    minutes: float  # training minutes, summed over the seeds
    failed: int = 0  # training seeds of this group that failed

    @property
    def versions(self) -> list[str]:
        return [s["version"] for s in self.per_seed]

    @property
    def name(self) -> str:
        return self.group

    @property
    def version(self) -> str | None:
        """The first training seed's policy version."""
        return self.per_seed[0]["version"] if self.per_seed else None


def _over_seeds(values: list[tuple[float, float]]) -> tuple[float, float]:
    if len(values) == 1:
        return cast(tuple[float, float], tuple(values[0]))  # (mean, std), a list when read from JSON
    means = [v[0] for v in values]
    return float(np.mean(means)), float(np.std(means))


def aggregate(outcomes: list[Outcome]) -> list[Row]:
    """One row per group, in the order the groups first appear; failed trials are counted, not averaged."""
    order: list[str] = []
    for o in outcomes:
        if o.trial.group not in order:
            order.append(o.trial.group)
    rows = []
    for group in order:
        mine = [o for o in outcomes if o.trial.group == group]
        done = [cast(dict, o.record) for o in mine if o.state == "done"]  # a done trial has its record
        tests = [r["test"] for r in done]
        failed = sum(o.state != "done" for o in mine)
        if not tests:
            rows.append(Row(group, (float("nan"), float("nan")), {}, {}, [], 0.0, failed))
            continue
        keys = sorted({k for t in tests for k in t["groups"]})
        extra_keys = sorted({k for t in tests for k in t.get("extra", {})})
        per_seed = [
            {
                "train_seed": r["train_seed"],
                "version": r["version"],
                "overall": tuple(r["test"]["overall"]),
                "minutes": r["train"]["minutes"],
            }
            for r in done
        ]
        rows.append(
            Row(
                group,
                _over_seeds([t["overall"] for t in tests]),
                {k: _over_seeds([t["groups"][k] for t in tests if k in t["groups"]]) for k in keys},
                {
                    k: _over_seeds([t["extra"][k] for t in tests if k in t.get("extra", {})])
                    for k in extra_keys
                },
                per_seed,
                float(sum(s["minutes"] for s in per_seed)),
                failed,
            )
        )
    return rows


def pm(value: tuple[float, float] | None) -> str:
    if value is None or np.isnan(value[0]):
        return "—"
    return f"{100 * value[0]:.1f}% ± {100 * value[1]:.1f}"


def per_seed_text(row: Row) -> str:
    """'s0 88.1%, s1 90.2%' (each training seed's mean over the test seeds)."""
    return ", ".join(f"s{s['train_seed']} {100 * s['overall'][0]:.1f}%" for s in row.per_seed) or "—"


def spread_note(outcomes: list[Outcome]) -> str:
    seeds = {o.trial.config.seed for o in outcomes}
    tests = outcomes[0].trial.eval_seeds if outcomes else ()
    if len(seeds) > 1:
        return f"mean ± std over {len(seeds)} training seeds of each seed's mean over test seeds {', '.join(map(str, tests))}"
    return f"mean ± std over test seeds {', '.join(map(str, tests))}"


def curves(rows: list[Row], path: Path, title: str) -> None:
    """Success of recent training episodes against steps, every row and training seed (the paper's Fig. 5)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.8), dpi=110)
    for i, r in enumerate(rows):
        for j, version in enumerate(r.versions):  # one colour per row
            history = json.loads((Path(version) / "metrics.json").read_text())["history"]
            ax.plot(
                [h["steps"] for h in history],
                [h.get("env/success_recent", 0) for h in history],
                color=f"C{i % 10}",
                lw=1.2 if len(r.versions) == 1 else 0.8,
                label=r.group if j == 0 else None,
            )
    ax.set_xlabel("environment steps")
    ax.set_ylabel("success (last 200 episodes)")
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=6, loc="lower right")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


# --------------------------------------------------------------- the experiment file
def experiment_json(name: str, outcomes: list[Outcome], rows: list[Row], store: Path) -> dict:
    trials = []
    for o in outcomes:
        entry = {
            "key": o.key,
            "group": o.trial.group,
            "train_seed": o.trial.config.seed,
            "state": o.state,
            "skipped": o.skipped,
            "attempts": o.attempts,
            "config": to_dict(o.trial.config),
            "dataset": o.trial.dataset,
            "skill": o.trial.skill,
            "episodes": o.trial.episodes,
            "eval_seeds": list(o.trial.eval_seeds),
        }
        if o.record is not None:
            entry.update({k: o.record[k] for k in ("version", "run", "resumed_from_step", "train", "test")})
        if o.error is not None:
            entry["error"] = o.error
        trials.append(entry)
    return {
        "experiment": name,
        "written": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "store": str(store),
        "code": vrdemo.code_revision(),
        "rows": [row_json(r) for r in rows],
        "trials": trials,
    }


def row_json(row: Row) -> dict:
    return {
        "group": row.group,
        "overall": row.overall,
        "groups": row.groups,
        "extra": row.extra,
        "per_seed": row.per_seed,
        "minutes": row.minutes,
        "failed": row.failed,
    }


def failures_text(outcomes: list[Outcome]) -> str:
    failed = [o for o in outcomes if o.state == "failed"]
    if not failed:
        return ""
    lines = ["", f"{len(failed)} trial(s) failed:"]
    lines += [f"- {o.trial.label}: {o.error}" for o in failed]
    return "\n".join(lines) + "\n"


@dataclass
class Planned:
    """The trials of an experiment with their keys, split into those already finished and those to run."""

    trials: list[tuple[str, Trial]]
    finished: dict[str, dict] = field(default_factory=dict)

    @property
    def to_run(self) -> list[tuple[str, Trial]]:
        return [(k, t) for k, t in self.trials if k not in self.finished]


def plan(trials: list[Trial], store: Path) -> Planned:
    code = vrdemo.code_revision()
    keyed = [(t.key(code), t) for t in trials]
    return Planned(keyed, {k: r for k, t in keyed if (r := finished_record(store, k)) is not None})


def outcomes_of(planned: Planned, results: dict[str, Outcome]) -> list[Outcome]:
    """Every trial's outcome in the experiment's order: finished earlier (skipped), or what this run gave."""
    out = []
    for key, trial in planned.trials:
        if key in planned.finished:
            out.append(Outcome(trial, key, "done", planned.finished[key], skipped=True))
        else:
            out.append(results[key])
    return out


def run_experiment(
    name: str, trials: list[Trial], store: Path, runner, out_json: Path, on_status=None
) -> tuple[list[Outcome], list[Row]]:
    """Skip the trials finished earlier, run the others on `runner` (a RayRunner), write `out_json`."""
    planned = plan(trials, store)
    results = runner.run(planned.to_run, store, on_status)
    outcomes = outcomes_of(planned, results)
    rows = aggregate(outcomes)
    write_json(out_json, experiment_json(name, outcomes, rows, store))
    return outcomes, rows

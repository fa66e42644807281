"""Run an experiment's trials as Ray tasks: on an embedded local Ray (the default) or a cluster.

Each trial is one task declaring `threads` CPUs, the MuJoCo threads its training and
test use, so Ray packs the trials onto the cores without oversubscribing them. Ray
does the scheduling and the fault tolerance: a task whose worker process or node dies
is started again (up to `max_retries` times) and `run_trial` resumes it from its last
checkpoint in the store; an exception in a trial (a deterministic failure) is not
retried and is reported with its error. The workers report steps to a small actor,
the board, which the driver polls for the progress display.

Ray is an optional dependency (the `ray` extra); nothing imports it until an
experiment runs.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from vrdemo.config import ConfigError
from vrdemo.evaluation.experiment import Outcome, Trial, run_trial

RAY_MISSING = (
    "experiments run their trials on Ray, which is not installed here: pip install -e '.[ray]' "
    "(vrdemo's `ray` extra; `make test` installs it)"
)
EMBEDDED_OBJECT_STORE = (
    200 * 1024**2
)  # trials pass only small records: Ray's default (30% of RAM) is not needed


def import_ray():
    try:
        import ray
    except ImportError:
        raise ConfigError(RAY_MISSING) from None
    return ray


@dataclass
class TrialStatus:
    label: str
    max_steps: int
    state: str = "pending"  # pending, running, done, failed
    steps: int = 0
    attempts: int = 0  # times a worker started it (more than 1: its worker died and Ray started it again)
    pid: int | None = None
    node: str | None = None
    phase: str = "train"
    resumed_from: int = 0
    error: str | None = None


@dataclass
class ExperimentStatus:
    """What the progress display shows: trials per state and training steps done (its bar adds steps/s and the ETA)."""

    trials: dict[str, TrialStatus]

    def count(self, state: str) -> int:
        return sum(t.state == state for t in self.trials.values())

    @property
    def steps(self) -> int:
        return sum(t.max_steps if t.state in ("done", "failed") else t.steps for t in self.trials.values())

    @property
    def total_steps(self) -> int:
        return sum(t.max_steps for t in self.trials.values())

    def summary(self) -> str:
        return (
            f"{self.count('pending')} pending · {self.count('running')} running · {self.count('done')} done · "
            f"{self.count('failed')} failed"
        )


def _board_class(ray):
    @ray.remote(num_cpus=0, max_restarts=-1)
    class Board:
        """Where trials report their progress (the driver reads it; losing it loses only the display)."""

        def __init__(self):
            self.events: dict[str, dict] = {}

        def started(self, key: str, pid: int, node: str) -> None:
            entry = self.events.setdefault(key, {"attempts": 0})
            entry.update(attempts=entry["attempts"] + 1, pid=pid, node=node, phase="train")

        def report(self, key: str, event: dict) -> None:
            self.events.setdefault(key, {"attempts": 0}).update(event)

        def snapshot(self) -> dict:
            return self.events

    return Board


def _trial_task(trial: Trial, key: str, store: str, threads: int, board) -> dict:
    import ray

    try:  # waited for, so that a trial which fails at once is still counted as started
        ray.get(
            board.started.remote(key, os.getpid(), ray.get_runtime_context().get_node_id()[:8]), timeout=10
        )
    except Exception:  # the board is only for the display; the trial goes on without it
        pass
    return run_trial(trial, key, store, threads, on_event=lambda event: board.report.remote(key, event))


@dataclass
class RayRunner:
    """Runs trials on Ray. `address`: None starts an embedded local Ray; 'auto', 'HOST:PORT' or 'ray://...' joins a cluster."""

    address: str | None = None
    threads: int = 1  # CPUs (MuJoCo threads) per trial
    max_retries: int = 3  # times a trial whose worker or node died is started again
    poll_s: float = 0.5
    num_cpus: int | None = None  # embedded Ray only: CPUs it may use (default: all)

    def __post_init__(self) -> None:
        import_ray()  # a missing Ray is said before anything else is looked at

    def run(
        self,
        trials: list[tuple[str, Trial]],
        store: Path,
        on_status: Callable[[ExperimentStatus], None] | None = None,
    ) -> dict[str, Outcome]:
        if not trials:
            return {}
        ray = import_ray()
        self._connect(ray)
        try:
            if self.address is None:  # a cluster's autoscaler may add nodes larger than those it has now
                self._check_threads(ray)
            return self._run(ray, trials, str(store), on_status)
        finally:
            ray.shutdown()

    def _connect(self, ray) -> None:
        if self.address is None:
            os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
            ray.init(
                address="local",
                num_cpus=self.num_cpus or os.cpu_count(),
                include_dashboard=False,
                log_to_driver=False,
                object_store_memory=EMBEDDED_OBJECT_STORE,
                logging_level=logging.WARNING,
            )
            return
        try:
            ray.init(address=self.address, log_to_driver=False, logging_level=logging.WARNING)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise ConfigError(f"--address {self.address}: cannot join that Ray cluster ({exc})") from None

    def _check_threads(self, ray) -> None:
        largest = max((n["Resources"].get("CPU", 0) for n in ray.nodes() if n["Alive"]), default=0)
        if self.threads < 1 or self.threads > largest:
            raise ConfigError(
                f"--threads-per-trial {self.threads}: a trial must fit this machine, which has {largest:g} CPUs"
            )

    def _run(self, ray, trials, store, on_status) -> dict[str, Outcome]:
        board = _board_class(ray).remote()
        task = ray.remote(num_cpus=self.threads, max_retries=self.max_retries, retry_exceptions=False)(
            _trial_task
        )
        by_ref = {task.remote(trial, key, store, self.threads, board): (key, trial) for key, trial in trials}
        status = ExperimentStatus(
            {key: TrialStatus(trial.label, trial.config.max_steps) for key, trial in trials}
        )
        results: dict[str, Outcome] = {}
        waiting = list(by_ref)
        while waiting:
            ready, waiting = ray.wait(waiting, num_returns=len(waiting), timeout=self.poll_s)
            self._read_board(ray, board, status)
            for ref in ready:
                key, trial = by_ref[ref]
                results[key] = self._outcome(ray, ref, key, trial, status.trials[key])
            if on_status is not None:
                on_status(status)
        return results

    @staticmethod
    def _read_board(ray, board, status: ExperimentStatus) -> None:
        try:
            events = ray.get(board.snapshot.remote(), timeout=10)
        except Exception:  # the board is only for the display; the trials go on without it
            return
        for key, event in events.items():
            t = status.trials[key]
            if t.state == "pending":
                t.state = "running"
            t.attempts = event.get("attempts", t.attempts)
            t.steps, t.pid, t.node = event.get("steps", t.steps), event.get("pid"), event.get("node")
            t.phase, t.resumed_from = event.get("phase", t.phase), event.get("resumed_from", t.resumed_from)

    @staticmethod
    def _outcome(ray, ref, key: str, trial: Trial, t: TrialStatus) -> Outcome:
        try:
            record = ray.get(ref)
        except ray.exceptions.RayTaskError as exc:  # the trial raised: deterministic, so not retried
            cause = exc.cause if getattr(exc, "cause", None) is not None else exc
            t.state, t.error = "failed", f"{type(cause).__name__}: {cause}"
        except ray.exceptions.RayError as exc:  # its worker or node died more than max_retries times
            t.state, t.error = (
                "failed",
                f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''} (after {t.attempts} attempts)",
            )
        else:
            t.state, t.steps = "done", trial.config.max_steps
            return Outcome(trial, key, "done", record, attempts=t.attempts)
        return Outcome(trial, key, "failed", error=t.error, attempts=t.attempts)

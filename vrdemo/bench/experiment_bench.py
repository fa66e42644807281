"""`vrdemo bench experiment`: what running trials on an embedded Ray costs against running them by hand.

The same small trials run three times, each time into a fresh store:
1. by hand: `vrdemo train` then `vrdemo eval` for each trial, one after another, each
   with all the cores as its MuJoCo threads (the issue's baseline);
2. the same loop inside this process (no process starts or imports: the stricter one);
3. as an experiment on an embedded local Ray, one core per trial, as many at once as
   there are cores, its wall time including starting Ray, its workers' imports and
   stopping it.
The figures of all three must agree (training is deterministic whatever the thread count).
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import cast

import yaml

import vrdemo
from vrdemo.config import from_dict, to_dict
from vrdemo.envs.stages import HAND
from vrdemo.evaluation.experiment import Trial, run_trial
from vrdemo.evaluation.experiment_ray import RayRunner
from vrdemo.policies.config import TrainConfig


def bench_trials(dataset: Path, trials: int, steps: int, envs: int) -> list[Trial]:
    base = {
        "stage": HAND.name,
        "max_steps": steps,
        "num_envs": envs,
        "checkpoint_every": steps,
        "eval_episodes": 20,
        "ppo": {"buffer_size": 2048, "time_horizon": 32},
        "network": {"sequence_length": 32},
        "pretrain": {"epochs": 5},
    }
    return [
        Trial(
            "bench", "bench", from_dict(TrainConfig, dict(base, seed=seed)), str(dataset), None, 20, (1241,)
        )
        for seed in range(trials)
    ]


def _timed(run) -> float:
    started = time.perf_counter()
    run()
    return time.perf_counter() - started


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _vrdemo() -> str:
    beside = Path(sys.executable).with_name("vrdemo")
    return str(beside) if beside.is_file() else (shutil.which("vrdemo") or "vrdemo")


def by_hand(planned: list[tuple[str, Trial]], store: Path, progress=None) -> list[tuple[float, float]]:
    """`vrdemo train` then `vrdemo eval` per trial into a fresh `store`; each trial's test figure (mean, std)."""
    env = dict(os.environ, VRDEMO_HOME=str(store))
    figures = []
    for number, (key, trial) in enumerate(planned, start=1):
        config = store / f"{key}.yaml"
        config.parent.mkdir(parents=True, exist_ok=True)
        config.write_text(yaml.safe_dump(to_dict(trial.config), sort_keys=False))
        train = [
            _vrdemo(),
            "train",
            "--stage",
            trial.config.stage,
            "--config",
            str(config),
            "--dataset",
            str(trial.dataset),
            "--run",
            key,
        ]
        subprocess.run(train, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        version = (
            store / "policies" / trial.config.stage / f"v{number}"
        )  # a fresh store numbers them in order
        test = [
            _vrdemo(),
            "eval",
            "--stage",
            trial.config.stage,
            "--policy",
            str(version),
            "--episodes",
            str(trial.episodes),
            *[arg for seed in trial.eval_seeds for arg in ("--seeds", str(seed))],
            "--out",
            str(store / "eval" / key),
        ]
        subprocess.run(test, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        figures.append(tuple(json.loads((store / "eval" / key / "eval.json").read_text())["overall"]))
        if progress is not None:
            progress(1)
    return figures


def bench_experiment(
    dataset: Path, trials: int = 4, steps: int = 16384, envs: int = 16, progress=None
) -> dict:
    planned = [(t.key(vrdemo.code_revision()), t) for t in bench_trials(dataset, trials, steps, envs)]
    home = os.environ.get("VRDEMO_HOME")
    hand_figures, serial_records, ray_outcomes, peak = [], [], {}, {"running": 0}

    def hand() -> None:
        hand_figures.extend(by_hand(planned, store / HAND.name, progress))

    def serial() -> None:
        for key, trial in planned:
            serial_records.append(run_trial(trial, key, str(store / "serial")))
            if progress is not None:
                progress(1)

    def on_status(status) -> None:
        peak["running"] = max(peak["running"], status.count("running"))

    def on_ray() -> None:
        ray_outcomes.update(RayRunner(threads=1).run(planned, store / "ray", on_status))
        if progress is not None:
            progress(trials)

    with tempfile.TemporaryDirectory(prefix="vrdemo-bench-experiment-") as root:
        store = Path(root)
        try:
            children = _children_cpu_s()
            hand_s = _timed(hand)
            hand_cpu = _children_cpu_s() - children
            cpu = time.process_time()
            serial_s = _timed(serial)
            serial_cpu = time.process_time() - cpu
            ray_s = _timed(on_ray)
        finally:
            if home is None:
                os.environ.pop("VRDEMO_HOME", None)
            else:
                os.environ["VRDEMO_HOME"] = home
    failed = [o.error for o in ray_outcomes.values() if o.state != "done"]
    same = not failed and all(  # none failed: each has its record
        tuple(cast(dict, ray_outcomes[key].record)["test"]["overall"]) == tuple(r["test"]["overall"]) == h
        for (key, _), r, h in zip(planned, serial_records, hand_figures)
    )
    ray_cpu = sum(o.record["cpu_s"] for o in ray_outcomes.values() if o.record)
    # cores used = CPU seconds of the trials' processes / wall time (another job on the machine lowers it)
    return {
        "trials": trials,
        "steps": steps,
        "envs": envs,
        "cores": os.cpu_count(),
        "hand_s": hand_s,
        "serial_s": serial_s,
        "ray_s": ray_s,
        "ratio": ray_s / hand_s,
        "ratio_in_process": ray_s / serial_s,
        "hand_cores": hand_cpu / hand_s,
        "serial_cores": serial_cpu / serial_s,
        "ray_cores": ray_cpu / ray_s,
        "peak_running": peak["running"],
        "same_figures": same,
        "failed": failed,
    }

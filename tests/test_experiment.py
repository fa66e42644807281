"""Experiments on Ray: a real local cluster (a head and a worker node started with `ray start`),
trials equal to serial runs, a killed worker, failing trials, a re-run, bad grids, training-seed aggregation."""

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
import ray  # noqa: F401  (these tests need the `ray` extra: a missing one fails here, not as a skip)
import torch
import yaml
from typer.testing import CliRunner

import vrdemo
from vrdemo.cli import app
from vrdemo.config import ConfigError, to_dict
from vrdemo.evaluation.experiment import Outcome, Row, Trial, aggregate
from vrdemo.evaluation.experiment_ray import RayRunner
from vrdemo.evaluation.experiment_sweep import load_sweep, markdown, run_sweep, sweep_trials
from vrdemo.evaluation.protocol import run_eval
from vrdemo.evaluation.table1 import markdown as table1_markdown
from vrdemo.policies.checkpoint import load_policy
from vrdemo.policies.config import TrainConfig
from vrdemo.policies.run import train_stage

RAY = str(Path(sys.executable).with_name("ray"))
TINY = {
    "stage": "hand",
    "max_steps": 3072,
    "num_envs": 2,
    "checkpoint_every": 512,
    "eval_episodes": 4,
    "ppo": {"buffer_size": 512, "time_horizon": 32, "batch_size": 64},
    "network": {"sequence_length": 32},
    "pretrain": {"epochs": 2},
}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ray_start(args: list[str], log: Path, env: dict) -> subprocess.Popen:
    # --block keeps `ray start` in the foreground, owning the node's processes: ending its
    # process group ends exactly this node (never `ray stop`, which ends every Ray on the machine).
    common = ["--num-cpus=1", "--object-store-memory=80000000", "--disable-usage-stats", "--block"]
    return subprocess.Popen(
        [RAY, "start", *args, *common],
        env=env,
        stdout=log.open("w"),
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )


def _stop(process: subprocess.Popen) -> None:
    os.killpg(process.pid, signal.SIGTERM)
    try:
        process.wait(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()


@pytest.fixture(scope="module")
def cluster():
    """A head and one worker node, 1 CPU each, on free ports. Ray authenticates with a token: the nodes and
    the test's driver read this machine's (~/.ray/auth_token, made here if missing, as an embedded Ray does),
    which a driver process caches once it has used Ray."""
    temp = tempfile.mkdtemp(prefix="ray", dir="/tmp")  # short: Ray's socket paths live under it
    subprocess.run([RAY, "get-auth-token", "--generate"], check=True, capture_output=True)
    env = dict(os.environ, RAY_GRACEFUL_SHUTDOWN_DRAIN_TIMEOUT_S="0")
    address = f"127.0.0.1:{_free_port()}"
    nodes = [
        _ray_start(
            ["--head", f"--port={address.split(':')[1]}", "--include-dashboard=false", f"--temp-dir={temp}"],
            Path(temp) / "head.log",
            env,
        )
    ]
    try:
        _wait_for(
            lambda: (
                subprocess.run(
                    [RAY, "status", f"--address={address}"], env=env, capture_output=True
                ).returncode
                == 0
            ),
            "the head",
        )
        nodes.append(_ray_start([f"--address={address}"], Path(temp) / "worker.log", env))
        _wait_for(lambda: "2 node" in _alive_nodes(address, env), "the worker node")
        yield address
    finally:
        for node in reversed(nodes):
            _stop(node)


def _alive_nodes(address: str, env: dict) -> str:
    out = subprocess.run(
        [RAY, "status", f"--address={address}"], env=env, capture_output=True, text=True
    ).stdout
    active = out.split("Active:")[1].split("Pending:")[0] if "Active:" in out else ""
    return f"{active.count('node_')} node"


def _wait_for(ready, what: str, timeout: float = 90) -> None:
    deadline = time.monotonic() + timeout
    while not ready():
        assert time.monotonic() < deadline, f"{what} did not start within {timeout} s"
        time.sleep(0.5)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    from vrdemo.ingest.pipeline import ingest
    from vrdemo.paths import samples_dir

    return ingest([samples_dir("hand-scripted")], out=tmp_path_factory.mktemp("data") / "hand").version


@pytest.fixture(scope="module")
def stable_code():
    """Trial keys name the code; other work in this checkout must not change it mid-test."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(vrdemo, "code_revision", lambda: "test-revision")
        yield


def _grid(folder: Path, dataset: Path, grid: dict, train_seeds: int = 2) -> Path:
    (folder / "tiny.yaml").write_text(yaml.safe_dump(TINY))
    path = folder / "grid.yaml"
    path.write_text(
        yaml.safe_dump(
            {
                "stage": "hand",
                "base": "tiny.yaml",
                "dataset": str(dataset),
                "train_seeds": train_seeds,
                "episodes": 4,
                "eval_seeds": [1, 2],
                "grid": grid,
            }
        )
    )
    return path


@pytest.mark.slow
def test_a_sweep_on_a_cluster(cluster, dataset, stable_code, tmp_path, monkeypatch):
    """6 tiny trials on the head and worker node, 2 of which fail (torch's Adam refuses a negative learning
    rate); one worker process is killed once its trial has passed a checkpoint. One test, so that one
    cluster serves it wherever pytest-xdist puts it."""
    grid = _grid(tmp_path, dataset, {"ppo.learning_rate": [0.0003, -1.0, 0.001]})
    killed = {}

    def kill_one(status) -> None:
        for key, t in status.trials.items():
            if not killed and t.state == "running" and t.pid and 1536 <= t.steps < t.max_steps:
                os.kill(t.pid, signal.SIGKILL)
                killed[key] = t.steps

    outcomes, rows = run_sweep(
        grid, tmp_path / "out", RayRunner(cluster, poll_s=0.2), tmp_path / "store", on_status=kill_one
    )
    _check_the_killed_trial_resumed(outcomes, killed)
    _check_failed_trials_are_reported_not_retried(outcomes, tmp_path / "out")
    _check_the_table_and_the_experiment_file(tmp_path / "out")
    _check_a_rerun_skips_the_finished_trials(grid, tmp_path, rows)
    monkeypatch.setenv("VRDEMO_HOME", str(tmp_path / "serial"))
    _check_trials_equal_serial_runs([o for o in outcomes if o.state == "done"])


def _check_the_killed_trial_resumed(outcomes, killed) -> None:
    done = [o for o in outcomes if o.state == "done"]
    assert [o.trial.config.ppo.learning_rate for o in done] == [0.0003, 0.0003, 0.001, 0.001], [
        o.error for o in outcomes
    ]
    assert killed, "no trial was seen mid-training to kill its worker"
    [key] = killed
    victim = next(o for o in done if o.key == key)
    assert (
        victim.attempts == 2 and victim.record["resumed_from_step"] >= 512
    )  # Ray started it again; it went on from a checkpoint
    assert all(o.attempts == 1 for o in done if o.key != key)


def _check_failed_trials_are_reported_not_retried(outcomes, out: Path) -> None:
    failed = [o for o in outcomes if o.state == "failed"]
    assert [(o.trial.config.ppo.learning_rate, o.attempts) for o in failed] == [(-1.0, 1), (-1.0, 1)]
    assert all("learning rate" in o.error.lower() for o in failed)
    text = (out / "sweep.md").read_text()
    assert "2 trial(s) failed" in text and "ppo.learning_rate=-1.0, seed 1: ValueError" in text


def _check_the_table_and_the_experiment_file(out: Path) -> None:
    data = json.loads((out / "sweep.json").read_text())
    assert [(t["group"], t["train_seed"], t["state"]) for t in data["trials"]] == [
        ("ppo.learning_rate=0.0003", 0, "done"),
        ("ppo.learning_rate=0.0003", 1, "done"),
        ("ppo.learning_rate=-1.0", 0, "failed"),
        ("ppo.learning_rate=-1.0", 1, "failed"),
        ("ppo.learning_rate=0.001", 0, "done"),
        ("ppo.learning_rate=0.001", 1, "done"),
    ]
    done = [t for t in data["trials"] if t["state"] == "done"]
    assert all(
        Path(t["version"]).is_dir() and t["config"]["ppo"]["learning_rate"] > 0 and "overall" in t["test"]
        for t in done
    )
    assert all("learning rate" in t["error"].lower() for t in data["trials"] if t["state"] == "failed")
    text = (out / "sweep.md").read_text()
    rows = [
        line.split(" | ")[0]
        for line in text.splitlines()
        if line.startswith("| 0.") or line.startswith("| -")
    ]
    assert (
        "| ppo.learning_rate |" in text
        and "per training seed" in text
        and rows == ["| 0.0003", "| -1.0", "| 0.001"]
    )
    assert (out / "sweep_curves.png").stat().st_size > 5_000


def _check_a_rerun_skips_the_finished_trials(grid: Path, folder: Path, first_rows) -> None:
    class Recorder:
        def run(self, trials, store, on_status=None):
            self.trials = trials
            return {key: Outcome(trial, key, "failed", error="again") for key, trial in trials}

    runner = Recorder()
    outcomes, rows = run_sweep(grid, folder / "again", runner, folder / "store")
    assert [t.config.ppo.learning_rate for _, t in runner.trials] == [
        -1.0,
        -1.0,
    ]  # only the failed ones run again
    assert [o.skipped for o in outcomes] == [True, True, False, False, True, True]
    assert [r.overall for r in rows if r.failed == 0] == [r.overall for r in first_rows if r.failed == 0]


def _check_trials_equal_serial_runs(done) -> None:
    for o in done:  # what `vrdemo train` and `vrdemo eval` give, one after another in this process
        report = train_stage(o.trial.config, dataset=Path(o.trial.dataset))
        test = run_eval("hand", report.version, o.trial.episodes, o.trial.eval_seeds).to_dict()
        serial = _figures(report.version, {k: v for k, v in test.items() if k not in ("failures", "policy")})
        on_ray = _figures(o.record["version"], {k: v for k, v in o.record["test"].items() if k != "policy"})
        assert _same(serial, on_ray), o.trial.label


def _figures(version: Path, test: dict) -> dict:
    metrics = json.loads((Path(version) / "metrics.json").read_text())
    history = [{k: v for k, v in row.items() if k != "wall_s"} for row in metrics["history"]]
    net, _ = load_policy(Path(version) / "hand.pt", stage="hand")
    return {
        "history": history,
        "train_eval": metrics["eval"],
        "weights": {k: v.clone() for k, v in net.state_dict().items()},
        "test": json.loads(json.dumps(test)),
    }


def _same(a: dict, b: dict) -> bool:
    weights = a["weights"].keys() == b["weights"].keys() and all(
        torch.equal(a["weights"][k], b["weights"][k]) for k in a["weights"]
    )
    return (
        weights
        and a["history"] == b["history"]
        and a["train_eval"] == b["train_eval"]
        and a["test"] == b["test"]
    )


# ------------------------------------------------------------------ without a cluster
@pytest.mark.parametrize(
    "grid, message",
    [
        (
            {"ppo.learnin_rate": [0.1]},
            "grid key 'ppo.learnin_rate' is not a training config key; did you mean ppo.learning_rate",
        ),
        ({"bc.strength": []}, "grid key 'bc.strength' has no values"),
        ({"ppo.learning_rate": ["fast"]}, "grid key 'ppo.learning_rate', value 'fast'"),
        ({"network.lstm": [1]}, "grid key 'network.lstm', value 1"),
        ({"max_steps": 1000}, "grid key 'max_steps': expected a list of values"),
        ({"seed": [1, 2]}, "grid key 'seed' cannot be swept here"),
        ({"bc.strength": [0.1, 0.2, 0.1]}, "grid key 'bc.strength': the value 0.1 is given twice"),
    ],
)
def test_bad_grids_are_refused_naming_the_key(tmp_path, dataset, grid, message):
    path = _grid(tmp_path, dataset, grid)
    with pytest.raises(ConfigError, match="grid key") as info:
        load_sweep(path)
    assert message in str(info.value) and str(path) in str(info.value)


def test_the_cli_refuses_a_bad_grid_and_a_missing_ray_names_the_extra(tmp_path, dataset, monkeypatch):
    result = CliRunner().invoke(
        app, ["experiment", "sweep", str(_grid(tmp_path, dataset, {"ppo.gamma": []}))]
    )
    assert result.exit_code == 2 and "'ppo.gamma' has no values" in result.output
    monkeypatch.setitem(sys.modules, "ray", None)  # as if the extra were not installed
    result = CliRunner().invoke(
        app,
        ["experiment", "sweep", str(_grid(tmp_path, dataset, {"ppo.gamma": [0.99]})), "--address", "auto"],
    )
    assert result.exit_code == 2 and "pip install -e '.[ray]'" in " ".join(result.output.split())


def _variants_grid(folder: Path, dataset: Path, variants: dict, grid: dict | None = None) -> Path:
    path = _grid(folder, dataset, grid or {})
    data = yaml.safe_load(path.read_text())
    data["variants"] = variants
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_variants_change_one_thing_each_and_cross_the_grid(tmp_path, dataset):
    variants = {"base": {}, "short λ": {"ppo.lambd": 0.8}, "two": {"ppo.num_epoch": 1, "bc.strength": 0.3}}
    path = _variants_grid(tmp_path, dataset, variants, {"ppo.gamma": [0.9, 0.99]})
    sweep, trials = sweep_trials(path)
    assert len(trials) == 3 * 2 * 2  # variants x grid values x training seeds
    groups = list(dict.fromkeys(t.group for t in trials))
    assert groups[:3] == ["base, ppo.gamma=0.9", "base, ppo.gamma=0.99", "short λ, ppo.gamma=0.9"]
    by_group = {t.group: t.config for t in trials}
    base, short, two = (
        by_group["base, ppo.gamma=0.99"],
        by_group["short λ, ppo.gamma=0.99"],
        by_group["two, ppo.gamma=0.9"],
    )
    assert base.ppo.lambd == 0.95 and short.ppo.lambd == 0.8
    assert to_dict(short) | {"ppo": to_dict(short)["ppo"] | {"lambd": 0.95}} == to_dict(
        base
    )  # nothing else moved
    assert (two.ppo.num_epoch, two.bc.strength, two.ppo.gamma) == (1, 0.3, 0.9)
    # the table names each variant and what it changes, read from hand-made results
    outcomes = [Outcome(t, t.key("c"), "done") for t in trials]
    rows = [Row(g, (0.5, 0.1), {}, {}, [], 1.0) for g in groups]
    text = markdown(path, sweep, outcomes, rows)
    assert "| variant | changes | ppo.gamma | all |" in text
    assert "| short λ | ppo.lambd=0.8 | 0.9 | 50.0% ± 10.0 |" in text
    assert (
        "| base | (the base) | 0.99 |" in text and "| two | ppo.num_epoch=1, bc.strength=0.3 | 0.9 |" in text
    )
    # variants alone, without a grid
    _, alone = sweep_trials(_variants_grid(tmp_path, dataset, {"a": {}, "b": {"ppo.gamma": 0.9}}))
    assert [t.group for t in alone] == ["a", "a", "b", "b"] and alone[2].config.ppo.gamma == 0.9


@pytest.mark.parametrize(
    "variants, message",
    [
        (
            {"x": {"ppo.learnin_rate": 0.1}},
            "variant 'x': key 'ppo.learnin_rate' is not a training config key",
        ),
        ({"x": {"ppo.learning_rate": "fast"}}, "variant 'x': config.ppo"),
        ({"x": [0.1]}, "variant 'x': expected a mapping of config keys to values"),
        ({"x": {"seed": 3}}, "variant 'x': key 'seed' cannot be swept here"),
    ],
)
def test_bad_variants_are_refused_naming_the_variant(tmp_path, dataset, variants, message):
    path = _variants_grid(tmp_path, dataset, variants)
    with pytest.raises(ConfigError) as info:
        load_sweep(path)
    assert message in str(info.value) and str(path) in str(info.value)


def test_grid_points_cross_keys_and_seeds(tmp_path, dataset):
    path = _grid(tmp_path, dataset, {"bc.strength": [0.1, 0.2, 0.3], "ppo.num_epoch": [1, 3]}, train_seeds=3)
    _, trials = sweep_trials(path)
    assert len(trials) == 18 and len({t.key("c") for t in trials}) == 18
    assert trials[0].group == "bc.strength=0.1, ppo.num_epoch=1" and [t.config.seed for t in trials[:3]] == [
        0,
        1,
        2,
    ]
    assert (
        trials[5].config.bc.strength == 0.1
        and trials[5].config.ppo.num_epoch == 3
        and trials[5].config.max_steps == TINY["max_steps"]
    )


def _outcome(group: str, seed: int, overall, groups, state="done") -> Outcome:
    cfg = TrainConfig(seed=seed)
    record = {
        "train_seed": seed,
        "version": f"v{seed}",
        "train": {"minutes": 2.0},
        "test": {"overall": list(overall), "groups": {k: list(v) for k, v in groups.items()}, "extra": {}},
    }
    return Outcome(
        Trial("t", group, cfg),
        f"k{group}{seed}",
        state,
        record if state == "done" else None,
        None if state == "done" else "boom",
    )


def test_training_seeds_aggregate_to_mean_and_std_of_each_seeds_mean():
    outcomes = [
        _outcome("PPO", 0, (0.80, 0.02), {"cube": (0.7, 0.1)}),
        _outcome("PPO", 1, (0.90, 0.04), {"cube": (0.9, 0.0)}),
        _outcome("PPO+GAIL", 0, (0.50, 0.03), {"cube": (0.4, 0.05)}),
        _outcome("PPO+GAIL", 1, (0, 0), {}, state="failed"),
    ]
    a, b = aggregate(outcomes)
    assert (
        a.group == "PPO"
        and a.overall == pytest.approx((0.85, 0.05))
        and a.groups["cube"] == pytest.approx((0.8, 0.1))
    )
    assert [s["train_seed"] for s in a.per_seed] == [0, 1] and a.minutes == 4.0 and a.failed == 0
    assert (
        b.overall == (0.50, 0.03) and b.failed == 1
    )  # one seed: its mean ± std over the test seeds, as `vrdemo eval` says
    text = table1_markdown([a, b], 200, (1241, 824, 3567), train_seeds=2)
    assert (
        "| PPO | 85.0% ± 5.0 (60.8%) |" in text
        and "s0 80.0%, s1 90.0%" in text
        and "per training seed" in text
    )
    assert "s0 50.0% (1 failed)" in text
    (bc,) = aggregate([_outcome("BC pretraining only", 0, (0.7, 0.01), {"cube": (0.6, 0.0)})])
    line = next(x for x in table1_markdown([bc], 200, (1,)).splitlines() if x.startswith("| BC pretraining"))
    assert "| 70.0% ± 1.0 |" in line and "None" not in line  # no paper figure to put beside


def test_the_shipped_grid_loads_and_the_docs_name_every_grid_file_key():
    import dataclasses

    from vrdemo.evaluation.experiment_sweep import SweepConfig
    from vrdemo.paths import PROJECT_ROOT

    sweep, base = load_sweep(PROJECT_ROOT / "policies" / "sweep-lr.yaml")
    assert (
        sweep.train_seeds == 3
        and base.stage == "hand"
        and sweep.grid["ppo.learning_rate"] == [0.0001, 0.0003]
    )
    docs = (PROJECT_ROOT / "docs" / "experiments.md").read_text()
    assert all(f"| `{f.name}` |" in docs for f in dataclasses.fields(SweepConfig))
    grids = [
        path
        for path in sorted((PROJECT_ROOT / "policies").glob("*.yaml"))
        if {"grid", "variants"} & set(yaml.safe_load(path.read_text()))
    ]
    assert len(grids) >= 5  # every grid file the docs give as a command loads, base and keys checked
    for path in grids:
        sweep, base = load_sweep(path)
        assert sweep.grid or sweep.variants, path


def test_table1_trains_each_combination_with_each_training_seed(tmp_path):
    from vrdemo.evaluation.table1 import COMBINATIONS, table1_trials

    base = TrainConfig(seed=5)
    trials = table1_trials(base, tmp_path, episodes=10, seeds=(1, 2), train_seeds=3)
    assert len(trials) == 3 * len(COMBINATIONS) and len({t.key("c") for t in trials}) == len(trials)
    ppo = [t for t in trials if t.group == "PPO"]
    assert [t.config.seed for t in ppo] == [5, 6, 7] and all(
        t.config.algorithm == "ppo" and t.config.pretrain.epochs == 0 for t in ppo
    )
    assert base.seed == 5 and all(t.episodes == 10 and t.eval_seeds == (1, 2) for t in trials)
    bc_only = [t for t in trials if t.group == "BC pretraining only"]
    assert len(bc_only) == 3 and all(
        t.config.max_steps == 0 and t.config.pretrain.epochs > 0 for t in bc_only
    )
    assert all(t.config.max_steps == base.max_steps for t in trials if t.group != "BC pretraining only")


def test_the_progress_counts_trials_by_state_and_their_steps():
    from vrdemo.evaluation.experiment_ray import ExperimentStatus, TrialStatus

    status = ExperimentStatus(
        {
            "a": TrialStatus("a", 1000, "done", 1000),
            "b": TrialStatus("b", 1000, "running", 300),
            "c": TrialStatus("c", 1000),
            "d": TrialStatus("d", 1000, "failed", 20),
        }
    )
    assert status.summary() == "1 pending · 1 running · 1 done · 1 failed"
    assert (status.steps, status.total_steps) == (
        2300,
        4000,
    )  # a failed trial's steps count as done: nothing is left of it to run


def test_a_store_uri_is_refused(tmp_path):
    result = CliRunner().invoke(app, ["experiment", "table1", "--store", "s3://bucket/vrdemo"])
    assert result.exit_code == 2 and "URIs are not read directly" in " ".join(result.output.split())

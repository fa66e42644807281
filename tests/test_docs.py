"""Run records, the pages generated from them (docs/results.md, README.md's table, docs/cli.md), the docs check."""

import importlib.util
import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from vrdemo.cli import app
from vrdemo.config import ConfigError
from vrdemo.evaluation.paper import PAPER
from vrdemo.evaluation.records import (
    Provenance,
    RecordRow,
    RunRecord,
    from_eval,
    from_experiment,
    load_record,
    load_records,
    record_text,
    write_record,
)
from vrdemo.evaluation.results_page import (
    README_BEGIN,
    README_END,
    build_pages,
    results_markdown,
    slug,
    write_pages,
)
from vrdemo.paths import PROJECT_ROOT

runner = CliRunner()


def _check_docs():
    spec = importlib.util.spec_from_file_location("check_docs", PROJECT_ROOT / "tools" / "check_docs.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# ------------------------------------------------------------------ the published pages are current
def test_results_page_and_readme_table_are_built_from_the_records(tmp_path):
    written = write_pages(PROJECT_ROOT, out=tmp_path)  # regenerated aside: the working tree is not touched
    assert [p.relative_to(tmp_path).as_posix() for p in written] == ["docs/results.md", "README.md"]
    for relative in ("docs/results.md", "README.md"):
        assert (tmp_path / relative).read_text() == (PROJECT_ROOT / relative).read_text(), (
            f"{relative} is out of date with docs/results/*.json: run `vrdemo report results`"
        )


def test_cli_reference_is_current():
    from vrdemo.cli.report import cli_reference

    assert cli_reference() == (PROJECT_ROOT / "docs" / "cli.md").read_text(), (
        "docs/cli.md is out of date with the command line: run `vrdemo report cli`"
    )


def test_every_record_loads_and_every_claim_has_the_papers_figure():
    records = load_records(PROJECT_ROOT / "docs" / "results")
    assert records
    claims = [row for record in records.values() for row in record.rows if row.claim]
    assert claims and all(row.paper in PAPER for row in claims)
    for record in records.values():
        assert record.provenance.command and record.provenance.date and record.provenance.recorded_from
        assert all((PROJECT_ROOT / "docs" / curve).is_file() for curve in record.curves)


def test_the_docs_check_passes_on_the_repository():
    check = _check_docs()
    assert check.check_links(PROJECT_ROOT) == []
    assert check.check_commands(PROJECT_ROOT) == []


# ------------------------------------------------------------------ the docs check finds what is wrong
def test_the_docs_check_reports_broken_links_pictures_and_commands(tmp_path):
    (tmp_path / "docs" / "img").mkdir(parents=True)
    (tmp_path / "docs" / "img" / "there.png").write_bytes(b"png")
    (tmp_path / "docs" / "page.md").write_text(
        "# A page\n\n## Its part\n\n![ok](img/there.png) ![gone](img/gone.png)\n"
    )
    (tmp_path / "README.md").write_text(
        "\n".join(
            [
                "[fine](docs/page.md#its-part) [no file](docs/missing.md) [no heading](docs/page.md#nowhere)",
                "[web](https://example.org/x) `[in code](nowhere.md)`",
                "```",
                "make demo",
                "vrdemo eval --policy policies/hand/v1 --seeds 1 2   # a comment",
                "vrdemo nosuch --x 1",
                "vrdemo train --stage hand \\",
                "    --no-such-option 3",
                "```",
            ]
        )
    )
    check = _check_docs()
    links = check.check_links(tmp_path)
    assert len(links) == 3, links
    assert any("docs/missing.md does not exist" in p for p in links)
    assert any("has no heading #nowhere" in p for p in links)
    assert any("picture img/gone.png does not exist" in p and p.startswith("docs/page.md:5") for p in links)
    commands = check.check_commands(tmp_path)
    assert len(commands) == 2, commands
    assert commands[0].startswith("README.md:6: `vrdemo nosuch --x 1` does not parse")
    assert commands[1].startswith("README.md:7:") and "--no-such-option" in commands[1]
    assert check.main([str(tmp_path)]) == 1


def test_slug_is_githubs_anchor():
    assert slug("Novel objects at friction 0.6") == "novel-objects-at-friction-06"
    assert slug("Table I, from the scripted operator's demonstrations") == (
        "table-i-from-the-scripted-operators-demonstrations"
    )
    assert slug("vrdemo experiment table1") == "vrdemo-experiment-table1"


# ------------------------------------------------------------------ records from runs
EVAL = {
    "stage": "hand",
    "policy": "policies/hand/v7/hand.pt",
    "seeds": [1241, 824],
    "episodes": 10,
    "overall": [0.85, 0.05],
    "groups": {"cube": [0.9, 0.1], "sphere": [0.8, 0.0]},
    "extra": {},
    "per_seed": [
        {"seed": 1241, "success": 0.9, "groups": {"cube": 1.0, "sphere": 0.8}},
        {"seed": 824, "success": 0.8, "groups": {"cube": 0.8, "sphere": 0.8}},
    ],
    "failures": [],
}


def _provenance(command="vrdemo eval --policy policies/hand/v7", date="2026-12-20"):
    return Provenance([command], "0.1.0+gabc", "a machine, 2 cores", date, "run: eval.json")


def test_a_record_from_an_eval_round_trips_and_keeps_what_a_person_wrote(tmp_path):
    path = tmp_path / "hand-x.json"
    record = from_eval(EVAL, "the default hand policy", _provenance())
    assert (
        record.rows[0].per_test_seed[1].seed == 824 and record.rows[0].per_test_seed[1].groups["cube"] == 0.8
    )
    write_record(record, path)
    assert load_record(path) == record
    edited = load_record(path)
    edited.title, edited.notes = "The default hand policy", ["one training seed"]
    edited.rows[0].claim, edited.rows[0].paper = "Hand stage", "table1/PPO+GAIL+BC (0.1)"
    edited.rows.append(RecordRow(name="an older row", overall=(0.5, None)))
    path.write_text(record_text(edited))  # as a person edits the file
    again = dict(EVAL, overall=[0.95, 0.01])
    write_record(from_eval(again, "the default hand policy", _provenance(date="2026-12-21")), path)
    merged = load_record(path)
    assert merged.title == "The default hand policy" and merged.notes == ["one training seed"]
    assert merged.provenance.date == "2026-12-21"
    new, old = merged.rows
    assert (
        new.overall == (0.95, 0.01) and new.claim == "Hand stage" and new.paper == "table1/PPO+GAIL+BC (0.1)"
    )
    assert old.name == "an older row" and old.provenance is not None and old.provenance.date == "2026-12-20"
    assert not list(tmp_path.glob(".*.part"))


def test_a_record_from_an_experiment_has_a_row_per_group_and_each_training_seed():
    from vrdemo.evaluation.experiment import Outcome, Trial, aggregate, experiment_json
    from vrdemo.policies.config import TrainConfig

    outcomes = []
    for seed, success in ((0, 0.8), (1, 0.9)):
        config = TrainConfig()
        config.seed = seed
        trial = Trial("table1", "PPO", config, "datasets/hand/v1", None, 10, (1241, 824))
        test = {k: v for k, v in dict(EVAL, overall=[success, 0.02]).items() if k != "failures"}
        record = {
            "version": f"policies/hand/v{seed + 3}",
            "run": "runs/x",
            "resumed_from_step": 0,
            "train_seed": seed,
            "train": {"steps": 1024, "minutes": 1.5, "success": success, "by_group": {}},
            "test": test,
        }
        outcomes.append(Outcome(trial, f"k{seed}", "done", record))
    data = json.loads(json.dumps(experiment_json("table1", outcomes, aggregate(outcomes), Path("."))))
    record = from_experiment(data, _provenance("vrdemo experiment table1 --only PPO --train-seeds 2"))
    (row,) = record.rows
    assert row.name == "PPO" and row.overall == pytest.approx((0.85, 0.05))
    assert [(s.seed, s.overall[0]) for s in row.per_train_seed] == [(0, 0.8), (1, 0.9)]
    assert row.paper == "table1/PPO" and row.minutes == 3.0 and row.steps == 1024
    assert record.kind == "experiment" and record.protocol.test_seeds == [1241, 824]


def test_a_broken_record_is_refused_with_its_file_named(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": 1, "rows": [{"name": "a", "overall": [0.5, NaN]}]}')
    with pytest.raises(ConfigError, match="bad.json: not a run record"):
        load_record(bad)
    bad.write_text(json.dumps({"format": 1, "rows": [{"name": "a", "paper": "table9/PPO"}]}))
    with pytest.raises(ConfigError, match=r"bad.json.*table9/PPO.*not a figure of the paper"):
        load_record(bad)
    bad.write_text(json.dumps({"format": 1, "stage": "hand", "colour": "red"}))
    with pytest.raises(ConfigError, match="unknown key.*colour"):
        load_record(bad)


def test_report_record_writes_a_record_from_an_eval_json_and_refuses_garbage(tmp_path):
    run = tmp_path / "eval.json"
    run.write_text(json.dumps(EVAL))
    out = tmp_path / "results" / "r.json"
    result = runner.invoke(
        app, ["report", "record", str(run), "--out", str(out), "--command", "vrdemo eval --policy x"]
    )
    assert result.exit_code == 0, result.output
    record = load_record(out)
    assert record.rows[0].name == "v7" and record.provenance.command == ["vrdemo eval --policy x"]
    assert record.provenance.code is None and record.provenance.machine is None  # not taken from this machine
    run.write_text('{"stage": ')
    result = runner.invoke(app, ["report", "record", str(run), "--out", str(out)])
    assert result.exit_code == 2 and "eval.json: not JSON" in result.output
    assert load_record(out) == record  # nothing written is lost


def test_report_record_makes_one_row_of_a_recipes_training_seeds(tmp_path):
    """LeRobot policies (lerobot-train's pretrained_model folders) tested by `vrdemo eval`: each
    eval.json is a training seed, the seed read from the policy's train_config.json."""
    runs = []
    for seed, success in ((0, 0.6), (1, 0.8), (2, 0.7)):
        model = tmp_path / f"act-s{seed}" / "pretrained_model"
        model.mkdir(parents=True)
        (model / "train_config.json").write_text(
            json.dumps({"seed": seed, "steps": 2000, "dataset": {"root": "/data/hand/v1"}})
        )
        run = tmp_path / f"eval-s{seed}.json"
        groups = {"cube": [success + 0.1, 0.0], "sphere": [success - 0.1, 0.0]}
        run.write_text(json.dumps(dict(EVAL, policy=str(model), overall=[success, 0.02], groups=groups)))
        runs.append(str(run))
    out = tmp_path / "results" / "cmp.json"
    args = ["report", "record", *runs, "--out", str(out), "--name", "ACT", "--train-seeds"]
    result = runner.invoke(app, [*args, "--minutes", "8", "--minutes", "9", "--minutes", "10.25"])
    assert result.exit_code == 0, result.output
    (row,) = load_record(out).rows
    assert row.name == "ACT" and row.overall == pytest.approx((0.7, 0.0816), abs=1e-4)
    assert row.groups["cube"] == pytest.approx((0.8, 0.0816), abs=1e-4)
    assert [(s.seed, s.minutes) for s in row.per_train_seed] == [(0, 8.0), (1, 9.0), (2, 10.2)]
    assert row.minutes == 27.2 and row.steps == 2000 and row.dataset == "/data/hand/v1"
    assert "s1 80.0% ± 2.0 (9.0 min)" in results_markdown({"cmp": load_record(out)})

    result = runner.invoke(app, [*args[:-1], "--minutes", "8"])  # several evals, no --train-seeds
    assert result.exit_code == 2 and "--train-seeds" in result.output
    result = runner.invoke(app, [*args, "--minutes", "8"])
    assert result.exit_code == 2 and "1 training times for 3 evals" in result.output
    result = runner.invoke(
        app, ["report", "record", runs[0], runs[0], "--out", str(out), "--name", "A", "--train-seeds"]
    )
    assert result.exit_code == 2 and "another training seed" in result.output
    other = tmp_path / "other.json"
    other.write_text(json.dumps(dict(json.loads(Path(runs[1]).read_text()), episodes=50)))
    result = runner.invoke(
        app, ["report", "record", runs[0], str(other), "--out", str(out), "--name", "A", "--train-seeds"]
    )
    assert result.exit_code == 2 and "differ in episodes" in result.output
    assert load_record(out).rows[0].minutes == 27.2  # nothing written is lost


def test_eval_record_option_writes_the_runs_figures(tmp_path):
    import torch

    from vrdemo.policies.checkpoint import save_policy
    from vrdemo.policies.config import NetworkConfig
    from vrdemo.policies.networks import PolicyNet

    torch.manual_seed(0)
    save_policy(tmp_path / "hand.pt", PolicyNet(38, (3,) * 8, NetworkConfig(), 1), "hand", 38, {})
    out = tmp_path / "rec.json"
    result = runner.invoke(
        app,
        [
            "eval",
            "--policy",
            str(tmp_path / "hand.pt"),
            "--episodes",
            "4",
            "--seeds",
            "3",
            "--out",
            str(tmp_path / "e"),
            "--record",
            str(out),
        ],
    )
    assert result.exit_code == 0, result.output
    record = load_record(out)
    report = json.loads((tmp_path / "e" / "eval.json").read_text())
    assert record.rows[0].overall == tuple(report["overall"]) and record.protocol.episodes == 4
    assert record.provenance.command[0].split()[0] == "vrdemo" and record.provenance.machine
    assert record.provenance.recorded_from == f"run: {tmp_path / 'e' / 'eval.json'}"


# ------------------------------------------------------------------ the generator is general
def test_a_new_record_becomes_a_section_and_a_summary_row(tmp_path):
    record = RunRecord(
        title="A new stage figure",
        stage="lift",
        summary="What it shows.",
        provenance=_provenance("vrdemo finetune --stage lift --skill policies/hand/v1/hand.pt"),
        rows=[
            RecordRow(
                name="from 3 demonstrations",
                overall=(0.9, 0.01),
                groups={"side": (0.95, 0.01), "wrist-cam": (0.7, None)},
                extra={"p_grasp": (0.99, 0.0)},
                claim="Lift stage from 3 demonstrations",
                paper="lift",
            )
        ],
        curves=["img/new.png"],
    )
    text = results_markdown({"lift-new": record})
    summary = text.split("## Summary", 1)[1].split("##", 1)[0]
    assert (
        "[Lift stage from 3 demonstrations](#a-new-stage-figure) | **90.0% ± 1.0** | 83.8% (section IV-B) | +6.2"
        in summary
    )
    assert "`vrdemo finetune --stage lift --skill policies/hand/v1/hand.pt`" in summary
    assert "## Lift stage" in text and "### A new stage figure" in text and "## Hand stage" not in text
    assert "| from 3 demonstrations | **90.0% ± 1.0** | 95.0% ± 1.0 | 70.0% | 99.0% ± 0.0 |" in text
    assert "![A new stage figure: training curves](img/new.png)" in text
    (tmp_path / "docs" / "results").mkdir(parents=True)
    write_record(record, tmp_path / "docs" / "results" / "lift-new.json")
    (tmp_path / "README.md").write_text("# x\n")
    with pytest.raises(ConfigError, match="markers are missing"):
        build_pages(tmp_path)
    (tmp_path / "README.md").write_text(f"# x\n{README_BEGIN}\nold\n{README_END}\nafter\n")
    readme = build_pages(tmp_path).readme
    assert "old" not in readme and readme.endswith(f"{README_END}\nafter\n")
    assert "[Lift stage from 3 demonstrations](docs/results.md#a-new-stage-figure)" in readme


def test_report_results_check_fails_when_a_record_changes(tmp_path):
    shutil.copytree(PROJECT_ROOT / "docs" / "results", tmp_path / "docs" / "results")
    shutil.copy(PROJECT_ROOT / "README.md", tmp_path / "README.md")
    shutil.copy(PROJECT_ROOT / "docs" / "results.md", tmp_path / "docs" / "results.md")
    assert runner.invoke(app, ["report", "results", "--root", str(tmp_path), "--check"]).exit_code == 0
    first = sorted((tmp_path / "docs" / "results").glob("*.json"))[0]
    record = load_record(first)
    record.rows[0].overall = (0.123, 0.004)
    first.write_text(record_text(record))
    result = runner.invoke(app, ["report", "results", "--root", str(tmp_path), "--check"])
    assert result.exit_code == 1 and "docs/results.md" in result.output
    assert runner.invoke(app, ["report", "results", "--root", str(tmp_path)]).exit_code == 0
    assert "12.3% ± 0.4" in (tmp_path / "docs" / "results.md").read_text()


def test_experiment_record_option_writes_the_experiments_rows(tmp_path, monkeypatch):
    from vrdemo.evaluation import table1
    from vrdemo.evaluation.experiment import Outcome, Trial, aggregate, experiment_json
    from vrdemo.policies.config import TrainConfig

    def fake_run_table1(base, dataset, out, episodes, **kwargs):  # the experiment's files, without training
        test = {k: v for k, v in EVAL.items() if k != "failures"}
        record = {
            "version": "policies/hand/v3",
            "run": "runs/x",
            "resumed_from_step": 0,
            "train_seed": 0,
            "train": {"steps": 1024, "minutes": 2.0, "success": 0.85, "by_group": {}},
            "test": test,
        }
        trial = Trial("table1", "PPO+BC (0.1)", TrainConfig(), str(dataset), None, 10, (1241, 824))
        outcomes = [Outcome(trial, "k", "done", record)]
        out.mkdir(parents=True, exist_ok=True)
        (out / "table1.json").write_text(
            json.dumps(experiment_json("table1", outcomes, aggregate(outcomes), out))
        )
        (out / "table1.md").write_text("| PPO+BC (0.1) |\n")

    monkeypatch.setattr(table1, "run_table1", fake_run_table1)
    record_path = tmp_path / "docs" / "results" / "t1.json"
    args = ["experiment", "table1", "--dataset", "datasets/hand/v1", "--out", str(tmp_path / "t1")]
    result = runner.invoke(app, [*args, "--record", str(record_path)])
    assert result.exit_code == 0, result.output
    record = load_record(record_path)
    assert [r.name for r in record.rows] == ["PPO+BC (0.1)"] and record.rows[0].paper == "table1/PPO+BC (0.1)"
    assert record.provenance.recorded_from == f"run: {tmp_path / 't1' / 'table1.json'}"
    assert record.kind == "experiment" and record.rows[0].per_train_seed[0].overall == (0.85, 0.05)

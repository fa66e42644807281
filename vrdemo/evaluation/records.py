"""Run records: one published figure set each, with what a reader needs to trust and reproduce it.

A record (`docs/results/NAME.json`) holds the command lines that made the figures, the code
revision, the machine, the date, the test protocol, and one row per policy or experiment row:
mean ± std overall, per object or task, the stage's rates, each seed's figure, and the policy's
and dataset's fingerprints where the run knew them. `vrdemo eval --record FILE` and
`vrdemo experiment table1|sweep --record FILE` write one from the run itself (`from_eval`,
`from_experiment`); `vrdemo report record RUN.json` from an eval.json, table1.json or sweep.json
written earlier, and `vrdemo report record EVAL.json EVAL.json ...` one row from the evals of
one training recipe's seeds (`from_seed_evals`: a policy trained outside vrdemo, such as
`lerobot-train`'s, whose runs no vrdemo experiment made). `vrdemo report results` builds docs/results.md and README.md's table from them
(`results_page`), so a figure is written once.

Writing a run into an existing record keeps what a person wrote there (title, summary, notes,
curves, each row's claim and paper figure, the order of rows) and the rows this run did not
make, each with the provenance it had; figures themselves are only ever the run's.

Success rates are fractions (0.916 is 91.6%), as in eval.json.
"""

from __future__ import annotations

import datetime
import os
import platform
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vrdemo import jsonsafe
from vrdemo.config import ConfigError, field, from_dict, to_dict
from vrdemo.envs import stages
from vrdemo.evaluation.paper import PAPER

FORMAT = 1
KINDS = ("eval", "experiment", "demo")
Figure = tuple[float, float | None]  # mean, std (None: not known)


@dataclass
class Provenance:
    """Where figures come from."""

    command: list[str] = field(factory=list, doc="The command lines that made the figures, in order.")
    code: str | None = field(None, doc="Code revision (git commit) the figures were measured with.")
    machine: str | None = field(None, doc="CPU (or GPU), cores and memory of the machine that ran them.")
    date: str | None = field(None, doc="Date of the measurement, YYYY-MM-DD (UTC).")
    recorded_from: str = field(
        "", doc="What the record was written from: a run's JSON file, or a page and its commit."
    )
    main: int | None = field(
        None,
        doc="Index in command of the line the summary table shows (default: the first training, experiment or demo command).",
    )


@dataclass
class SeedResult:
    """One seed's figure: a test seed's success, or a training seed's mean over the test seeds."""

    seed: int = field(0, doc="The seed.")
    overall: Figure = field((0.0, None), doc="Success [mean, std] (std over test seeds, or null).")
    groups: dict[str, float] = field(factory=dict, doc="Success per object or task, where known.")
    minutes: float | None = field(None, doc="A training seed's training wall time in minutes, where known.")


@dataclass
class Protocol:
    """The test every row of a record was measured with."""

    episodes: int = field(200, doc="Episodes per test seed.")
    test_seeds: list[int] = field(factory=lambda: [1241, 824, 3567], doc="Seeds of the tests.")
    objects: str | None = field(None, doc="Hand stage: the objects tested (null: the training kinds).")
    friction: float | None = field(None, doc="Object friction of the test (null: the env's default).")


@dataclass
class RecordRow:
    """One policy, or one experiment row over its training seeds."""

    name: str = field("", doc="The row's name (an experiment's group, or what the policy is).")
    overall: Figure = field((0.0, None), doc="Success [mean, std]: over test seeds, or over training seeds.")
    groups: dict[str, Figure] = field(factory=dict, doc="Success per object (hand) or task (lift).")
    extra: dict[str, Figure] = field(
        factory=dict, doc="The stage's rates (lift: correct activation, p_grasp)."
    )
    per_test_seed: list[SeedResult] = field(factory=list, doc="Each test seed's figures (one policy).")
    per_train_seed: list[SeedResult] = field(
        factory=list, doc="Each training seed's mean over the test seeds."
    )
    policy: str | None = field(None, doc="The policy version (or versions, comma-separated) tested.")
    policy_fingerprint: str | None = field(None, doc="The policy version's manifest fingerprint.")
    dataset: str | None = field(None, doc="The demonstrations it was trained on: path or description.")
    dataset_fingerprint: str | None = field(None, doc="The dataset's manifest fingerprint.")
    steps: int | None = field(None, doc="Training steps.")
    minutes: float | None = field(None, doc="Training wall time in minutes (summed over training seeds).")
    claim: str | None = field(None, doc="Set for a row the summary table lists: the claim, in words.")
    paper: str | None = field(
        None, doc="Key of the paper's figure to compare with (vrdemo.evaluation.paper)."
    )
    note: str | None = field(None, doc="One line a reader needs to read the row right.")
    provenance: Provenance | None = field(
        None, doc="Where this row's figures come from, if not the record's."
    )

    def validate(self) -> None:
        if self.paper is not None and self.paper not in PAPER:
            raise ConfigError(
                f"paper: {self.paper!r} is not a figure of the paper; known: {', '.join(PAPER)}"
            )
        if self.claim is not None and not self.claim.strip():
            raise ConfigError("claim: empty")


@dataclass
class RunRecord:
    """A published figure set (docs/results/NAME.json)."""

    format: int = field(FORMAT, doc="The record format's version.")
    title: str = field("", doc="The section title on docs/results.md.")
    stage: str = field("hand", doc="The stage the figures are of.")
    kind: str = field(
        "eval", doc="eval (policies tested), experiment (vrdemo experiment) or demo (make demo)."
    )
    order: int = field(100, doc="Position among the stage's sections (smaller first).")
    summary: str = field("", doc="What the figures show, in a few sentences.")
    protocol: Protocol = field(factory=Protocol, doc="The test.")
    provenance: Provenance = field(factory=Provenance, doc="Where the figures come from.")
    rows: list[RecordRow] = field(factory=list, doc="The figures.")
    curves: list[str] = field(
        factory=list, doc="Training curves: pictures in docs/img/, as paths relative to docs/."
    )
    notes: list[str] = field(factory=list, doc="Caveats a reader needs, one per item.")

    def validate(self) -> None:
        if self.format != FORMAT:
            raise ConfigError(f"format: {self.format}, this vrdemo reads format {FORMAT}")
        if self.stage not in stages.names():
            raise ConfigError(f"stage must be one of {', '.join(stages.names())}, got {self.stage!r}")
        if self.kind not in KINDS:
            raise ConfigError(f"kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        names = [r.name for r in self.rows]
        if len(set(names)) != len(names):
            raise ConfigError(
                f"rows: names repeat ({', '.join(sorted({n for n in names if names.count(n) > 1}))})"
            )


# ------------------------------------------------------------------ reading and writing
def _read_json(path: Path, what: str):
    """A JSON file read strictly; a ConfigError naming the file and saying it is not `what` otherwise."""
    try:
        return jsonsafe.loads(Path(path).read_bytes())
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror}") from None
    except jsonsafe.JSONInputError as exc:
        raise ConfigError(f"{path}: {what}: {exc}") from None


def load_record(path: Path) -> RunRecord:
    """A record file, checked whole; a ConfigError naming the file otherwise."""
    data = _read_json(path, "not a run record")
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: not a run record: expected a JSON object")
    return from_dict(RunRecord, data, str(path))


def load_records(folder: Path) -> dict[str, RunRecord]:
    """Every record in a folder, by file name (without .json), in name order."""
    return {p.stem: load_record(p) for p in sorted(Path(folder).glob("*.json"))}


def record_text(record: RunRecord) -> str:
    """The record as JSON, one key a line, a list of numbers or a [mean, std] pair on one line."""
    import json
    import re

    text = json.dumps(to_dict(record), indent=1, ensure_ascii=False)
    flat = re.sub(
        r"\[\s*([-0-9.e,\snul]*?)\s*\]",
        lambda m: "[" + ", ".join(m.group(1).split()).replace(",,", ",") + "]",
        text,
    )
    return flat + "\n"


def write_record(record: RunRecord, path: Path) -> Path:
    """Written aside, then renamed into place, merged into the record already there (module docstring)."""
    path = Path(path)
    if path.is_file():
        record = merge(load_record(path), record)
    record.validate()
    path.parent.mkdir(parents=True, exist_ok=True)
    part = path.with_name(f".{path.name}.part")
    part.write_text(record_text(record))
    os.replace(part, path)
    return path


EDITORIAL_ROW_FIELDS = ("claim", "paper", "note")


def merge(old: RunRecord, new: RunRecord) -> RunRecord:
    """`new`'s figures and provenance, `old`'s words and the rows `new` did not measure."""
    fresh = {r.name: r for r in new.rows}
    rows = []
    for row in old.rows:
        if row.name in fresh:
            mine = fresh.pop(row.name)
            for name in EDITORIAL_ROW_FIELDS:
                if getattr(mine, name) is None:
                    setattr(mine, name, getattr(row, name))
            rows.append(mine)
        else:
            row.provenance = row.provenance or old.provenance
            rows.append(row)
    rows += fresh.values()
    return RunRecord(
        title=old.title or new.title,
        stage=new.stage,
        kind=new.kind,
        order=old.order,
        summary=old.summary or new.summary,
        protocol=new.protocol,
        provenance=new.provenance,
        rows=rows,
        curves=old.curves or new.curves,
        notes=old.notes or new.notes,
    )


# ------------------------------------------------------------------ from runs
def machine_description() -> str:
    """'AMD EPYC 7B13, 2 cores, 24 GiB, no GPU' (the CPU's model name as Linux gives it, else the platform's)."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    parts = [
        model,
        f"{len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else os.cpu_count()} cores",
    ]
    try:
        pages, size = os.sysconf("SC_PHYS_PAGES"), os.sysconf("SC_PAGE_SIZE")
        parts.append(f"{round(pages * size / 2**30)} GiB")
    except (ValueError, OSError, AttributeError):
        pass
    torch = sys.modules.get("torch")  # only when the run used it: asking would import it
    if torch is not None and torch.cuda.is_available():
        parts.append(torch.cuda.get_device_name(0))
    elif torch is not None:
        parts.append("no GPU")
    return ", ".join(parts)


def command_line(argv: list[str] | None = None) -> str:
    """The command being run, as a person would type it again (`vrdemo eval --policy ...`)."""
    args = list(sys.argv[1:] if argv is None else argv)
    return " ".join(["vrdemo", *(shlex.quote(a) for a in args)])


def run_provenance(commands: list[str], recorded_from: str, code: str | None = None) -> Provenance:
    import vrdemo

    return Provenance(
        command=commands,
        code=code or vrdemo.code_revision(),
        machine=machine_description(),
        date=datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d"),
        recorded_from=recorded_from,
    )


def _figure(value) -> Figure:
    return (float(value[0]), None if value[1] is None else float(value[1]))


def _policy_facts(policy: str | None) -> dict:
    """The policy version's and its dataset's fingerprints from the version's manifest, where it is here."""
    from vrdemo.store.versions import read_manifest

    if not policy:
        return {}
    folder = Path(policy)
    folder = folder.parent if folder.suffix == ".pt" else folder
    manifest = read_manifest(folder) if folder.is_dir() else {}
    return {
        "policy_fingerprint": manifest.get("fingerprint"),
        "dataset": manifest.get("dataset"),
        "dataset_fingerprint": manifest.get("dataset_fingerprint"),
        "steps": manifest.get("steps"),
    }


def _training_facts(policy: str | None) -> dict:
    """A tested policy's training seed, steps and dataset: from a vrdemo version's manifest and config,
    or from a LeRobot pretrained_model's train_config.json (lerobot-train's)."""
    if not policy:
        return {}
    folder = Path(policy)
    folder = folder.parent if folder.suffix == ".pt" else folder
    lerobot = folder / "train_config.json"
    if lerobot.is_file():
        config = _read_json(lerobot, "not JSON")
        dataset = config.get("dataset") if isinstance(config, dict) else None
        return {
            "seed": config.get("seed"),
            "steps": config.get("steps"),
            "dataset": dataset.get("root") if isinstance(dataset, dict) else None,
        }
    facts = _policy_facts(str(folder))
    from vrdemo.store.manifest import ManifestError, read

    try:
        manifest = read(folder) if folder.is_dir() else None
    except ManifestError:
        manifest = None
    config = manifest.parameters if manifest is not None else {}
    return {"seed": config.get("seed"), **facts}


def from_eval(
    report: dict,
    name: str,
    provenance: Provenance,
    objects: str | None = None,
    friction: float | None = None,
) -> RunRecord:
    """A record of one `vrdemo eval` (its eval.json as a dict): one row, each test seed's figures."""
    facts = _policy_facts(report.get("policy"))
    row = RecordRow(
        name=name,
        overall=_figure(report["overall"]),
        groups={k: _figure(v) for k, v in report.get("groups", {}).items()},
        extra={k: _figure(v) for k, v in report.get("extra", {}).items()},
        per_test_seed=[
            SeedResult(
                int(s["seed"]),
                (float(s["success"]), None),
                {k: float(v) for k, v in s.get("groups", {}).items()},
            )
            for s in report.get("per_seed", [])
        ],
        policy=report.get("policy"),
        **facts,
    )
    return RunRecord(
        title=name,
        stage=report["stage"],
        kind="eval",
        protocol=_protocol(report, objects, friction),
        provenance=provenance,
        rows=[row, *_expert_rows(report)],
    )


def _protocol(report: dict, objects: str | None = None, friction: float | None = None) -> Protocol:
    """An eval's test; its objects and friction from the eval itself where the caller does not name them."""
    tested = report.get("objects")
    return Protocol(
        int(report["episodes"]),
        [int(s) for s in report["seeds"]],
        objects or (" ".join(Path(o).stem for o in tested) if tested else None),
        friction if friction is not None else report.get("friction"),
    )


def _expert_rows(report: dict) -> list[RecordRow]:
    """The scripted expert's row, where the eval ran it beside the policy (`vrdemo eval --expert`)."""
    expert = dict(report.get("expert") or {})
    if not expert:
        return []
    return [
        RecordRow(
            name="scripted expert",
            overall=_figure(expert.pop("all")),
            groups={k: _figure(v) for k, v in expert.items()},
            note="the hand stage's scripted expert in the same test",
        )
    ]


def _over_seeds(values: list[Figure]) -> Figure:
    """Mean ± std of each training seed's mean (one seed: its own mean ± std over the test seeds)."""
    if len(values) == 1:
        return values[0]
    means = [v[0] for v in values]
    mean = sum(means) / len(means)
    return mean, (sum((m - mean) ** 2 for m in means) / len(means)) ** 0.5


def from_seed_evals(
    reports: list[dict],
    name: str,
    provenance: Provenance,
    minutes: list[float] | None = None,
) -> RunRecord:
    """One row from the evals (eval.json as dicts) of one recipe's training seeds, a seed per eval.

    Each policy's training seed, steps and dataset are read from the policy itself (see
    `_training_facts`); `minutes` are the seeds' training wall times, in the evals' order."""
    if not reports:
        raise ConfigError("no eval to record")
    if minutes is not None and len(minutes) != len(reports):
        raise ConfigError(f"{len(minutes)} training times for {len(reports)} evals: give one per eval")
    first = reports[0]
    for report in reports[1:]:
        for key in ("stage", "episodes", "seeds", "objects", "friction"):
            if report.get(key) != first.get(key):
                raise ConfigError(
                    f"the evals differ in {key} ({first[key]} and {report[key]}): "
                    "a row's training seeds must share one test"
                )
    facts = [_training_facts(r.get("policy")) for r in reports]
    seeds: list[Any] = [f.get("seed") for f in facts]  # each checked to be an int just below
    if any(not isinstance(s, int) for s in seeds) or len(set(seeds)) != len(seeds):
        raise ConfigError(
            f"each eval must test a policy of another training seed, read from the policy; got {seeds}"
        )
    per_seed = [
        SeedResult(
            int(seed),
            _figure(r["overall"]),
            {k: float(v[0]) for k, v in r.get("groups", {}).items()},
            None if minutes is None else round(float(minutes[i]), 1),
        )
        for i, (seed, r) in enumerate(zip(seeds, reports))
    ]
    keys = list(dict.fromkeys(k for r in reports for k in r.get("groups", {})))
    extra_keys = list(dict.fromkeys(k for r in reports for k in r.get("extra", {})))
    row = RecordRow(
        name=name,
        overall=_over_seeds([_figure(r["overall"]) for r in reports]),
        groups={k: _over_seeds([_figure(r["groups"][k]) for r in reports if k in r["groups"]]) for k in keys},
        extra={
            k: _over_seeds([_figure(r["extra"][k]) for r in reports if k in r.get("extra", {})])
            for k in extra_keys
        },
        per_test_seed=[],
        per_train_seed=per_seed,
        policy=", ".join(str(r.get("policy")) for r in reports),
        dataset=facts[0].get("dataset"),
        dataset_fingerprint=facts[0].get("dataset_fingerprint"),
        steps=facts[0].get("steps"),
        minutes=None if minutes is None else round(float(sum(minutes)), 1),
    )
    return RunRecord(
        title=name,
        stage=first["stage"],
        kind="eval",
        protocol=_protocol(first),
        provenance=provenance,
        rows=[row, *_expert_rows(first)],
    )


def from_experiment(experiment: dict, provenance: Provenance) -> RunRecord:
    """A record of a `vrdemo experiment` (its table1.json / sweep.json as a dict): one row per group."""
    trials = [t for t in experiment.get("trials", []) if t.get("state") == "done"]
    if not trials:
        raise ConfigError("the experiment has no finished trial to record")
    rows = []
    for r in experiment["rows"]:
        mine = [t for t in trials if t["group"] == r["group"]]
        if not mine:
            continue
        versions = [t["version"] for t in mine]
        facts = _policy_facts(versions[0])
        rows.append(
            RecordRow(
                name=r["group"],
                overall=_figure(r["overall"]),
                groups={k: _figure(v) for k, v in r.get("groups", {}).items()},
                extra={k: _figure(v) for k, v in r.get("extra", {}).items()},
                per_train_seed=[
                    SeedResult(
                        int(t["train_seed"]),
                        _figure(t["test"]["overall"]),
                        {k: float(v[0]) for k, v in t["test"].get("groups", {}).items()},
                    )
                    for t in mine
                ],
                policy=", ".join(versions),
                policy_fingerprint=facts.get("policy_fingerprint") if len(mine) == 1 else None,
                dataset=mine[0].get("dataset"),
                dataset_fingerprint=facts.get("dataset_fingerprint"),
                steps=mine[0].get("train", {}).get("steps"),
                minutes=round(float(r["minutes"]), 1),
                paper=f"table1/{r['group']}"
                if experiment.get("experiment") == "table1" and f"table1/{r['group']}" in PAPER
                else None,
            )
        )
    first = trials[0]
    return RunRecord(
        title=f"vrdemo experiment {experiment.get('experiment', '')}".strip(),
        stage=first.get("config", {}).get("stage", stages.HAND.name),
        kind="experiment",
        protocol=Protocol(int(first["episodes"]), [int(s) for s in first["eval_seeds"]]),
        provenance=provenance,
        rows=rows,
    )


def seed_evals_record(
    paths: list[Path], name: str, command: list[str] | None = None, minutes: list[float] | None = None
) -> RunRecord:
    """`from_seed_evals` from eval.json files written earlier (provenance as `from_run_json` gives it)."""
    reports = []
    for path in paths:
        data = _read_json(path, "not JSON")
        if not (isinstance(data, dict) and {"stage", "overall", "seeds", "episodes"} <= set(data)):
            raise ConfigError(f"{path}: not an eval.json (vrdemo eval's)")
        reports.append(data)
    latest = max(Path(p).stat().st_mtime for p in paths)
    written = datetime.datetime.fromtimestamp(latest, datetime.timezone.utc)
    sources = ", ".join(str(p) for p in paths)
    provenance = Provenance(list(command or []), None, None, written.strftime("%Y-%m-%d"), f"runs: {sources}")
    return from_seed_evals(reports, name, provenance, minutes)


def from_run_json(path: Path, name: str | None = None, command: list[str] | None = None) -> RunRecord:
    """A record from a run's JSON file written earlier: eval.json, or an experiment's table1.json / sweep.json.

    The file says what it measured; what it does not say (an eval.json's code revision, the machine)
    stays null rather than being taken from the machine that records it.
    """
    data = _read_json(path, "not JSON")
    written = datetime.datetime.fromtimestamp(Path(path).stat().st_mtime, datetime.timezone.utc)
    provenance = Provenance(list(command or []), None, None, written.strftime("%Y-%m-%d"), f"run: {path}")
    if isinstance(data, dict) and "trials" in data and "rows" in data:
        provenance.code = data.get("code")
        provenance.date = str(data.get("written") or provenance.date)[:10]
        return from_experiment(data, provenance)
    if isinstance(data, dict) and {"stage", "overall", "seeds", "episodes"} <= set(data):
        policy = Path(str(data.get("policy") or path))
        return from_eval(
            data, name or (policy.parent.name if policy.suffix == ".pt" else policy.name), provenance
        )
    raise ConfigError(f"{path}: neither an eval.json nor an experiment's JSON (table1.json, sweep.json)")

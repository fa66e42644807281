"""`vrdemo eval`: the paper's test protocol (section IV) for a trained policy.

The policy is vrdemo's own (a policy version folder or its .pt file) or LeRobot's (a
`pretrained_model` folder from `lerobot-train`, evaluation/lerobot_policy.py), scored
in the same scenes with the same report.

A test is `episodes` episodes (200) with sampled actions; it is repeated with
each seed (1241, 824, 3567) and reported as mean +- std over the seeds, overall
and per object type (hand) or per task (lift, with the correct-activation rate
and p_grasp = successes / correct activations). Every failed episode's scene is
kept, so it can be replayed exactly (`reset(options={"scene": ...})`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vrdemo.config import ConfigError, apply_overrides
from vrdemo.envs import stages
from vrdemo.evaluation.lerobot_policy import LeRobotPolicy, evaluate_lerobot, is_lerobot_policy
from vrdemo.paths import assets_dir
from vrdemo.policies.checkpoint import load_policy, policy_file
from vrdemo.policies.episodes import evaluate

PAPER_SEEDS = (1241, 824, 3567)
NOVEL_OBJECTS = ("bottle", "donut", "hammer")
RATE_LABELS = {  # a rate as the report's column names it
    "correct_activation": "correct activation",
    "without_awkward": "awkward poses left out",
    "awkward_share": "awkward share",
}


def novel_object_paths() -> list[str]:
    return [str(assets_dir() / "objects" / f"{name}.xml") for name in NOVEL_OBJECTS]


@dataclass
class EvalReport:
    stage: str
    policy: str
    seeds: list[int]
    episodes: int
    overall: tuple[float, float]  # mean, std over seeds
    groups: dict[str, tuple[float, float]]  # per object / task
    extra: dict[str, tuple[float, float]] = field(
        default_factory=dict
    )  # the stage's rates (lift: correct activation, p_grasp)
    per_seed: list[dict] = field(default_factory=list)
    failures: list[dict] = field(default_factory=list)  # seed, episode, scene
    expert: dict[str, tuple[float, float]] = field(
        default_factory=dict
    )  # the scripted expert in the same test: "all" and per object (empty unless asked)
    objects: list[str] | None = None  # the hand stage's object kinds or files, if not the training kinds
    friction: float | None = None  # the test's object friction, if not the env's default

    def to_dict(self) -> dict:
        return {
            "stage": self.stage,
            "policy": self.policy,
            "seeds": self.seeds,
            "episodes": self.episodes,
            "overall": self.overall,
            "groups": self.groups,
            "extra": self.extra,
            "per_seed": self.per_seed,
            "failures": self.failures,
            "expert": self.expert,
            "objects": self.objects,
            "friction": self.friction,
        }

    def markdown(self) -> str:
        key = stages.get(self.stage).group_key
        title = (
            f"Policy `{self.policy}`, {self.episodes} episodes × seeds {', '.join(map(str, self.seeds))} "
            f"(mean ± std over seeds; {'rows' if self.expert else 'columns'} per {key})"
        )
        if self.expert:  # a row per object reads better beside the expert, and for many objects
            lines = [f"| {key} | policy | scripted expert |", "|---|---|---|"]
            lines += [
                f"| {name} | {percent_pm(value)} | {percent_pm(self.expert[name]) if name in self.expert else '–'} |"
                for name, value in [*self.rows(), *self.extra.items()]
            ]
            return "\n".join([title, "", *lines])
        head = ["all"] + list(self.groups) + list(self.extra)
        cells = (
            [percent_pm(self.overall)]
            + [percent_pm(v) for v in self.groups.values()]
            + [percent_pm(v) for v in self.extra.values()]
        )
        return "\n".join(
            [
                title,
                "",
                "| " + " | ".join(head) + " |",
                "|" + "---|" * len(head),
                "| " + " | ".join(cells) + " |",
            ]
        )

    def rows(self) -> list[tuple[str, tuple[float, float]]]:
        """("all", overall) and each group's figure, in the report's order."""
        return [("all", self.overall), *self.groups.items()]


def percent_pm(value: tuple[float, float]) -> str:
    return f"{100 * value[0]:.1f}% ± {100 * value[1]:.1f}"


def _mean_std(values: list[float]) -> tuple[float, float]:
    return float(np.mean(values)), float(np.std(values)) if len(values) > 1 else 0.0


def report_name(policy: Path) -> str:
    """The name an evaluation's default folder takes from its policy: the version (v3), or for lerobot-train's
    `<run>/checkpoints/<step>/pretrained_model` the run and the step."""
    policy = Path(policy)
    if is_lerobot_policy(policy) and policy.name == "pretrained_model":
        return f"{policy.parent.parent.parent.name}-{policy.parent.name}"
    return policy.name if policy.is_dir() else policy.parent.name


def run_eval(
    stage: str,
    policy: str | Path,
    episodes: int = 200,
    seeds=PAPER_SEEDS,
    objects: list[str] | None = None,
    friction: float | None = None,
    skill: str | Path | None = None,
    progress=None,
    threads: int | None = None,
    expert: bool = False,
    env_overrides: list[tuple] | tuple = (),
    known: dict[int, list[dict]] | None = None,
) -> EvalReport:
    """The paper's test of `policy`; with `expert`, the stage's scripted expert takes the same test beside it.
    `known`: a seed's episodes already run by this test (a training run's own check, `RunReport.check`), taken
    as they are instead of running that seed again."""
    spec = stages.get(stage)
    if expert and spec.expert is None:
        raise ConfigError(f"--expert: the {stage} stage has no scripted expert")
    env_config = spec.sim_config()
    if objects:
        if not hasattr(env_config, "objects"):
            raise ConfigError(f"the {stage} stage has no choice of objects")
        env_config.objects = list(objects)
    if friction is not None:
        env_config.friction = friction
    env_config = apply_overrides(env_config, env_overrides)  # each (key, value, where) checked as applied
    env_config.validate()
    if is_lerobot_policy(policy):
        path = Path(policy)
        lerobot_policy = LeRobotPolicy(path, stage)
        meta: dict = {}

        def episodes_of(seed: int, skill_obj) -> list[dict]:
            return evaluate_lerobot(
                lerobot_policy, stage, episodes, seed, env_config=env_config, skill=skill_obj, nthread=threads
            )
    else:
        path = policy_file(policy, stage)
        net, meta = load_policy(path, stage=stage)

        def episodes_of(seed: int, skill_obj) -> list[dict]:
            return evaluate(
                net, stage, episodes, seed, env_config=env_config, skill=skill_obj, nthread=threads
            )

    skill_path = None
    if spec.uses_skill:
        skill_path = skill or meta.get("skill")
        if not skill_path:
            raise ConfigError(
                f"{path}: names no {spec.skill_stage} skill; pass --skill policies/{spec.skill_stage}/vN/{spec.skill_stage}.pt"
            )
    key = spec.group_key
    per_seed, failures, rates, awkward = [], [], {}, []
    known = known or {}
    if known and (objects or friction is not None or env_overrides):
        raise ConfigError(
            "known episodes are of the stage's own test: not with objects, friction or env overrides"
        )
    for seed in seeds:
        if seed in known and len(known[seed]) == episodes:
            outcomes = known[seed]
        else:
            skill_obj = None
            if spec.uses_skill:
                from vrdemo.policies.skill import PolicySkill

                assert skill_path is not None  # a stage with a skill has its path, or was refused above
                skill_obj = PolicySkill(skill_path, 50, seed=seed)
            outcomes = episodes_of(seed, skill_obj)
        row = {"seed": seed, "success": float(np.mean([o["success"] for o in outcomes]))}
        row["groups"] = {
            g: float(np.mean([o["success"] for o in outcomes if o[key] == g]))
            for g in sorted({o[key] for o in outcomes})
        }
        rates = spec.rates(outcomes)
        row.update(rates)
        awkward.append(_awkward_rates(outcomes))
        per_seed.append(row)
        failures += [
            {"seed": seed, "episode": i, key: o[key], "scene": o["scene"]}
            for i, o in enumerate(outcomes)
            if not o["success"]
        ]
        if progress is not None:
            progress(1)
    groups = sorted({g for r in per_seed for g in r["groups"]})
    report = EvalReport(
        stage,
        str(path),
        list(seeds),
        episodes,
        _mean_std([r["success"] for r in per_seed]),
        {g: _mean_std([r["groups"].get(g, 0.0) for r in per_seed]) for g in groups},
        per_seed=per_seed,
        failures=failures,
        objects=list(objects) if objects else None,
        friction=friction,
    )
    report.extra = {RATE_LABELS.get(r, r): _mean_std([row[r] for row in per_seed]) for r in rates}
    if any(a["awkward_share"] > 0 for a in awkward):  # the paper's second reading of its novel test
        for r in ("without_awkward", "awkward_share"):
            report.extra[RATE_LABELS[r]] = _mean_std([a[r] for a in awkward])
    if expert:
        report.expert = expert_rates(spec, env_config, episodes, seeds, [*report.groups], progress)
    return report


def _awkward_rates(outcomes: list[dict]) -> dict[str, float]:
    """Success without the episodes that started in the paper's awkward pose, and their share."""
    rest = [o["success"] for o in outcomes if not o.get("awkward")]
    return {
        "without_awkward": float(np.mean(rest)) if rest else 0.0,
        "awkward_share": float(np.mean([bool(o.get("awkward")) for o in outcomes])),
    }


def expert_rates(
    spec: stages.StageSpec, env_config, episodes: int, seeds, groups: list[str], progress=None
) -> dict[str, tuple[float, float]]:
    """The stage's scripted expert over the same test (episodes x seeds, the same scene distribution):
    "all" and each of `groups` (the objects, the tasks), mean ± std over the seeds."""
    assert spec.expert is not None
    runs = []
    for seed in seeds:
        runs.append(spec.expert(env_config, episodes, seed))
        if progress is not None:
            progress(1)
    rates = {"all": _mean_std([float(np.mean([o["success"] for o in run])) for run in runs])}
    for group in groups:
        drawn = [[o["success"] for o in run if o[spec.group_key] == group] for run in runs]
        if any(drawn):  # a short test need not draw every kind
            rates[group] = _mean_std([float(np.mean(d)) for d in drawn if d])
    return rates


def write_report_files(report: EvalReport, out: Path) -> tuple[Path, Path]:
    out.mkdir(parents=True, exist_ok=True)
    md, js = out / "eval.md", out / "eval.json"
    md.write_text(report.markdown() + "\n")
    js.write_text(json.dumps(report.to_dict(), indent=1))
    return md, js


def object_kinds(objects: list[str] | None) -> list[str] | None:
    """`--objects` as env object kinds: comma lists split, 'novel' the novel objects' model files, a folder
    the object files in it and in its subfolders (one object per subfolder, as ../shared/objects/ holds them)."""
    if not objects:
        return None
    kinds = []
    for item in objects:
        for part in item.split(","):
            if part == "novel":
                kinds += novel_object_paths()
            elif Path(part).is_dir():
                kinds += object_files_in(Path(part))
            else:
                kinds.append(part)
    return kinds


def object_files_in(folder: Path) -> list[str]:
    files = sorted({*folder.glob("*.xml"), *folder.glob("*/*.xml")})
    if not files:
        raise ConfigError(f"{folder}: no object .xml files in it or in its subfolders")
    return [str(f) for f in files]

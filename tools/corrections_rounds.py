"""HG-DAgger rounds: corrections vs the same operator time in fresh demonstrations vs no new data.

python tools/corrections_rounds.py OUT SEED TARGET ROUNDS WEIGHT     (TARGET: sphere or novel)

Environment: PARENT (the policy to correct; default runs/ppo-hand5-s0/...), DEMOS (the dataset it
learned from, default runs/hand5/v1), DEMO_LOGS (that dataset's raw logs, default runs/raw5),
HANDS (human or scripted), CHECK_AT (the corrector's look-ahead decision), STEPS, EPISODES.
docs/results.md, "Corrections while the policy drives", was made with
`for T in sphere novel; do for S in 0 1 2; do python tools/corrections_rounds.py runs/corrections $S $T 2 1; done; done`.
Each lineage starts from its parent (PPO + GAIL + BC on 5 shipped human-like samples, training
seed = lineage); each round: 20 episodes with the synthetic corrector on the target's scenes, the
same operator decisions spent on fresh scripted demonstrations of the target, a finetune of each
arm from its previous policy, and the target's test.
"""

import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from vrdemo.config import to_dict
from vrdemo.envs.hand.config import HandEnvConfig
from vrdemo.envs.hand.sim import HandBatch
from vrdemo.evaluation.protocol import NOVEL_OBJECTS, novel_object_paths
from vrdemo.record.corrector import corrector_config, run_corrector
from vrdemo.synth.hand import synth_hand_logs, synth_human_hand_logs

OUT, LINEAGE, TARGET, ROUNDS, WEIGHT = (
    Path(sys.argv[1]),
    int(sys.argv[2]),
    sys.argv[3],
    int(sys.argv[4]),
    int(sys.argv[5]),
)
HANDS = os.environ.get("HANDS", "human")
CHECK_AT = int(os.environ.get("CHECK_AT", 5))
STEPS, EPOCHS, EPISODES = int(os.environ.get("STEPS", 131072)), 20, int(os.environ.get("EPISODES", 20))
HAND5 = os.environ.get("DEMOS", "runs/hand5/v1")
RAW5 = Path(os.environ.get("DEMO_LOGS", "runs/raw5"))
PARENT = Path(os.environ.get("PARENT", "runs/ppo-hand5-s0/store/policies/hand/v1/hand.pt"))
root = OUT / f"{TARGET}-l{LINEAGE}"
root.mkdir(parents=True, exist_ok=True)


def env() -> HandEnvConfig:
    if TARGET == "sphere":
        return HandEnvConfig()
    return HandEnvConfig(objects=novel_object_paths(), friction=0.6)


def kinds() -> list[str]:
    return ["sphere"] if TARGET == "sphere" else list(NOVEL_OBJECTS)


def ingest_yaml() -> Path:
    """Ingest knows the primitives (the 5 samples) and the target's objects; each scene keeps its friction."""
    path = root / "ingest.yaml"
    every = env()
    every.objects = ["cube", "cylinder", "sphere"] + [
        o for o in every.objects if o not in ("cube", "cylinder", "sphere")
    ]
    path.write_text(yaml.safe_dump({"hand_env": to_dict(every)}))
    return path


def sh(args, log: Path) -> None:
    with open(log, "a") as f:
        subprocess.run(args, stdout=f, stderr=subprocess.STDOUT, check=True)


def ingest(folder: Path, out: Path) -> Path:
    if not (out / "v1").is_dir():
        sh(
            ["vrdemo", "ingest", str(folder), "--out", str(out), "--config", str(ingest_yaml())],
            root / "ingest.log",
        )
    return out / "v1"


def evaluate(policy: Path, out: Path) -> dict:
    if not (out / "eval.json").is_file():
        extra = [] if TARGET == "sphere" else ["--objects", "novel", "--friction", "0.6", "--no-expert"]
        sh(
            ["vrdemo", "eval", "--stage", "hand", "--policy", str(policy), "--out", str(out), *extra],
            root / "eval.log",
        )
    data = json.loads((out / "eval.json").read_text())
    value = data["groups"]["sphere"] if TARGET == "sphere" else data["overall"]
    return {"target": value, "overall": data["overall"], "groups": data["groups"]}


def finetune(name: str, parent: Path, dataset: str, corrections: list[Path]) -> tuple[Path, float]:
    home = root / "store" / name
    version = home / "policies" / "hand" / "v1" / "hand.pt"
    if not version.is_file():
        args = [
            "vrdemo",
            "train",
            "--stage",
            "hand",
            "--seed",
            str(LINEAGE),
            "--steps",
            str(STEPS),
            "--parent",
            str(parent),
            "--dataset",
            dataset,
            "--set",
            f"pretrain.epochs={EPOCHS}",
            "--set",
            f"corrections.weight={WEIGHT}",
            "--run",
            "r",
        ]
        for c in corrections:
            args += ["--corrections", str(c)]
        t0 = time.time()
        env_ = dict(os.environ, VRDEMO_HOME=str(home))
        with open(root / f"{name}.train.log", "w") as f:
            subprocess.run(args, stdout=f, stderr=subprocess.STDOUT, check=True, env=env_)
        (root / f"{name}.train_seconds").write_text(str(time.time() - t0))
    return version, float((root / f"{name}.train_seconds").read_text())


def scenes(seed: int) -> Path:
    batch = HandBatch(env(), num_envs=1)
    rng = np.random.default_rng(seed)
    drawn = [batch.sample_scene(rng, kind=kinds()[i % len(kinds())]).to_dict() for i in range(EPISODES)]
    batch.close()
    path = root / f"scenes-{seed}.json"
    path.write_text(json.dumps(drawn))
    return path


results_file = root / "results.json"
results = json.loads(results_file.read_text()) if results_file.is_file() else {"rounds": []}
results.update(
    hands=HANDS,
    check_at=CHECK_AT,
    lineage=LINEAGE,
    target=TARGET,
    weight=WEIGHT,
    steps=STEPS,
    pretrain_epochs=EPOCHS,
    parent=str(PARENT),
)
if "parent_eval" not in results:
    results["parent_eval"] = evaluate(PARENT, root / "eval-parent")
policy = {"corr": PARENT, "fresh": PARENT, "none": PARENT}
corrections: list[Path] = []
fresh_raw = root / "fresh-raw"
fresh_raw.mkdir(exist_ok=True)
for p in RAW5.iterdir():
    shutil.copy(p, fresh_raw / p.name)
for r in range(1, ROUNDS + 1):
    done = [x for x in results["rounds"] if x["round"] == r]
    row = done[0] if done else {"round": r}
    seed = 1000 * (LINEAGE + 1) + 10 * r + (0 if TARGET == "sphere" else 5)
    raw = root / f"corr-raw-{r}"
    if "corrector" not in row:
        t0 = time.time()
        config = corrector_config(raw, policy["corr"], scenes(seed), seed=seed, hands=HANDS)
        eps = run_corrector(config, EPISODES, seed=seed, hand_env=env(), hands=HANDS, check_at=CHECK_AT)
        row["corrector"] = {
            "episodes": EPISODES,
            "live_success": float(np.mean([e.success for e in eps])),
            "takeovers": sum(e.takeover is not None for e in eps),
            "rescued": sum(e.takeover is not None and e.success for e in eps),
            "operator_decisions": sum(e.operator_decisions for e in eps),
            "watched_decisions": sum(e.decisions for e in eps),
            "wall_s": time.time() - t0,
        }
    held = row["corrector"]["operator_decisions"]
    if held:  # a round the corrector never took over adds nothing to the aggregate
        corrections.append(ingest(raw, root / f"corr-ds-{r}"))
    results["rounds"] = [x for x in results["rounds"] if x["round"] != r] + [row]
    results_file.write_text(json.dumps(results, indent=1))
    if "fresh_demos" not in row:
        want = round(held / 80)  # a demonstration holds control for all 80 decisions
        chosen = [kinds()[(r - 1 + i) % len(kinds())] for i in range(min(want, len(kinds())))]
        per_kind = math.ceil(want / len(chosen)) if chosen else 0
        attempts: dict = {}
        made: list = []
        if not chosen:
            pass  # no operator time to spend this round
        elif HANDS == "scripted":
            made = synth_hand_logs(
                root / f"fresh-new-{r}",
                per_object=per_kind,
                seed=seed,
                config=env(),
                kinds=chosen,
                attempts=attempts,
            )
        else:  # one draft at a time, so every attempt counted is one the operator needed
            made, held = synth_human_hand_logs(
                root / f"fresh-new-{r}",
                per_object=per_kind,
                seed=seed,
                batch_size=1,
                config=env(),
                kinds=chosen,
            )
            attempts = {k: v[0] for k, v in held.items()}
        for p in made:
            shutil.copy(p, fresh_raw / f"r{r}_{p.name}")
        row["fresh_demos"] = {
            "demos": len(made),
            "attempts": sum(attempts.values()),
            "operator_decisions": 80 * sum(attempts.values()),
        }
    fresh_ds = ingest(fresh_raw, root / f"fresh-ds-{r}")
    for arm, dataset, corr in (
        ("corr", HAND5, list(corrections)),
        ("fresh", str(fresh_ds), []),
        ("none", HAND5, []),
    ):
        if arm in row and "eval" in row[arm]:
            policy[arm] = Path(row[arm]["policy"])
            continue
        version, seconds = finetune(f"{arm}-r{r}", policy[arm], dataset, corr)
        arm_row = row.get(arm, {})
        arm_row.update(
            policy=str(version), train_s=seconds, eval=evaluate(version, root / f"eval-{arm}-r{r}")
        )
        row[arm] = arm_row
        policy[arm] = version
        results["rounds"] = [x for x in results["rounds"] if x["round"] != r] + [row]
        results_file.write_text(json.dumps(results, indent=1))
    print(
        json.dumps(
            {
                k: (v if k == "round" else {kk: vv for kk, vv in v.items() if kk != "eval"})
                for k, v in row.items()
            }
        )
    )
    results["rounds"] = [x for x in results["rounds"] if x["round"] != r] + [row]
    results_file.write_text(json.dumps(results, indent=1))
print("DONE")

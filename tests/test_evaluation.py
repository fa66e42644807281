import json

import numpy as np
import pytest
from typer.testing import CliRunner

from vrdemo.cli import app
from vrdemo.config import ConfigError, from_dict
from vrdemo.envs.hand.config import HandEnvConfig
from vrdemo.envs.hand.sim import HandBatch, HandScene
from vrdemo.evaluation.protocol import novel_object_paths, run_eval
from vrdemo.policies.checkpoint import save_policy
from vrdemo.policies.config import NetworkConfig
from vrdemo.policies.networks import PolicyNet

runner = CliRunner()


@pytest.fixture()
def hand_policy(tmp_path):
    import torch

    torch.manual_seed(0)
    net = PolicyNet(38, (3,) * 8, NetworkConfig(), 1)
    save_policy(tmp_path / "hand.pt", net, "hand", 38, {"note": "untrained"})
    return tmp_path / "hand.pt"


def test_eval_reports_mean_std_over_seeds_and_keeps_failed_scenes(hand_policy, tmp_path):
    report = run_eval("hand", hand_policy, episodes=12, seeds=(1, 2))
    assert len(report.per_seed) == 2 and set(report.groups) == {"cube", "cylinder", "sphere"}
    rates = [r["success"] for r in report.per_seed]
    assert report.overall == pytest.approx((np.mean(rates), np.std(rates)))
    assert len(report.failures) == sum(round((1 - r) * 12) for r in rates)
    scene = HandScene.from_dict(report.failures[0]["scene"])  # a failure can be replayed exactly
    batch = HandBatch(HandEnvConfig(), num_envs=1)
    batch.reset(0, scene)
    batch.close()
    result = runner.invoke(
        app,
        [
            "eval",
            "--policy",
            str(hand_policy),
            "--episodes",
            "6",
            "--seeds",
            "3",
            "--out",
            str(tmp_path / "e"),
        ],
    )
    assert result.exit_code == 0, result.stdout
    data = json.loads((tmp_path / "e" / "eval.json").read_text())
    assert data["seeds"] == [3] and data["episodes"] == 6
    assert "| all | cube |" in (tmp_path / "e" / "eval.md").read_text()  # 6 episodes need not draw every kind


def test_novel_objects_and_friction(hand_policy):
    report = run_eval("hand", hand_policy, episodes=9, seeds=(4,), objects=novel_object_paths(), friction=0.6)
    assert set(report.groups) <= {"bottle", "donut", "hammer"} and report.groups
    cfg = from_dict(HandEnvConfig, {"objects": novel_object_paths(), "friction": 0.6})
    batch = HandBatch(cfg, num_envs=1)
    assert [k.name for k in batch.hm.kinds] == ["bottle", "donut", "hammer"]
    batch.close()


def _object_folder(root, shapes: dict[str, str]):
    """A folder of custom objects, one per subfolder, as ../shared/objects/ holds its scans."""
    for name, geom in shapes.items():
        (root / name).mkdir(parents=True)
        (root / name / f"{name}.xml").write_text(
            f"""<mujoco model="{name}"><custom><text name="vrdemo_type" data="cube"/></custom>
  <worldbody><body name="object">{geom}</body></worldbody></mujoco>"""
        )
    return root


def test_eval_over_a_folder_of_objects_puts_the_expert_beside_each(hand_policy, tmp_path):
    from vrdemo.evaluation.records import from_eval, run_provenance

    folder = _object_folder(
        tmp_path / "objects",
        {
            "brick": '<geom type="box" size="0.025 0.04 0.025"/>',
            "puck": '<geom type="cylinder" size="0.03 0.015"/>',
        },
    )
    result = runner.invoke(
        app,
        ["eval", "--policy", str(hand_policy), "--objects", str(folder), "--friction", "0.6"]
        + ["--episodes", "8", "--seeds", "3", "--seeds", "4", "--out", str(tmp_path / "e")],
    )
    assert result.exit_code == 0, result.stdout
    data = json.loads((tmp_path / "e" / "eval.json").read_text())
    assert set(data["groups"]) == {"brick", "puck"} and data["friction"] == 0.6
    assert set(data["expert"]) == {"all", "brick", "puck"}
    assert all(0 <= m <= 1 for m, _ in data["expert"].values())
    md = (tmp_path / "e" / "eval.md").read_text()
    assert "| object | policy | scripted expert |" in md and "| brick |" in md and "| puck |" in md
    record = from_eval(data, "untrained", run_provenance(["vrdemo eval"], "test"))
    assert [r.name for r in record.rows] == ["untrained", "scripted expert"]
    assert record.protocol.objects == "brick puck" and record.protocol.friction == 0.6
    assert record.rows[1].overall[0] == data["expert"]["all"][0]


def test_an_empty_object_folder_is_refused_by_name(hand_policy, tmp_path):
    (tmp_path / "empty").mkdir()
    result = runner.invoke(app, ["eval", "--policy", str(hand_policy), "--objects", str(tmp_path / "empty")])
    assert result.exit_code != 0 and "no object .xml files" in result.output and "empty" in result.output


def test_the_expert_column_is_each_stages_own_expert_by_its_groups():
    from vrdemo.envs import stages
    from vrdemo.envs.lift.config import LiftEnvConfig
    from vrdemo.evaluation.protocol import expert_rates

    rates = expert_rates(stages.LIFT, LiftEnvConfig(), 8, (1, 2), ["top", "side"])
    assert set(rates) == {"all", "top", "side"}
    assert rates["all"][0] >= 0.5  # the scripted reach with the scripted grasp lifts most cylinders


def test_novel_objects_standing_are_reported_with_and_without_the_awkward_poses(hand_policy):
    stand = [("spawn.custom_stand_prob", "1", "--set spawn.custom_stand_prob=1")]
    report = run_eval("hand", hand_policy, 12, (4, 5), novel_object_paths(), 0.6, env_overrides=stand)
    share, without = report.extra["awkward share"], report.extra["awkward poses left out"]
    seeds = report.per_seed
    assert 0 < share[0] < 1  # the bottle and the hammer stand awkwardly, the donut has no awkward part
    donut = [r["groups"].get("donut") for r in seeds]
    assert without[0] == pytest.approx(np.mean(donut))  # only donuts are left
    flat = run_eval("hand", hand_policy, 12, (4,), novel_object_paths(), 0.6)
    assert "awkward share" not in flat.extra  # lying as their files rest, none is awkward
    with pytest.raises(ConfigError, match="spawn.nope"):
        run_eval("hand", hand_policy, 2, (4,), env_overrides=[("spawn.nope", "1", "--set spawn.nope=1")])


def test_eval_refuses_a_policy_of_the_other_stage(hand_policy):
    with pytest.raises(ConfigError, match="hand-stage policy"):
        run_eval("lift", hand_policy, episodes=2, seeds=(1,))


@pytest.mark.slow
def test_table1_runs_every_combination_and_puts_the_paper_beside(temporary_store, tmp_path):
    from vrdemo.evaluation.table1 import combination_config, run_table1
    from vrdemo.ingest.pipeline import ingest
    from vrdemo.paths import samples_dir
    from vrdemo.policies.config import TrainConfig

    base = from_dict(
        TrainConfig,
        {
            "max_steps": 1024,
            "num_envs": 16,
            "eval_episodes": 8,
            "ppo": {"buffer_size": 1024, "time_horizon": 32},
            "network": {"sequence_length": 32},
            "pretrain": {"epochs": 2},
        },
    )
    ppo = combination_config(base, "ppo", 0.1, True)
    assert (
        ppo.pretrain.epochs == 0 and base.pretrain.epochs == 2
    )  # no BC, no pretraining; the base is untouched
    assert combination_config(base, "ppo+gail+bc", 0.3, False).network.lstm is False and base.network.lstm
    data = ingest([samples_dir("hand-scripted")]).version
    only = ["PPO", "PPO+GAIL+BC (0.1), no LSTM"]
    rows = run_table1(base, data, tmp_path / "t1", episodes=4, seeds=(1, 2), only=only)
    assert [r.name for r in rows] == only
    text = (tmp_path / "t1" / "table1.md").read_text()
    assert "| PPO | " in text and "(60.8%)" in text and "(82.0%)" in text
    assert (tmp_path / "t1" / "table1_curves.png").stat().st_size > 5_000
    again = run_table1(
        base, data, tmp_path / "t2", episodes=4, seeds=(1, 2), only=["PPO"]
    )  # resumes: reuses the version
    assert again[0].version == rows[0].version


@pytest.mark.slow
def test_videos_are_named_by_the_outcome_they_show(hand_policy, tmp_path):
    import av

    from vrdemo.evaluation.videos import render_episodes
    from vrdemo.policies.checkpoint import load_policy

    net, _ = load_policy(hand_policy, stage="hand")
    scene = run_eval("hand", hand_policy, episodes=4, seeds=(1,)).failures[0]["scene"]
    videos = render_episodes(net, "hand", [scene, scene], tmp_path, wanted=[False, True], attempts=2)
    # An untrained hand fails: the first asks for that and gets it at once; the second asks
    # for a success, tries twice, and is still named by the failure it shows.
    assert [(v.success, v.attempts) for v in videos] == [(False, 1), (False, 2)]
    assert [v.path.name for v in videos] == ["hand_00_failure.mp4", "hand_01_failure.mp4"]
    with av.open(str(videos[0].path)) as container:
        assert sum(1 for _ in container.decode(video=0)) > 10


@pytest.mark.parametrize("stage", ["hand", "lift"])
def test_a_training_runs_check_is_the_tests_first_seed_and_is_taken_as_it_is(stage, hand_policy):
    """`make demo` takes the training's check as the test's seed 1241 instead of running it again: the same episodes."""
    from tiny_training import train_config
    from vrdemo.policies.run import EVAL_SEED, train_stage

    cfg = train_config(
        {
            "stage": stage,
            "algorithm": "ppo",
            "max_steps": 256,
            "num_envs": 4,
            "checkpoint_every": 10**9,
            "eval_episodes": 5,
            "ppo": {"buffer_size": 256, "time_horizon": 32, "batch_size": 64},
            "network": {"lstm": stage == "hand", "sequence_length": 32, "hidden_units": 32},
            "pretrain": {"epochs": 0},
        }
    )
    run = train_stage(cfg, skill=hand_policy if stage == "lift" else None, run_name="check")
    assert run.check is not None and len(run.check) == 5
    assert run.eval_success == pytest.approx(np.mean([o["success"] for o in run.check]))
    from vrdemo.policies.checkpoint import load_policy
    from vrdemo.policies.episodes import evaluate
    from vrdemo.policies.skill import PolicySkill

    net, _ = load_policy(run.version / f"{stage}.pt", stage=stage)
    skill = PolicySkill(hand_policy, 50, seed=EVAL_SEED) if stage == "lift" else None
    assert evaluate(net, stage, 5, EVAL_SEED, skill=skill) == run.check  # what run_eval runs for that seed
    ran = run_eval(stage, run.version, episodes=5, seeds=(EVAL_SEED,))
    taken = run_eval(stage, run.version, episodes=5, seeds=(EVAL_SEED,), known={EVAL_SEED: run.check})
    assert ran.failures == taken.failures and ran.per_seed == taken.per_seed
    failed = [i for i, o in enumerate(run.check) if not o["success"]]
    assert [f["episode"] for f in ran.failures] == failed  # the check's own episodes, one for one
    with pytest.raises(ConfigError, match="known episodes"):
        run_eval(stage, run.version, 5, (EVAL_SEED,), friction=0.6, known={EVAL_SEED: run.check})

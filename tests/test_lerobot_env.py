"""vrdemo's stages as LeRobot envs: the gym env lerobot-eval steps, the plugin, and LeRobot policies in `vrdemo eval`."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from lerobot_policies import save_act_policy
from vrdemo.cli import app
from vrdemo.config import ConfigError
from vrdemo.envs import stages
from vrdemo.envs.actions import DIRECTION
from vrdemo.envs.commands import stick_for
from vrdemo.envs.hand.env import ProximityGraspEnv
from vrdemo.envs.hand.expert import HandExpert
from vrdemo.envs.lerobot_env import LeRobotStageEnv, feature_problems, lerobot_features
from vrdemo.envs.lift.env import GraspAndLiftEnv
from vrdemo.envs.lift.expert import LiftExpert
from vrdemo.evaluation.lerobot_policy import check_fits, evaluate_lerobot
from vrdemo.policies.stage_env import StageEnv

runner = CliRunner()
REPO = Path(__file__).resolve().parents[1]
LEROBOT_EVAL = Path(sys.executable).parent / "lerobot-eval"


def _full_obs(stage: str, obs: dict) -> np.ndarray:
    spec = stages.get(stage)
    full = np.zeros(spec.obs_size, np.float32)
    full[spec.state_index] = obs["agent_pos"]
    full[spec.environment_index] = obs["environment_state"]
    return full


def test_observation_is_the_stage_observation_split_by_name():
    spec = stages.get("hand")
    env, native = LeRobotStageEnv("hand"), ProximityGraspEnv()
    try:
        obs, info = env.reset(seed=3)
        full, native_info = native.reset(seed=3)
        assert info["scene"] == native_info["scene"]
        assert obs["agent_pos"].dtype == np.float32 and obs["agent_pos"].shape == (len(spec.state_names),)
        np.testing.assert_array_equal(obs["agent_pos"], full[spec.state_index])
        np.testing.assert_array_equal(obs["environment_state"], full[spec.environment_index])
        assert "joint.f1_prox" in spec.state_names and "type.cube" in spec.environment_names
        assert env.action_names == spec.continuous_names and env.action_space.shape == (8,)
        assert env.task_description == f"grasp the {info['scene']['kind']}"
        assert env._max_episode_steps == 80
    finally:
        env.close()
        native.close()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_continuous_commands_drive_the_env_as_the_env_s_own_discrete_actions(seed):
    """The scripted expert's wanted joint angles, given as LeRobot's continuous action, make the very
    episode its discrete actions make in vrdemo's own env (the one mapping, discretize)."""
    env, native = LeRobotStageEnv("hand"), ProximityGraspEnv()
    expert, native_expert = HandExpert.for_batch(env.sim), HandExpert.for_batch(native.sim)
    try:
        obs, _ = env.reset(seed=seed)
        full, _ = native.reset(seed=seed)
        for k in range(80):
            theta = expert.desired(_full_obs("hand", obs)[None])[0]
            obs, reward, terminated, truncated, info = env.step(theta.astype(np.float32))
            full, native_reward, native_done, _, native_info = native.step(
                native_expert.act(native.sim, full[None])[0]
            )
            np.testing.assert_array_equal(_full_obs("hand", obs), full)
            assert terminated == native_done and not truncated
            assert info["is_success"] == (native_done and native_info["success"])
        assert terminated and reward == native_reward
    finally:
        env.close()
        native.close()


def test_the_lift_s_controller_commands_drive_the_env_as_its_own_discrete_actions():
    """The scripted reach expert's actions, given as the controller position, thumbstick and button
    they stand for, make the very episode they make in vrdemo's own lift env, scripted grasp and all."""
    env, native = LeRobotStageEnv("lift"), GraspAndLiftEnv()
    expert, native_expert = LiftExpert(1), LiftExpert(1)
    try:
        obs, info = env.reset(seed=5)
        full, native_info = native.reset(seed=5)
        assert info["scene"] == native_info["scene"] and env._max_episode_steps == 442
        assert env.task_description == f"{info['scene']['task']} grasp and lift the cylinder"
        for k in range(env._max_episode_steps):
            wanted = native_expert.act(native.sim)
            assert (expert.act(env.sim) == wanted).all()
            sim = env.sim
            controller = sim.target[0] + DIRECTION[wanted[0, :3]] * 1.5 * sim.target_step
            command = np.concatenate([controller, stick_for(wanted[:, 3], wanted[:, 4])[0], wanted[0, 5:]])
            obs, reward, terminated, truncated, info = env.step(command.astype(np.float32))
            full, _, native_terminated, native_truncated, native_info = native.step(wanted[0])
            np.testing.assert_array_equal(_full_obs("lift", obs), full)
            assert (terminated, truncated) == (native_terminated, native_truncated)
            if terminated or truncated:
                break
        assert terminated and info["is_success"] == native_info["success"] is True
        assert info["task"] == native_info["task"]
    finally:
        env.close()
        native.close()


def test_feature_problems_name_what_differs():
    assert feature_problems("hand", *_split(lerobot_features("hand"))) == []
    lift = feature_problems("hand", *_split(lerobot_features("lift")))
    assert any("observation.state as STATE (18,); the hand env gives STATE (19,)" in p for p in lift)
    assert any("action (6,); the hand env takes (8,)" in p for p in lift)
    image = dict(lerobot_features("hand"), **{"observation.images.side": ("VISUAL", (3, 96, 96))})
    assert any(
        "observation.images.side" in p and "does not give" in p
        for p in feature_problems("hand", *_split(image))
    )
    assert feature_problems("hand", {}, {}) == [
        "it takes no inputs",
        "it gives no action; the hand env takes action (8,)",
    ]


def _split(features: dict) -> tuple[dict, dict]:
    return (
        {k: v for k, v in features.items() if v[0] != "ACTION"},
        {k: v for k, v in features.items() if v[0] == "ACTION"},
    )


class ExpertAsPolicy:
    """The scripted expert behind LeRobotPolicy's interface (act(obs, tasks) -> theta, reset())."""

    def __init__(self, sim):
        self.expert = HandExpert(sim.lo, sim.hi)
        self.resets = 0

    def reset(self):
        self.resets += 1
        self.expert.reset(0)

    def act(self, obs, tasks):
        if len(self.expert.contact_angle) != len(obs):
            self.expert.reset(len(obs))
        assert all(t.startswith("grasp the ") for t in tasks)
        return self.expert.desired(obs)


def test_lerobot_policies_play_the_protocol_s_scenes_in_rounds():
    """Slot i's k-th episode is the scene vrdemo's own evaluation gives slot i's k-th episode; the policy
    is reset between rounds; the count is exact when it is not a multiple of the slots."""
    env = StageEnv("hand", 2, 7)
    draws = [
        [env.sim.scenes[i].to_dict()] + [env.sim.sample_scene(env.rngs[i]).to_dict() for _ in range(2)]
        for i in range(2)
    ]
    policy = ExpertAsPolicy(env.sim)
    env.close()
    outcomes = evaluate_lerobot(policy, "hand", 5, seed=7, num_envs=2)
    assert [o["scene"] for o in outcomes] == [draws[0][0], draws[1][0], draws[0][1], draws[1][1], draws[0][2]]
    assert policy.resets == 3
    assert [o["object"] for o in outcomes] == [o["scene"]["kind"] for o in outcomes]
    assert sum(o["success"] for o in outcomes) >= 3  # the scripted expert grasps most objects


@pytest.fixture(scope="module")
def act_folders(tmp_path_factory):
    root = tmp_path_factory.mktemp("act")
    return {
        "hand": save_act_policy(root / "hand" / "pretrained_model", "hand"),
        # it presses the grasp button at once, holding the IK target where it starts: a short episode
        "lift": save_act_policy(
            root / "lift" / "pretrained_model", "lift", action_mean=[0.42, 0.0, 0.48, 0, 0, 1]
        ),
    }


@pytest.fixture(scope="module")
def hand_skill(tmp_path_factory):
    """An untrained vrdemo hand policy for the lift's skill slot."""
    import torch

    from vrdemo.policies.checkpoint import save_policy
    from vrdemo.policies.config import NetworkConfig
    from vrdemo.policies.networks import PolicyNet

    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("skill") / "hand.pt"
    save_policy(path, PolicyNet(38, (3,) * 8, NetworkConfig(), 1), "hand", 38, {"note": "untrained"})
    return path


def _lerobot_eval(*args: str, out: Path) -> subprocess.CompletedProcess:
    environment = dict(os.environ, PYTHONPATH=str(REPO), MUJOCO_GL="egl", HF_HUB_OFFLINE="1")
    return subprocess.run(
        [
            str(LEROBOT_EVAL),
            *args,
            "--policy.device=cpu",
            f"--output_dir={out}",
            "--eval.use_async_envs=false",
            # lerobot-eval renders its first 10 episodes to MP4: small frames without shadows are quick
            "--env.video_width=64",
            "--env.video_height=48",
            "--env.video_shadows=false",
        ],
        capture_output=True,
        text=True,
        env=environment,
        timeout=600,
    )


def test_lerobot_eval_runs_a_lerobot_policy_in_the_hand_env(act_folders, tmp_path):
    run = _lerobot_eval(
        "--env.type=vrdemo_hand",
        f"--policy.path={act_folders['hand']}",
        "--eval.n_episodes=2",
        "--eval.batch_size=2",
        out=tmp_path / "eval",
    )
    assert run.returncode == 0, run.stderr[-3000:]
    assert "'pc_success':" in run.stderr + run.stdout
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    overall = info["overall"]
    assert overall["n_episodes"] == 2 and 0.0 <= overall["pc_success"] <= 100.0
    successes = info["per_task"][0]["metrics"]["successes"]
    assert len(successes) == 2 and all(isinstance(s, bool) for s in successes)
    assert overall["pc_success"] == pytest.approx(100.0 * sum(successes) / 2)
    assert len(overall["video_paths"]) == 2 and all(
        Path(p).stat().st_size > 0 for p in overall["video_paths"]
    )


def test_lerobot_eval_runs_a_lerobot_policy_in_the_lift_env_with_the_hand_skill(
    act_folders, hand_skill, tmp_path
):
    run = _lerobot_eval(
        "--env.type=vrdemo_lift",
        f"--env.skill={hand_skill}",
        f"--policy.path={act_folders['lift']}",
        "--eval.n_episodes=1",
        "--eval.batch_size=1",
        out=tmp_path / "eval",
    )
    assert run.returncode == 0, run.stderr[-3000:]
    overall = json.loads((tmp_path / "eval" / "eval_info.json").read_text())["overall"]
    assert overall["n_episodes"] == 1 and overall["pc_success"] in (0.0, 100.0)
    missing = _lerobot_eval(
        "--env.type=vrdemo_lift",
        f"--env.skill={tmp_path / 'none.pt'}",
        f"--policy.path={act_folders['lift']}",
        "--eval.n_episodes=1",
        out=tmp_path / "e2",
    )
    assert missing.returncode == 2 and "none.pt: no such policy file" in missing.stderr


def test_lerobot_eval_refuses_a_policy_of_another_stage(act_folders, tmp_path):
    run = _lerobot_eval(
        "--env.type=vrdemo_hand",
        f"--policy.path={act_folders['lift']}",
        "--eval.n_episodes=1",
        out=tmp_path / "e",
    )
    assert run.returncode == 2
    assert "does not fit the hand env" in run.stderr and "action (6,)" in run.stderr
    assert "Traceback" not in run.stderr


def test_vrdemo_eval_scores_a_lerobot_policy_with_the_protocol(act_folders, tmp_path):
    result = runner.invoke(
        app,
        [
            "eval",
            "--policy",
            str(act_folders["hand"]),
            "--episodes",
            "3",
            "--seeds",
            "1",
            "--seeds",
            "2",
            "--out",
            str(tmp_path / "e"),
        ],
    )
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "e" / "eval.json").read_text())
    assert report["stage"] == "hand" and report["episodes"] == 3 and report["seeds"] == [1, 2]
    rates = [row["success"] for row in report["per_seed"]]
    assert len(rates) == 2 and all(0.0 <= r <= 1.0 for r in rates)
    assert report["overall"] == pytest.approx([np.mean(rates), np.std(rates)])
    assert len(report["failures"]) == sum(round((1 - r) * 3) for r in rates)
    assert set(report["groups"]) <= {"cube", "cylinder", "sphere"}
    assert (tmp_path / "e" / "eval.md").read_text().startswith(f"Policy `{act_folders['hand']}`")


def test_vrdemo_eval_scores_a_lerobot_policy_in_the_lift_with_the_skill_it_is_given(
    act_folders, hand_skill, tmp_path
):
    args = [
        "eval",
        "--policy",
        str(act_folders["lift"]),
        "--stage",
        "lift",
        "--episodes",
        "2",
        "--seeds",
        "1",
    ]
    result = runner.invoke(app, args + ["--skill", str(hand_skill), "--out", str(tmp_path / "e")])
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "e" / "eval.json").read_text())
    assert set(report["extra"]) == {"correct activation", "p_grasp"}
    assert set(report["groups"]) <= {"top", "side"} and len(report["per_seed"]) == 1
    assert 0.0 <= report["overall"][0] <= 1.0
    result = runner.invoke(app, args)
    assert result.exit_code == 2 and "names no hand skill; pass --skill" in result.output


def test_vrdemo_eval_refuses_a_lerobot_policy_that_does_not_fit(act_folders, tmp_path):
    result = runner.invoke(
        app, ["eval", "--policy", str(act_folders["lift"]), "--stage", "hand", "--episodes", "1"]
    )
    assert result.exit_code == 2
    assert (
        "does not fit the hand env" in result.output and "observation.state as STATE (18,)" in result.output
    )
    result = runner.invoke(
        app,
        [
            "eval",
            "--policy",
            str(act_folders["hand"]),
            "--stage",
            "lift",
            "--episodes",
            "1",
            "--skill",
            "x.pt",
        ],
    )
    assert result.exit_code == 2 and "does not fit the lift env" in result.output
    result = runner.invoke(app, ["eval", "--policy", str(act_folders["hand"]), "--video", "1"])
    assert result.exit_code == 2 and "lerobot-eval writes a LeRobot policy's videos" in result.output


def test_a_policy_whose_dataset_names_its_features_otherwise_is_refused(act_folders, tmp_path):
    import shutil

    spec = stages.get("hand")
    folder, root = tmp_path / "pretrained_model", tmp_path / "dataset"
    shutil.copytree(act_folders["hand"], folder)
    (folder / "train_config.json").write_text(
        json.dumps({"dataset": {"repo_id": "local/x", "root": str(root)}})
    )
    names = {"observation.state": list(spec.state_names), "action": list(spec.continuous_names)}
    names["observation.environment_state"] = list(spec.environment_names)
    (root / "meta").mkdir(parents=True)

    def write_info():
        info = {
            "features": {k: {"dtype": "float32", "shape": [len(v)], "names": v} for k, v in names.items()}
        }
        (root / "meta" / "info.json").write_text(json.dumps(info))

    write_info()
    assert check_fits(folder, "hand") == "act"
    names["observation.state"][3:5] = names["observation.state"][4:2:-1]  # two joints swapped
    write_info()
    with pytest.raises(ConfigError, match="names observation.state otherwise than the hand env"):
        check_fits(folder, "hand")
    result = runner.invoke(app, ["eval", "--policy", str(folder), "--episodes", "1"])
    assert result.exit_code == 2 and "joint.f2_spread for joint.f1_spread" in result.output


def test_vrdemo_eval_refuses_processors_that_would_import_a_class(act_folders, tmp_path):
    import shutil

    folder = tmp_path / "pretrained_model"
    shutil.copytree(act_folders["hand"], folder)
    pipeline = json.loads((folder / "policy_postprocessor.json").read_text())
    pipeline["steps"].append({"class": "subprocess.Popen", "config": {"args": ["true"]}})
    (folder / "policy_postprocessor.json").write_text(json.dumps(pipeline))
    result = runner.invoke(app, ["eval", "--policy", str(folder), "--episodes", "1"])
    assert result.exit_code == 2
    assert (
        "policy_postprocessor.json: step 2 is not one of LeRobot's registered processor steps"
        in result.output
    )
    assert "'subprocess.Popen'" in result.output


def test_the_plugin_registers_both_stages_as_lerobot_finds_plugins():
    from lerobot.envs.configs import EnvConfig
    from lerobot.envs.utils import env_to_policy_features
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()
    for stage in ("hand", "lift"):
        config = EnvConfig.get_choice_class(f"vrdemo_{stage}")()
        assert config.type == f"vrdemo_{stage}"
        features = env_to_policy_features(config)
        assert {k: (f.type.name, f.shape) for k, f in features.items()} == lerobot_features(stage)

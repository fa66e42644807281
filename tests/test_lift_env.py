import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import vrdemo.envs  # noqa: F401  (registers the ids)
from vrdemo.config import ConfigError
from vrdemo.envs.hand.sim import OBS_NAMES as HAND_OBS_NAMES
from vrdemo.envs.lift.config import LiftEnvConfig, ZoneConfig
from vrdemo.envs.lift.env import GraspAndLiftEnv
from vrdemo.envs.lift.expert import LiftExpert, run_lift_expert
from vrdemo.envs.lift.geometry import grasp_zones, hand_rotation, palm_pose, solve_arm
from vrdemo.envs.lift.sim import LiftBatch, LiftScene
from vrdemo.envs.lift.wam_kinematics import WAM_LIMITS
from vrdemo.envs.observation import observation_space
from vrdemo.envs.skill import ScriptedGraspSkill


@pytest.fixture(scope="module")
def batch():
    b = LiftBatch(LiftEnvConfig(), num_envs=4)
    yield b
    b.close()


def test_gymnasium_checker_and_spaces():
    env = gym.make("vrdemo/GraspAndLift-v0")
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=3)
    assert obs.shape == (36,) and env.observation_space.contains(obs)
    assert list(env.action_space.nvec) == [3, 3, 3, 3, 3, 2]
    assert info["scene"]["task"] in ("top", "side")
    env.close()


def test_same_seed_and_actions_give_the_same_episode():
    rng = np.random.default_rng(0)
    actions = rng.integers(0, [3, 3, 3, 3, 3, 1], size=(60, 6))
    runs = []
    for _ in range(2):
        env = GraspAndLiftEnv()
        obs, _ = env.reset(seed=11)
        trace = [obs]
        for a in actions:
            trace.append(env.step(a)[0])
        runs.append(np.array(trace))
        env.close()
    np.testing.assert_array_equal(runs[0], runs[1])
    assert np.abs(runs[0][-1] - runs[0][0]).max() > 0.01  # the actions did move the arm


def test_ik_reaches_grasp_poses_in_the_spawn_area(batch):
    rng = np.random.default_rng(2)
    n = 64
    sp = batch.config.spawn
    target = np.column_stack([rng.uniform(*sp.x, n), rng.uniform(*sp.y, n), rng.uniform(0.25, 0.4, n)])
    pitch = np.zeros(n)
    yaw = rng.uniform(-np.pi, np.pi, n)
    q = solve_arm(np.tile(batch.q_home, (n, 1)), target, pitch, yaw, 60, batch.config.ik_elbow_weight)
    pos, rot = palm_pose(q)
    error = np.linalg.norm(pos - target, axis=1)
    assert np.mean(error < 0.002) >= 0.9, np.sort(error)[-5:]
    tilt = np.arccos(np.clip(-rot[:, 2, 2], -1, 1))
    assert np.median(tilt) < 0.01
    assert np.all(q >= WAM_LIMITS[:, 0] - 1e-9) and np.all(q <= WAM_LIMITS[:, 1] + 1e-9)


def test_ik_fails_gracefully_on_unreachable_targets(batch):
    far = np.array([[2.0, 0.0, 0.3], [0.0, 0.0, 3.0]])
    q = solve_arm(
        np.tile(batch.q_home, (2, 1)), far, np.zeros(2), np.zeros(2), 60, batch.config.ik_elbow_weight
    )
    assert np.all(np.isfinite(q))
    assert np.all(q >= WAM_LIMITS[:, 0] - 1e-9) and np.all(q <= WAM_LIMITS[:, 1] + 1e-9)
    error = np.linalg.norm(palm_pose(q)[0] - far, axis=1)
    assert np.all(error > 0.3)  # it cannot get there ...
    # ... but it stretched towards it: the wrist centre (12 cm above the palm, palm down)
    # ends about one arm's length (0.55 + 0.3 m) from the shoulder, 0.946 m up.
    shoulder_to_wrist = np.linalg.norm(far[0] + [0, 0, 0.12] - [0, 0, 0.646])
    assert error[0] < shoulder_to_wrist - 0.85 + 0.02


def test_zones_geometry():
    zones = ZoneConfig()
    obj = np.array([[0.6, 0.0, 0.23]])
    up = np.eye(3)[None]
    r, h = np.array([0.03]), np.array([0.08])
    above = obj + [0, 0, h[0] + 0.012]
    down = hand_rotation(np.zeros(1), np.zeros(1))
    assert grasp_zones(above, down, obj, up, r, h, zones).tolist() == [[True, False]]
    tilted = hand_rotation(np.array([0.6]), np.zeros(1))  # 34 deg off vertical
    assert grasp_zones(above, tilted, obj, up, r, h, zones).tolist() == [[False, False]]
    too_high = obj + [0, 0, h[0] + 0.06]
    assert grasp_zones(too_high, down, obj, up, r, h, zones).tolist() == [[False, False]]
    beside = obj + [0, -(r[0] + 0.012), 0.0]
    facing = hand_rotation(np.array([np.pi / 2]), np.array([np.pi / 2]))  # palm towards +y, at the axis
    assert grasp_zones(beside, facing, obj, up, r, h, zones).tolist() == [[False, True]]
    away = hand_rotation(np.array([np.pi / 2]), np.array([-np.pi / 2]))
    assert grasp_zones(beside, away, obj, up, r, h, zones).tolist() == [[False, False]]


def test_activation_outside_any_zone_is_not_correct():
    env = GraspAndLiftEnv()
    env.reset(seed=1)
    obs, reward, terminated, truncated, info = env.step(np.array([0, 0, 0, 0, 0, 1]))
    assert info["agent_control"] is False  # the skill has the hand now
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(np.zeros(6, np.int64))
    assert info["activated"] and not info["correct_activation"]
    assert info["activation_zone"] == []
    assert reward == 0.0 and not info["success"]
    env.close()


def _run(batch, expert, scenes):
    for i, scene in enumerate(scenes):
        batch.reset(i, scene)
    expert.reset()
    over = np.zeros(batch.num_envs, bool)
    success = np.zeros(batch.num_envs, bool)
    reward = np.zeros(batch.num_envs)
    while not over.all():
        result = batch.step(expert.act(batch))
        ended = (result.terminated | result.truncated) & ~over
        success[ended], reward[ended] = result.success[ended], result.reward[ended]
        over |= ended
    return success, reward


def test_side_zone_activation_for_a_top_task_is_not_rewarded(batch):
    rng = np.random.default_rng(5)
    side_scenes = [batch.sample_scene(rng, task="side") for _ in range(batch.num_envs)]
    success, _ = _run(batch, LiftExpert(batch.num_envs), side_scenes)
    assert success.mean() >= 0.75  # the side grasp itself works here ...
    top_scenes = [LiftScene.from_dict(dict(s.to_dict(), task="top")) for s in side_scenes]
    wrong = LiftExpert(batch.num_envs, approach_task=np.ones(batch.num_envs, np.int64))
    success, reward = _run(batch, wrong, top_scenes)
    assert batch.activation_zones[:, 1].all() and not batch.activation_zones[:, 0].any()
    assert not batch.correct.any()
    assert not success.any() and np.all(reward == 0)
    assert batch.lifted.mean() >= 0.75  # ... and is lifted, but it was the wrong task


class RecordingSkill(ScriptedGraspSkill):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.calls = []

    def act(self, obs, slots, first):
        self.calls.append((obs.copy(), np.array(slots), np.array(first)))
        return super().act(obs, slots, first)


def test_skill_slot_receives_hand_stage_observations():
    config = LiftEnvConfig()
    probe = LiftBatch(config, num_envs=1)
    skill = RecordingSkill(probe.lm.hand_range, config.hand_initial_targets, probe.hand_step, 2)
    probe.close()
    batch = LiftBatch(config, num_envs=2, skill=skill)
    rng = np.random.default_rng(0)
    scenes = [batch.sample_scene(rng, task=t) for t in ("top", "side")]
    success, _ = _run(batch, LiftExpert(2), scenes)
    batch.close()
    space = observation_space(HAND_OBS_NAMES)
    per_slot = {0: 0, 1: 0}
    for obs, slots, first in skill.calls:
        assert obs.shape == (len(slots), 38) and obs.dtype == np.float32
        assert all(space.contains(o) for o in obs)
        assert np.all(obs[:, 35:38] == [0, 1, 0])  # a cylinder
        for o, s, f in zip(obs, slots, first):
            assert f == (per_slot[s] == 0)
            per_slot[s] += 1
    assert per_slot == {0: config.n_grasp, 1: config.n_grasp}
    first_obs = {s: o for obs, slots, first in skill.calls for o, s, f in zip(obs, slots, first) if f}
    for s in (0, 1):
        p1, p2 = first_obs[s][19:22], first_obs[s][22:25]
        centre = (p1 + p2) / 2 * 0.15  # the cylinder in the palm frame, metres
        assert 0.02 < centre[2] < 0.12, centre  # in front of the palm
        assert np.hypot(centre[0], centre[1]) < 0.02
    assert success.all()


@pytest.mark.slow
def test_scripted_experts_solve_both_tasks():
    for task in ("top", "side"):
        outcomes = run_lift_expert(LiftEnvConfig(), episodes=16, seed=0, num_envs=16, task=task)
        rate = np.mean([o["success"] for o in outcomes])
        assert rate >= 0.9, (task, rate)


def test_bad_config_and_scene_are_refused():
    with pytest.raises(ConfigError, match="reach"):
        LiftBatch(LiftEnvConfig(initial_target=[3.0, 0.0, 0.5]), num_envs=1)
    with pytest.raises(ConfigError, match="task"):
        LiftScene.from_dict(
            {
                "task": "middle",
                "position": [0.6, 0, 0.2],
                "quat": [1, 0, 0, 0],
                "radius": 0.03,
                "half_length": 0.08,
                "mass": 0.2,
                "friction": 0.8,
            }
        )


def test_the_object_weighs_what_its_scene_says_in_the_contact_constants_too(batch):
    # MuJoCo derives contact softness from the compiled masses; a scene's mass is set after compiling.
    rng = np.random.default_rng(3)
    for mass in (0.05, 0.9):
        scene = batch.sample_scene(rng)
        scene.mass = mass
        batch.reset(0, scene)
        model = batch.models[0]
        dof = model.jnt_dofadr[model.body_jntadr[batch.lm.object_body]]
        np.testing.assert_allclose(model.dof_M0[dof : dof + 3], mass, rtol=1e-3)
        assert model.stat.meaninertia == pytest.approx(model.dof_M0.mean())

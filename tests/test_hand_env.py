import os

import gymnasium as gym
import numpy as np
import pytest

import vrdemo  # noqa: F401  (registers the env ids)
from vrdemo.config import ConfigError, from_dict
from vrdemo.envs.actions import apply_actions, discretize
from vrdemo.envs.hand.config import HandEnvConfig
from vrdemo.envs.hand.env import ProximityGraspEnv, ProximityGraspVectorEnv
from vrdemo.envs.hand.expert import run_expert
from vrdemo.envs.hand.sim import OBS_SIZE, HandBatch
from vrdemo.envs.objects import load_custom_object


def test_registered_lazily_and_spaces():
    env = gym.make("vrdemo/ProximityGrasp-v0")
    assert env.observation_space.shape == (OBS_SIZE,)
    assert list(env.action_space.nvec) == [3] * 8
    obs, info = env.reset(seed=0)
    assert obs.shape == (38,) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    assert set(info["scene"]) >= {"kind", "position", "quat", "size", "mass", "friction"}
    env.close()


def test_observation_layout():
    env = ProximityGraspEnv()
    obs, info = env.reset(seed=5)
    kind = info["scene"]["kind"]
    one_hot = obs[35:38]
    assert one_hot.sum() == 1 and one_hot[["cube", "cylinder", "sphere"].index(kind)] == 1
    assert np.all(obs[:3] == 0), "no bumper touches the object at reset"
    assert np.all(np.abs(obs[3:35]) <= 1)
    # The bounding box is below the palm: positive depth along the palm normal (hand z).
    assert obs[21] > 0 and obs[24] > 0
    env.close()


def _rollout(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    trajectory = [obs]
    for a in actions:
        obs, *_ = env.step(a)
        trajectory.append(obs)
    return np.array(trajectory)


def test_deterministic_for_seed_and_actions():
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 3, size=(30, 8))
    a = _rollout(ProximityGraspEnv(), 11, actions)
    b = _rollout(ProximityGraspEnv(), 11, actions)
    np.testing.assert_array_equal(a, b)
    c = _rollout(ProximityGraspEnv(), 12, actions)
    assert not np.array_equal(a, c)


def test_explicit_scene_replays_the_sampled_one():
    env = ProximityGraspEnv()
    _, info = env.reset(seed=3)
    scene = info["scene"]
    actions = np.random.default_rng(1).integers(0, 3, size=(20, 8))
    first = [env.step(a)[0] for a in actions]
    env.reset(options={"scene": scene})
    second = [env.step(a)[0] for a in actions]
    np.testing.assert_array_equal(np.array(first), np.array(second))


def test_batched_equals_single():
    cfg = HandEnvConfig()
    single = HandBatch(cfg, 1, 1)
    batch = HandBatch(cfg, 3, 2)
    rng = np.random.default_rng(4)
    scenes = [batch.sample_scene(rng) for _ in range(3)]
    for i, s in enumerate(scenes):
        batch.reset(i, s)
    single.reset(0, scenes[1])
    actions = np.random.default_rng(2).integers(0, 3, size=(15, 3, 8))
    for a in actions:
        rb = batch.step(a)
        rs = single.step(a[1:2])
    np.testing.assert_allclose(rb.obs[1], rs.obs[0], atol=1e-6)


def test_action_rule_eq1_and_discretize():
    lo, hi = np.zeros(3), np.ones(3)
    tau = np.array([0.5, 0.5, 0.99])
    np.testing.assert_allclose(apply_actions(tau, np.array([0, 1, 1]), 0.04, lo, hi), [0.5, 0.54, 1.0])
    np.testing.assert_allclose(apply_actions(tau, np.array([2, 2, 0]), 0.04, lo, hi), [0.46, 0.46, 0.99])
    # |theta - tau| < step -> keep; otherwise the sign decides.
    theta = np.array([0.52, 0.60, 0.40, 0.54])
    np.testing.assert_array_equal(discretize(theta, np.full(4, 0.5), 0.04), [0, 1, 2, 1])


def test_joint_limits_respected():
    env = ProximityGraspEnv()
    env.reset(seed=0)
    lo, hi = env.sim.lo, env.sim.hi
    for t in range(79):
        env.step(np.full(8, 1 if t < 60 else 2))
        assert np.all(env.sim.targets >= lo) and np.all(env.sim.targets <= hi)
    q = env.sim.joint_angles()[0]
    assert np.all(q >= lo - 0.02) and np.all(q <= hi + 0.02)


def test_open_hand_fails_force_test():
    env = ProximityGraspEnv()
    env.reset(seed=1)
    done, info = False, {}
    while not done:
        _, reward, done, _, info = env.step(np.zeros(8, np.int64))
    assert reward == 0.0 and info["success"] is False
    assert not any(info["force_test"].values())


def test_expert_grasp_passes_force_test():
    outcomes = run_expert(HandEnvConfig(), episodes=24, seed=0, num_envs=24)
    rate = np.mean([o["success"] for o in outcomes])
    assert rate >= 0.8, f"expert success {rate:.2f}"
    kinds = {o["object"] for o in outcomes}
    assert kinds == {"cube", "cylinder", "sphere"}


def test_vector_env_autoresets_same_step():
    env = ProximityGraspVectorEnv(4, nthread=2)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (4, 38)
    for t in range(env.config.n_grasp):
        obs, reward, term, trunc, infos = env.step(env.action_space.sample())
    assert term.all() and infos["_final"].all()
    assert infos["force_test"].shape == (4, 6)
    assert np.all(env.sim.step_count == 0), "finished slots were reset in the same step"
    env.close()


@pytest.mark.parametrize(
    "scene_change, message",
    [
        ({"mass": -1.0}, "mass must be positive"),
        ({"kind": "pyramid"}, "unknown object kind"),
        ({"quat": [1.0, 1.0, 0.0, 0.0]}, "unit quaternion"),
    ],
)
def test_bad_scene_is_rejected(scene_change, message):
    env = ProximityGraspEnv()
    _, info = env.reset(seed=0)
    scene = dict(info["scene"], **scene_change)
    with pytest.raises(ConfigError, match=message):
        env.reset(options={"scene": scene})


def test_missing_object_file_is_rejected(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        ProximityGraspEnv({"objects": [str(tmp_path / "nope.xml")]})


def test_custom_object_file(tmp_path):
    path = tmp_path / "mug.xml"
    path.write_text(
        """<mujoco model="mug">
  <custom><text name="vrdemo_type" data="cylinder"/></custom>
  <worldbody><body name="object">
    <geom type="cylinder" size="0.035 0.045" density="400"/>
    <geom type="box" size="0.008 0.01 0.02" pos="0.045 0 0" density="400"/>
  </body></worldbody>
</mujoco>"""
    )
    env = ProximityGraspEnv({"objects": [str(path)]})
    obs, info = env.reset(seed=0)
    assert info["scene"]["kind"] == "mug"
    assert obs[36] == 1  # reported as a cylinder
    kind = env.sim.hm.kinds[0]
    np.testing.assert_allclose(kind.half_extents, [0.044, 0.035, 0.045], atol=1e-6)
    for _ in range(10):
        obs, *_ = env.step(np.zeros(8, np.int64))
    assert np.all(np.isfinite(obs))


def test_a_mesh_object_is_measured_from_its_vertices(tmp_path):
    """A lopsided mesh, which MuJoCo frames in tilted principal axes: its box is the vertices' own, not the
    principal-axis box rotated back (which overstated a scanned carton by 2.5 cm)."""
    vertices = [(0, 0, 0), (0.06, 0, 0), (0, 0.03, 0), (0, 0, 0.02), (0.01, 0.01, 0.02)]
    (tmp_path / "wedge.obj").write_text("".join(f"v {x} {y} {z}\n" for x, y, z in vertices))
    path = tmp_path / "wedge.xml"
    path.write_text(
        """<mujoco model="wedge">
  <custom><text name="vrdemo_type" data="cube"/></custom>
  <asset><mesh name="wedge" file="wedge.obj"/></asset>
  <worldbody><body name="object"><geom type="mesh" mesh="wedge" density="500"/></body></worldbody>
</mujoco>"""
    )
    _, kind = load_custom_object(path)
    np.testing.assert_allclose(kind.half_extents, [0.03, 0.015, 0.01], atol=1e-6)
    np.testing.assert_allclose(kind.center, [0.03, 0.015, 0.01], atol=1e-6)


def test_custom_object_without_type_is_rejected(tmp_path):
    path = tmp_path / "blob.xml"
    path.write_text(
        '<mujoco><worldbody><body name="object"><geom type="sphere" size="0.03"/></body></worldbody></mujoco>'
    )
    with pytest.raises(ConfigError, match="vrdemo_type"):
        ProximityGraspEnv({"objects": [str(path)]})


def test_render_rgb_array():
    env = ProximityGraspEnv(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (360, 480, 3) and frame.dtype == np.uint8
    assert frame.std() > 5, "the frame shows something"
    env.close()


def test_passes_gymnasium_env_checker():
    from gymnasium.utils.env_checker import check_env

    env = gym.make("vrdemo/ProximityGrasp-v0", render_mode="rgb_array")
    check_env(env.unwrapped)
    env.close()


def _placed(batch, kind: str, quat):
    """Slot 0 with `kind`'s box centre 12 cm below the palm centre, turned by `quat` (w, x, y, z)."""
    from vrdemo.envs.geometry import quat_to_mat
    from vrdemo.envs.hand.sim import HandScene

    centre = batch.hm.kinds[batch.kind_by_name(kind)].center
    position = batch.hm.palm_pos - [0, 0, 0.12] - quat_to_mat(np.asarray(quat, float)) @ centre
    batch.reset(0, HandScene(kind, position.tolist(), list(quat), [0, 0, 0], 0.2, 0.6))
    return batch.awkward(0)


def test_the_awkward_pose_is_the_neck_or_the_handle_pointing_at_the_palm():
    """The paper's awkward pose (section IV-A), on hand-placed poses of the novel bottle and hammer."""
    from vrdemo.envs.geometry import axis_angle_quat
    from vrdemo.evaluation.protocol import novel_object_paths

    batch = HandBatch(from_dict(HandEnvConfig, {"objects": novel_object_paths()}), num_envs=1)
    lying = [1.0, 0.0, 0.0, 0.0]
    neck_up = axis_angle_quat([0, -1, 0], np.pi / 2)  # the bottle's +x neck turned to +z, toward the palm
    assert not _placed(batch, "bottle", lying)
    assert _placed(batch, "bottle", neck_up)
    assert not _placed(batch, "bottle", axis_angle_quat([0, 1, 0], np.pi / 2))  # neck down, base to the palm
    assert _placed(batch, "bottle", axis_angle_quat([0, -1, 0], np.radians(60)))  # 30 deg from the palm
    assert not _placed(batch, "bottle", axis_angle_quat([0, -1, 0], np.radians(30)))  # 60 deg from it
    handle_up = axis_angle_quat([0, 1, 0], np.pi / 2)  # the handle (-x from the head) turned to +z
    assert _placed(batch, "hammer", handle_up)
    assert not _placed(batch, "hammer", lying)
    assert not _placed(batch, "donut", neck_up)  # no awkward part declared
    batch.close()


def test_standing_novel_objects_are_drawn_only_when_asked():
    from vrdemo.evaluation.protocol import novel_object_paths

    def scenes(extra: dict):
        batch = HandBatch(from_dict(HandEnvConfig, {"objects": novel_object_paths(), **extra}), num_envs=1)
        rng = np.random.default_rng(5)
        drawn = []
        for _ in range(30):
            scene = batch.sample_scene(rng)
            batch.reset(0, scene)
            drawn.append((scene.to_dict(), batch.awkward(0)))
        batch.close()
        return drawn

    flat = scenes({})
    assert scenes({"spawn": {"custom_stand_prob": 0.0}}) == flat  # the key's default changes no scene
    assert not any(awkward for _, awkward in flat)
    standing = scenes({"spawn": {"custom_stand_prob": 1.0}})
    assert all(awkward == (s["kind"] != "donut") for s, awkward in standing)
    assert scenes({"spawn": {"custom_stand_prob": 1.0}}) == standing  # the same seed, the same scenes


def test_a_bad_awkward_axis_or_stand_probability_is_refused_by_name(tmp_path):
    path = tmp_path / "rod.xml"
    path.write_text(
        """<mujoco><custom><text name="vrdemo_type" data="cylinder"/>
  <numeric name="vrdemo_awkward_axis" data="0 0 0"/></custom>
  <worldbody><body name="object"><geom type="capsule" size="0.01 0.05"/></body></worldbody></mujoco>"""
    )
    with pytest.raises(ConfigError, match="rod.xml: vrdemo_awkward_axis"):
        load_custom_object(path)
    with pytest.raises(ConfigError, match="spawn.custom_stand_prob"):
        from_dict(HandEnvConfig, {"spawn": {"custom_stand_prob": 1.5}})


def test_a_batch_takes_its_default_threads_from_the_environment(monkeypatch):
    from vrdemo.envs.batch import default_sim_threads

    monkeypatch.setenv("VRDEMO_SIM_THREADS", "3")
    assert default_sim_threads() == 3
    batch = HandBatch(HandEnvConfig(), num_envs=2)
    assert batch.nthread == 2  # never more threads than slots
    batch.close()
    monkeypatch.delenv("VRDEMO_SIM_THREADS")
    assert default_sim_threads() == (os.cpu_count() or 1)
    for bad in ("0", "two", "-1"):
        monkeypatch.setenv("VRDEMO_SIM_THREADS", bad)
        with pytest.raises(ConfigError, match="VRDEMO_SIM_THREADS"):
            default_sim_threads()


def test_a_scene_grasps_alike_whatever_other_kinds_its_env_holds():
    # MuJoCo derives contact softness from the masses it compiles; the slots' masses are the scene's.
    hammer = "envs/objects/hammer.xml"
    alone = HandBatch(HandEnvConfig(objects=[hammer], friction=0.6), 1, 1)
    among = HandBatch(
        HandEnvConfig(objects=["envs/objects/bottle.xml", "sphere", hammer], friction=0.6), 1, 1
    )
    scene = alone.sample_scene(np.random.default_rng(5))
    closing = np.zeros((30, 1, 8), np.int64)
    closing[:, :, 2:8] = 1  # every finger closes
    paths = []
    for batch in (alone, among):
        batch.reset(0, scene)
        mass = batch.models[0].dof_M0[:3].copy()  # the object's free joint: its translational inertia
        paths.append((mass, np.array([batch.step(a).obs[0] for a in closing])))
        batch.close()
    np.testing.assert_allclose(paths[0][0], scene.mass, rtol=1e-2)  # not the masses in the object files
    np.testing.assert_allclose(paths[0][0], paths[1][0], rtol=1e-4)
    np.testing.assert_allclose(paths[0][1], paths[1][1], atol=1e-3)

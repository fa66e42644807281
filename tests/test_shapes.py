"""The hand stage's procedural shapes (vrdemo.envs.shapes): valid scenes at the ends of every range, draws fixed
by the seed, bad ranges refused by key (test_training.py resumes a run over them bit for bit)."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from vrdemo.config import ConfigError, load_config
from vrdemo.envs.hand.config import HandEnvConfig
from vrdemo.envs.hand.sim import HandBatch, HandScene
from vrdemo.envs.objects import PRIMITIVE_TYPES
from vrdemo.envs.shapes import COM_VALUES, FAMILIES, SHAPE_TYPES, ShapesConfig, shape_geometry

SHAPES_ENV = {"objects": list(FAMILIES), "spawn": {"friction": [0.5, 1.0]}}


def _ends_scene(batch: HandBatch, family: str, upper: int, shift: float) -> HandScene:
    """A drawn scene of `family` whose sizes are all at the lower or upper ends of their ranges."""
    scene = batch.sample_scene(np.random.default_rng(upper), kind=family)
    params = ShapesConfig()._corner(family, upper)
    params[-COM_VALUES:] = [shift] * COM_VALUES
    return dataclasses.replace(scene, shape=params)


@pytest.mark.parametrize("upper", [0, 1])
def test_every_family_builds_a_resting_scene_at_the_ends_of_its_ranges(upper):
    batch = HandBatch(HandEnvConfig(objects=list(FAMILIES)), num_envs=len(FAMILIES), nthread=1)
    for i, family in enumerate(FAMILIES):
        # the shift at its largest, 0.3 of the half extent, on every axis
        half = shape_geometry(family, ShapesConfig()._corner(family, upper)).half_extents
        scene = _ends_scene(batch, family, upper, 0.0)
        scene.shape[-COM_VALUES:] = list(0.3 * half)
        batch.reset(i, scene)
        np.testing.assert_allclose(batch.half_extents[i], half)
        assert batch.type_index[i] == PRIMITIVE_TYPES.index(SHAPE_TYPES[family])
    start, _ = batch.object_pose()
    keep = np.zeros((len(FAMILIES), 8), int)
    for _ in range(10):  # 0.2 s with the hand still: each shape rests on its support, none sinks or flies
        obs = batch.step(keep).obs
    end, _ = batch.object_pose()
    assert np.all(np.isfinite(obs)) and np.abs(obs).max() <= 1
    drop = np.linalg.norm(end - start, axis=1)
    assert drop.max() < 0.01, dict(zip(FAMILIES, drop.round(4)))
    batch.close()


def test_a_shape_is_sized_as_its_scene_says():
    batch = HandBatch(HandEnvConfig(objects=["box", "ring"]), num_envs=1, nthread=1)
    scene = batch.sample_scene(np.random.default_rng(0), kind="box")
    scene.shape = [0.02, 0.03, 0.04, 0.0, 0.0, 0.0]
    batch.reset(0, scene)
    box = batch.hm.kind_geoms[batch.kind_by_name("box")][0]
    np.testing.assert_allclose(batch.models[0].geom_size[box], [0.02, 0.03, 0.04])
    ring = batch.sample_scene(np.random.default_rng(0), kind="ring")
    ring.shape = [0.03, 0.01, 0.0, 0.0, 0.0]
    batch.reset(0, ring)
    geoms = batch.hm.kind_geoms[batch.kind_by_name("ring")]
    centres = np.linalg.norm(batch.models[0].geom_pos[geoms], axis=1)
    np.testing.assert_allclose(centres, 0.03 * np.cos(np.pi / 12), rtol=1e-6)  # each chord's midpoint
    np.testing.assert_allclose(batch.half_extents[0], [0.04, 0.04, 0.01])
    batch.close()


def test_a_shapes_centre_of_mass_moves_by_its_shift():
    """The shift reaches the physics: the body's centre of mass sits where the scene puts it (the compiler marks
    a body built with its inertial frame at its origin, and MuJoCo would otherwise skip its ipos)."""
    import mujoco

    batch = HandBatch(HandEnvConfig(objects=["rod", "handled"]), num_envs=1, nthread=1)
    for kind, params in (("rod", [0.02, 0.06]), ("handled", [0.02, 0.02, 0.02, 0.01, 0.04])):
        scene = batch.sample_scene(np.random.default_rng(0), kind=kind)
        for shift in ([0.0, 0.0, 0.0], [0.015, -0.01, 0.005]):
            scene.shape = params + shift
            batch.reset(0, scene)
            model = batch.models[0]
            data = mujoco.MjData(model)
            batch.load_into(0, data)
            body = batch.hm.kind_body[batch.kind_by_name(kind)]
            local = data.xmat[body].reshape(3, 3).T @ (data.xipos[body] - data.xpos[body])
            solid = shape_geometry(kind, params + [0.0, 0.0, 0.0]).inertia_pos
            np.testing.assert_allclose(local, solid + np.array(shift), atol=1e-9)
    assert (
        abs(solid[0]) > 0.005
    )  # the handle's weight: the solid's own centre of mass is off its body's centre
    batch.close()


def test_the_same_seed_draws_the_same_shapes_and_another_seed_others():
    config = load_config(
        HandEnvConfig, overrides=[("objects", str(list(FAMILIES))), ("spawn.friction", "[0.5, 1.0]")]
    )
    batch = HandBatch(config, num_envs=1, nthread=1)

    def draws(seed):
        rng = np.random.default_rng(seed)
        return [batch.sample_scene(rng).to_dict() for _ in range(30)]

    first = draws(7)
    assert first == draws(7)
    assert first != draws(8)
    assert {s["kind"] for s in first} == set(FAMILIES)
    frictions = [s["friction"] for s in first]
    assert min(frictions) >= 0.5 and max(frictions) <= 1.0 and len(set(frictions)) == 30
    batch.close()


def test_the_primitives_draws_are_unchanged_by_the_new_keys():
    """A config that names no shape and no friction range draws the scenes it drew before (the spawn's rng
    stream), so every earlier seed, dataset and result replays as it was."""
    batch = HandBatch(HandEnvConfig(), num_envs=1, nthread=1)
    rng, again = np.random.default_rng(3), np.random.default_rng(3)
    scene = batch.sample_scene(rng, kind="cube")
    again.uniform(size=6)  # yaw, half side, gap, the offset's two, mass: nothing else
    assert rng.bit_generator.state == again.bit_generator.state
    assert scene.shape == [] and scene.friction == 0.8
    batch.close()


def test_the_grasp_offset_puts_the_palm_over_points_of_the_whole_footprint():
    """0 keeps the palm over a shape's origin (a handled shape's body) with the same draws as before; above 0
    the palm lies over the shape's footprint, spread over it by the fraction: a handle is met as well as the body."""
    from vrdemo.envs.geometry import quat_to_mat

    def palm_over(offset: float) -> tuple[list[dict], np.ndarray]:
        config = load_config(
            HandEnvConfig, overrides=[("objects", "[handled, rod]"), ("shapes.grasp_offset", str(offset))]
        )
        batch = HandBatch(config, num_envs=1, nthread=1)
        rng = np.random.default_rng(5)
        scenes = [batch.sample_scene(rng) for _ in range(60)]
        where = []  # the palm's point in the footprint: from its centre (m), and its half extents
        for scene in scenes:
            geometry = shape_geometry(scene.kind, scene.shape)
            signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)])
            corners = (geometry.center + signs * geometry.half_extents) @ quat_to_mat(
                np.asarray(scene.quat)
            ).T
            lo, hi = corners[:, :2].min(0), corners[:, :2].max(0)
            palm = batch.hm.palm_pos[:2] - np.asarray(scene.position[:2])
            where.append([palm - (lo + hi) / 2, (hi - lo) / 2])
        batch.close()
        return [s.to_dict() for s in scenes], np.array(where)

    before, _ = palm_over(0.0)
    assert before == [s.to_dict() for s in _draws_without_the_key(["handled", "rod"], 5, 60)]
    scenes, where = palm_over(0.8)
    off, half = np.abs(where[:, 0]), where[:, 1]
    assert (off <= 0.8 * half + HandEnvConfig().spawn.xy_range + 1e-9).all()  # the spawn's own offset on top
    assert (off > 0.5 * half + 0.012).any(axis=1).mean() >= 0.15  # near the ends too, not only the middle
    # the first draw is the same shape, met elsewhere (the point is drawn last, after everything else)
    assert scenes[0]["shape"] == before[0]["shape"] and scenes[0]["position"] != before[0]["position"]


def _draws_without_the_key(objects: list[str], seed: int, n: int) -> list[HandScene]:
    batch = HandBatch(HandEnvConfig(objects=objects), num_envs=1, nthread=1)
    rng = np.random.default_rng(seed)
    scenes = [batch.sample_scene(rng) for _ in range(n)]
    batch.close()
    return scenes


def test_a_scene_round_trips_with_its_shape_and_a_wrong_one_is_refused():
    batch = HandBatch(HandEnvConfig(objects=["cube", "handled"]), num_envs=1, nthread=1)
    scene = batch.sample_scene(np.random.default_rng(1), kind="handled")
    back = HandScene.from_dict(scene.to_dict())
    assert back == scene and len(back.shape) == 5 + COM_VALUES
    older = batch.sample_scene(np.random.default_rng(1), kind="cube").to_dict()
    assert "shape" not in older  # a primitive's scene is written as it was before shapes existed
    assert HandScene.from_dict(older).shape == []
    with pytest.raises(ConfigError, match="a handled needs 8 shape values"):
        batch.reset(0, dataclasses.replace(scene, shape=scene.shape[:-1]))
    with pytest.raises(ConfigError, match="sizes must be positive"):
        batch.reset(0, dataclasses.replace(scene, shape=[-0.01] + scene.shape[1:]))
    with pytest.raises(ConfigError, match="a cube takes no shape values"):
        batch.reset(0, HandScene.from_dict({**older, "shape": [0.01]}))
    batch.close()


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("shapes.box_half", "[0.05, 0.02]", "shapes.box_half: lower bound 0.05 above upper bound 0.02"),
        ("shapes.rod_radius", "[-0.01, 0.02]", "shapes.rod_radius: sizes must be positive"),
        (
            "shapes.ellipsoid_semi_axis",
            "[0.02, 0.09]",
            "an ellipsoid at the upper ends of shapes.ellipsoid_semi_axis is 0.180 m across, more than the hand closes around",
        ),
        (
            "shapes.handle_half_length",
            "[0.02, 0.2]",
            "a handled at the upper ends of shapes.handled_body_half, shapes.handle_radius, shapes.handle_half_length is .* long, beyond the hand.s reach",
        ),
        ("shapes.ring_tube", "[0.001, 0.002]", "shapes.ring_tube: 0.001 m is thinner than the hand can hold"),
        ("shapes.com_shift", "1.5", r"shapes.com_shift: must lie in \[0, 1\]"),
        ("shapes.grasp_offset", "-0.1", r"shapes.grasp_offset: must lie in \[0, 1\]"),
        ("spawn.friction", "[0.9, 0.5]", "spawn.friction: lower bound 0.9 above upper bound 0.5"),
        ("spawn.friction", "[0.0, 0.5]", "spawn.friction: must be positive"),
        ("objects", "[cube, blob]", "unknown object type 'blob'"),
    ],
)
def test_a_bad_range_is_refused_at_load_naming_the_key(key, value, message):
    with pytest.raises(ConfigError, match=message) as refusal:
        load_config(HandEnvConfig, overrides=[(key, value)])
    assert key.split(".")[0] in str(refusal.value) or "shapes" in str(refusal.value)


def test_a_training_config_carries_the_shapes_and_refuses_a_bad_one(tmp_path):
    from vrdemo.policies.config import load_train_config

    good = load_train_config("hand", "policies/hand-shapes.yaml")
    assert good.env_config().objects[3:] == list(FAMILIES) and good.hand_env.spawn.friction == (0.5, 1.0)
    bad = tmp_path / "bad.yaml"
    bad.write_text("stage: hand\nhand_env:\n  shapes: {box_half: [0.03, 0.01]}\n")
    with pytest.raises(ConfigError, match=r"bad.yaml.*hand_env.shapes.*box_half: lower bound 0.03"):
        load_train_config("hand", bad)


def _drops_over_the_grasp(objects: list[str], n: int, seed: int) -> dict[str, list[float]]:
    """How far each drawn object sinks (m) while the hand stays open for the whole grasp phase."""
    config = HandEnvConfig(objects=objects, friction=0.6)
    batch = HandBatch(config, num_envs=n, nthread=1)
    rng = np.random.default_rng(seed)
    for i in range(n):
        batch.reset(i, batch.sample_scene(rng))
    start = batch.object_pose()[0].copy()
    for _ in range(config.n_grasp - 1):
        batch.step(np.zeros((n, 8), int))
    drops: dict[str, list[float]] = {}
    for scene, drop in zip(batch.scenes, start[:, 2] - batch.object_pose()[0][:, 2]):
        drops.setdefault(scene.kind, []).append(float(drop))
    batch.close()
    return drops


@pytest.mark.parametrize("family", FAMILIES)
def test_drawn_shapes_stay_on_their_support_until_the_grasp_ends(family):
    """A ring lying flat used to drop over the narrow pedestal, and a rod, a capsule, an ellipsoid or a
    handled body to roll off it or sink through its compiled extent before the hand had closed: now a
    plate as wide as the object holds it (a standing one may topple onto it)."""
    drops = _drops_over_the_grasp([family], 18, seed=0)[family]
    lost = sum(d > 0.10 for d in drops)
    assert lost <= 2 and np.median(drops) < 0.01, (family, np.round(drops, 3))


def test_the_primitives_rest_on_the_pedestal_and_every_other_object_on_the_plate():
    from vrdemo.evaluation.protocol import novel_object_paths

    batch = HandBatch(HandEnvConfig(objects=["cube", "ring", *novel_object_paths()]), num_envs=1, nthread=1)
    pedestal, plate = batch.hm.support_geoms
    model = batch.models[0]
    for kind in batch.hm.kinds:
        batch.reset(0, batch.sample_scene(np.random.default_rng(0), kind=kind.name))
        on = (model.geom_contype[pedestal] > 0, model.geom_contype[plate] > 0)
        assert on == ((True, False) if kind.name == "cube" else (False, True)), kind.name
        if kind.name != "cube":  # the plate reaches past the object, and the hand passes through it
            assert model.geom_size[plate, 0] >= batch.half_extents[0].max()
            assert model.geom_conaffinity[plate] & 2 == 0
    batch.close()
    primitives_only = HandBatch(HandEnvConfig(), num_envs=1, nthread=1)
    assert len(primitives_only.hm.support_geoms) == 1  # no plate where no scene needs one
    primitives_only.close()
    drops = _drops_over_the_grasp(novel_object_paths(), 30, seed=1)
    assert max(max(d) for d in drops.values()) < 0.02, {k: np.round(v, 3) for k, v in drops.items()}


def test_the_centred_copy_of_an_object_keeps_its_body_and_moves_its_origin_to_the_centre_of_mass(tmp_path):
    """tools/grasp_at_centre_of_mass.py's copy, behind the hammer's reading in docs/envs.md."""
    import importlib.util

    import mujoco

    from vrdemo.evaluation.protocol import novel_object_paths
    from vrdemo.paths import PROJECT_ROOT

    spec = importlib.util.spec_from_file_location(
        "grasp_at_centre_of_mass", PROJECT_ROOT / "tools" / "grasp_at_centre_of_mass.py"
    )
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    hammer = next(Path(p) for p in novel_object_paths() if Path(p).stem == "hammer")
    copy, com = tool.centred_copy(hammer, tmp_path)
    before, after = mujoco.MjModel.from_xml_path(str(hammer)), mujoco.MjModel.from_xml_path(str(copy))
    b, a = before.body("object").id, after.body("object").id
    assert np.linalg.norm(com) > 0.05  # the head is 6.5 cm from the hammer's origin
    assert np.allclose(after.body_ipos[a], 0, atol=1e-6)  # the XML keeps positions to about a micrometre
    assert np.isclose(after.body_mass[a], before.body_mass[b])
    assert np.allclose(after.body_inertia[a], before.body_inertia[b])
    assert copy.read_text().count("vrdemo_awkward_axis") == 1  # the object's own facts travel with it
    assert hammer.read_text() != copy.read_text()


def test_the_yaw_reading_bins_by_the_awkward_parts_direction_and_the_curled_expert_curls():
    """tools/grasp_by_yaw.py, behind the hammer's reading in docs/results.md."""
    import importlib.util

    from vrdemo.envs.geometry import axis_angle_quat
    from vrdemo.envs.hand.expert import HandExpert
    from vrdemo.paths import PROJECT_ROOT

    spec = importlib.util.spec_from_file_location("grasp_by_yaw", PROJECT_ROOT / "tools" / "grasp_by_yaw.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    handle = np.array([-1.0, 0.0, 0.0])
    turned = {"quat": list(axis_angle_quat([0, 0, 1], np.radians(30.0)))}
    assert np.isclose(tool.part_yaw(turned, handle), 210.0)  # -x turned 30 deg about z points at 210 deg
    rows = tool.by_octant([10.0, 20.0, 100.0, 359.0], [True, False, True, True])
    assert [n for _, n, _ in rows] == [2, 0, 1, 0, 0, 0, 0, 1]
    assert rows[0][2] == 0.5 and rows[2][2] == 1.0 and np.isnan(rows[1][2])
    batch = HandBatch(HandEnvConfig(), num_envs=2, nthread=1)
    obs = batch.observe()
    straight, curled = HandExpert.for_batch(batch), tool.curled_expert(0.38).for_batch(batch)
    a, b = straight.desired(obs), curled.desired(obs)
    np.testing.assert_allclose(b[:, :5], a[:, :5])  # spread and proximal targets as the expert's
    np.testing.assert_allclose(b[:, 5:8], np.clip(a[:, 2:5] * 0.38, batch.lo[5:8], batch.hi[5:8]))
    assert (b[:, 5:8] > a[:, 5:8] + 0.3).all()  # before any touch the proximal targets are high: curled
    batch.close()

"""vrdemo augment: demonstrations re-anchored to new scenes, replayed, kept when they succeed."""

import json
import shutil

import numpy as np
import pytest
from typer.testing import CliRunner

from vrdemo.augment import AugmentConfig, augment
from vrdemo.augment.lift import lift_source, replay_lift_candidates, snap_scene, spread_steps, transform
from vrdemo.augment.pipeline import source_envs
from vrdemo.cli import app
from vrdemo.dataset.loading import DatasetError, open_dataset, stage_frames
from vrdemo.dataset.summary import summarize
from vrdemo.envs.hand.sim import HandBatch, HandScene
from vrdemo.envs.lift.config import LiftEnvConfig
from vrdemo.envs.lift.sim import LiftBatch, LiftScene
from vrdemo.ingest.pipeline import ingest
from vrdemo.ingest.replay import run_hand_commands
from vrdemo.paths import samples_dir
from vrdemo.store import lerobot_io
from vrdemo.store.lineage import describe_version
from vrdemo.store.versions import LOCK_FILE, versions

runner = CliRunner()
LIFT_LOGS = ["lift_top_00.jsonl", "lift_top_01.jsonl", "lift_side_00.jsonl", "lift_side_01.jsonl"]


@pytest.fixture(scope="module")
def sources(tmp_path_factory):
    """Four shipped lift samples (two per task) and three hand samples, ingested once."""
    root = tmp_path_factory.mktemp("sources")
    lift = ingest([samples_dir("lift") / name for name in LIFT_LOGS], out=root / "lift").version
    hand_logs = sorted(samples_dir("hand-scripted").glob("*.jsonl"))[:3]
    hand = ingest(hand_logs, out=root / "hand").version
    return {"lift": lift, "hand": hand}


def _copy(src, dst):
    shutil.copytree(src, dst)
    for p in dst.rglob("*"):
        p.chmod(p.stat().st_mode | 0o200)
    return dst


def _lift_source(ds, episode, config):
    f = ds.episode_frames(episode)
    n = len(f["index"])
    scene = LiftScene.from_dict(ds.vrdemo_episodes[episode]["scene"])
    return lift_source(
        episode, scene, stage_frames(ds, f).discrete, f["agent_control"].reshape(n), config, 0.08
    ), f


def test_identity_transform_reproduces_the_lift_demonstration(sources):
    ds = open_dataset(sources["lift"])
    config = LiftEnvConfig()
    batch = LiftBatch(config, num_envs=len(LIFT_LOGS))
    try:
        candidates, frames = [], []
        for e in range(len(LIFT_LOGS)):
            source, f = _lift_source(ds, e, config)
            candidate = transform(source, source.scene, config)
            assert np.all(candidate.move == 0) and candidate.added_decisions == 0
            np.testing.assert_array_equal(candidate.actions, source.actions)
            candidates.append(candidate)
            frames.append(f)
        episodes = replay_lift_candidates(batch, candidates)
    finally:
        batch.close()
    for ep, f in zip(episodes, frames):
        n = len(f["index"])
        read = stage_frames(ds, f)
        np.testing.assert_array_equal(ep.action, read.discrete)
        np.testing.assert_array_equal(ep.obs, read.observation)
        assert ep.success == bool(f["next.success"].reshape(n)[-1]) is True


def test_identity_scene_reproduces_the_hand_demonstration(sources):
    ds = open_dataset(sources["hand"])
    batch = HandBatch(num_envs=4)  # more slots than scenes: the idle one must not disturb the others
    try:
        scenes = [HandScene.from_dict(m["scene"]) for m in ds.vrdemo_episodes]
        theta = np.stack([stage_frames(ds, ds.episode_frames(e)).continuous for e in range(3)]).astype(float)
        episodes = run_hand_commands(batch, scenes, theta)
    finally:
        batch.close()
    for e, ep in enumerate(episodes):
        f = ds.episode_frames(e)
        np.testing.assert_array_equal(ep.action, stage_frames(ds, f).discrete)
        assert ep.success == bool(f["next.success"][-1])


def test_segment_moves_with_the_cylinder_on_the_action_lattice(sources):
    ds = open_dataset(sources["lift"])
    config = LiftEnvConfig()
    step = config.target_speed * config.dt_fixed
    source, _ = _lift_source(ds, 0, config)  # a top grasp
    old = source.scene
    new = LiftScene(
        "top",
        [old.position[0] + 0.0613, old.position[1] - 0.0402, old.position[2] + 0.004],
        old.quat,
        old.radius,
        old.half_length + 0.004,
        old.mass,
        old.friction,
    )
    snapped, move = snap_scene(source, new, step)
    np.testing.assert_allclose(move / step, np.round(move / step), atol=1e-9)  # whole steps
    # the hand meets the new top face where it met the old one: the cylinder took the rounding
    np.testing.assert_allclose(np.subtract(snapped.position[:2], old.position[:2]), move[:2], atol=1e-12)
    assert abs(2 * (snapped.half_length - old.half_length) - move[2]) < 1e-12
    assert (
        max(abs(snapped.position[0] - new.position[0]), abs(snapped.position[1] - new.position[1]))
        <= step / 2 + 1e-12
    )
    candidate = transform(source, new, config)
    path = np.cumsum(
        np.select([candidate.actions[:, :3] == 1, candidate.actions[:, :3] == 2], [1, -1], 0)[:-1], axis=0
    )
    seg = source.segment_start
    own = np.cumsum(
        np.select([source.actions[:, :3] == 1, source.actions[:, :3] == 2], [1, -1], 0)[:-1], axis=0
    )
    # the segment is the person's, shifted by the move
    shift = len(candidate.actions) - len(source.actions)
    np.testing.assert_array_equal(
        path[seg + shift - 1 :] - own[seg - 1 :], np.tile(np.round(move / step), (len(own) - seg + 1, 1))
    )


def test_spread_steps_uses_idle_and_opposite_decisions_then_appends():
    moves, left = spread_steps(np.array([1, 0, -1, 1, 0]), 2)
    assert moves.tolist() == [1, 1, -1, 1, 1] and left == 0
    moves, left = spread_steps(np.array([1, 0, -1]), 3)
    assert moves.tolist() == [1, 1, 0] and left == 1
    moves, left = spread_steps(np.array([0, 0, 1]), -1)
    assert moves.sum() == 0 and left == 0


@pytest.mark.slow
def test_augment_lift_writes_verified_episodes_with_lineage(sources, tmp_path):
    config = AugmentConfig(per_demo=3, seed=5, batch_size=16)
    report = augment(sources["lift"], config, out=tmp_path / "aug")
    assert not report.reused and report.version.parent == tmp_path / "aug"
    ds = open_dataset(report.version)
    meta = ds.vrdemo_episodes
    assert ds.num_episodes == len(LIFT_LOGS) + report.generated == len(meta)
    assert [m["augmented"] for m in meta[: len(LIFT_LOGS)]] == [False] * len(LIFT_LOGS)
    generated = meta[len(LIFT_LOGS) :]
    assert generated and all(m["replay_success"] and m["augmented"] for m in generated)
    assert {m["source_episode"] for m in generated} <= set(range(len(LIFT_LOGS)))
    for s in report.sources:  # the report's figures are the dataset's
        assert s.accepted == sum(m["source_episode"] == s.episode for m in generated) <= s.wanted
        assert 0 < s.rate <= 1 and s.successes + sum(s.reasons.values()) == s.attempts
    # every generated episode succeeds again when its actions are replayed in its scene
    config_env = LiftEnvConfig()
    batch = LiftBatch(config_env, num_envs=len(generated))
    try:
        from vrdemo.augment.lift import LiftCandidate

        candidates = []
        for i, m in enumerate(generated, start=len(LIFT_LOGS)):
            f = ds.episode_frames(i)
            n = len(f["index"])
            reach = stage_frames(ds, f).discrete[f["agent_control"].reshape(n).astype(bool)]
            reach = reach[: np.flatnonzero(reach[:, 5] == 1)[0] + 1]
            candidates.append(LiftCandidate(None, LiftScene.from_dict(m["scene"]), reach, np.zeros(3), 0))
        assert all(ep.success for ep in replay_lift_candidates(batch, candidates))
    finally:
        batch.close()
    for i in range(
        len(LIFT_LOGS), ds.num_episodes
    ):  # the button, as a person holds it: from the activation on
        f = ds.episode_frames(i)
        read = stage_frames(ds, f)
        activation = int(np.flatnonzero(read.discrete[:, 5] == 1)[0])
        pressed = read.continuous[:, 5] > 0.5
        assert not pressed[:activation].any() and pressed[activation:].all()
    manifest = ds.manifest
    assert manifest["operation"] == "augment" and manifest["parents"] == [str(sources["lift"])]
    assert manifest["generated"] == report.generated and len(manifest["acceptance"]) == len(LIFT_LOGS)
    assert source_envs(ds) == source_envs(
        open_dataset(sources["lift"])
    )  # an augmented version can seed another
    info = describe_version("dataset", report.version)
    assert info.parents == [str(sources["lift"])] and info.summary.startswith("augment")
    # the same source, parameters and seed find the version; another folder gets identical episodes
    assert augment(sources["lift"], config, out=tmp_path / "aug").reused
    again = open_dataset(augment(sources["lift"], config, out=tmp_path / "aug2").version)
    for key in ("action", "action.discrete", "observation.state", "observation.environment_state"):
        np.testing.assert_array_equal(again.frames[key], ds.frames[key])
    other = open_dataset(
        augment(
            sources["lift"], AugmentConfig(per_demo=3, seed=6, batch_size=16), out=tmp_path / "aug3"
        ).version
    )
    assert [m["scene"] for m in other.vrdemo_episodes[len(LIFT_LOGS) :]] != [m["scene"] for m in generated]


def test_augment_hand_keeps_grasps_that_hold(sources, tmp_path):
    report = augment(
        sources["hand"],
        AugmentConfig(per_demo=4, seed=1, batch_size=12, hand_kinds="all"),
        out=tmp_path / "aug",
    )
    ds = open_dataset(report.version)
    generated = ds.vrdemo_episodes[3:]
    assert report.generated == len(generated) > 0
    assert all(m["replay_success"] for m in generated)
    assert all(
        m["transform"]["kind"][0] == ds.vrdemo_episodes[m["source_episode"]]["object"] for m in generated
    )


def test_an_interrupted_augment_leaves_nothing(sources, tmp_path, monkeypatch):
    def broken(folder, *args, **kwargs):
        folder.mkdir(parents=True)
        (folder / "half.parquet").write_text("partial")
        raise KeyboardInterrupt

    monkeypatch.setattr("vrdemo.augment.pipeline.write_dataset", broken)
    with pytest.raises(KeyboardInterrupt):
        augment(sources["hand"], AugmentConfig(per_demo=1, batch_size=3), out=tmp_path / "aug")
    # nothing but the store's lock file, which stays (a lock file removed could be locked twice)
    assert versions(tmp_path / "aug") == [] and [p.name for p in (tmp_path / "aug").iterdir()] == [LOCK_FILE]


def test_bad_sources_are_refused_naming_the_problem(sources, tmp_path):
    foreign = _copy(sources["hand"], tmp_path / "foreign")
    (foreign / "meta" / lerobot_io.EPISODES_FILE).unlink()
    with pytest.raises(DatasetError, match="no vrdemo scene metadata"):
        augment(foreign, AugmentConfig(per_demo=1), out=tmp_path / "a")
    failed = _copy(sources["hand"], tmp_path / "failed")
    path = failed / "meta" / lerobot_io.EPISODES_FILE
    rows = [json.loads(line) for line in path.read_text().splitlines()]
    rows[1]["replay_success"] = False
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    with pytest.raises(DatasetError, match=r"episode\(s\) 1 did not replay successfully"):
        augment(failed, AugmentConfig(per_demo=1), out=tmp_path / "b")
    report = augment(failed, AugmentConfig(per_demo=1, skip_failed=True, batch_size=2), out=tmp_path / "c")
    assert [s.episode for s in report.sources] == [0, 2]
    broken = _copy(sources["lift"], tmp_path / "broken")
    path = broken / "meta" / lerobot_io.EPISODES_FILE
    rows = [json.loads(line) for line in path.read_text().splitlines()]
    rows[2]["scene"]["radius"] = -1
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    with pytest.raises(DatasetError, match="episode 2: its scene cannot be built"):
        augment(broken, AugmentConfig(per_demo=1), out=tmp_path / "d")
    for folder in ("a", "b", "d"):
        assert not (tmp_path / folder).exists() or versions(tmp_path / folder) == []


@pytest.mark.slow
def test_augment_command(sources, tmp_path):
    result = runner.invoke(app, ["augment", str(sources["hand"]), "--per-demo", "0"])
    assert result.exit_code == 2 and "per_demo must be at least 1" in result.output
    result = runner.invoke(app, ["augment", str(tmp_path / "missing")])
    assert result.exit_code == 2 and "no such folder" in result.output
    result = runner.invoke(app, ["augment", str(sources["hand"]), "--per-demo", "2", "--total", "4"])
    assert result.exit_code == 2 and "not both" in result.output
    result = runner.invoke(
        app, ["augment", str(sources["hand"]), "--total", "4", "--out", str(tmp_path / "aug")]
    )
    assert result.exit_code == 0, result.output
    assert "accepted/min" in result.output and open_dataset(tmp_path / "aug" / "v1").num_episodes == 3 + 4


@pytest.mark.slow
def test_bench_augment_reports_what_it_made():
    from vrdemo.bench.augment_bench import bench_augment

    r = bench_augment("hand", total=4)
    assert r["accepted"] == 4 and r["sources"] == 15 and r["attempts"] >= 4
    assert r["accepted_per_minute"] == pytest.approx(4 / r["seconds"] * 60)
    assert set(r["timings"]) == {"generate", "write"}


def test_augment_hand_draws_the_procedural_shapes_when_asked(sources, tmp_path):
    from vrdemo.config import ConfigError
    from vrdemo.envs.hand.sim import HandBatch, HandScene
    from vrdemo.envs.shapes import FAMILIES

    report = augment(
        sources["hand"],
        AugmentConfig(per_demo=3, seed=2, batch_size=12, hand_kinds="shapes"),
        out=tmp_path / "aug",
    )
    ds = open_dataset(report.version)
    generated = ds.vrdemo_episodes[3:]
    assert report.generated == len(generated) > 0 and all(m["replay_success"] for m in generated)
    assert {m["transform"]["kind"][1] for m in generated} <= set(FAMILIES)
    hand_env = source_envs(ds)["hand_env"]  # the new version's env has the families, so its scenes rebuild
    assert set(FAMILIES) <= set(hand_env.objects)
    batch = HandBatch(hand_env, num_envs=1, nthread=1)
    for m in generated:
        scene = HandScene.from_dict(m["scene"])
        assert len(scene.shape) > 0
        batch.reset(0, scene)
    batch.close()
    with pytest.raises(ConfigError, match="hand_kinds must be one of same, all, shapes, all\\+shapes"):
        AugmentConfig(hand_kinds="every").validate()


def test_augment_hand_draws_only_the_chosen_families(sources, tmp_path):
    from vrdemo.augment.pipeline import fingerprint
    from vrdemo.config import ConfigError

    config = AugmentConfig(
        per_demo=2, seed=2, batch_size=12, hand_kinds="shapes", hand_families=["ring", "rod"]
    )
    report = augment(sources["hand"], config, out=tmp_path / "aug")
    ds = open_dataset(report.version)
    drawn = {m["transform"]["kind"][1] for m in ds.vrdemo_episodes[3:]}
    assert report.generated > 0 and drawn <= {"ring", "rod"}
    assert {"ring", "rod"} <= set(source_envs(ds)["hand_env"].objects)
    assert "box" not in source_envs(ds)["hand_env"].objects
    lineage = summarize(ds)["lineage"]  # vrdemo inspect: read from the typed manifest
    assert lineage["operation"] == "augment" and lineage["parents"] == [str(sources["hand"])]
    assert "operation" not in summarize(open_dataset(sources["hand"]))["lineage"]  # ingested from logs
    # Every family (the default) keeps the fingerprint augmentations had before the key existed.
    every = AugmentConfig(hand_kinds="shapes")
    assert "hand_families" not in every.fingerprinted() and "hand_families" in config.fingerprinted()
    source = open_dataset(sources["hand"])
    assert fingerprint(source, every) != fingerprint(
        source, AugmentConfig(hand_kinds="shapes", hand_families=["ring"])
    )
    with pytest.raises(ConfigError, match="hand_families: pyramid; use some of box, rod"):
        AugmentConfig(hand_families=["ring", "pyramid"]).validate()
    with pytest.raises(ConfigError, match="hand_families: none given"):
        AugmentConfig(hand_families=[]).validate()

"""Retargeting on real human hands: what real captures must read as.

The targets read the corpus of real hands (not committed; tests/corpus.py finds it,
docs/real-hands-sources.md says what it is): those tests are marked `corpus` and run
by `make test-corpus`. Which method reads a log, and the dataset naming it, run by
default on a shipped sample and a log of the anatomical hand model (tests/model_hands.py).
"""

import json
from pathlib import Path

import numpy as np
import pytest

from model_hands import MODEL_DEVICE, model_grasp_log, scene_of
from vrdemo.config import ConfigError
from vrdemo.envs.hand.config import HandEnvConfig
from vrdemo.envs.hand.sim import HandBatch
from vrdemo.ingest.demonstration import hand_theta
from vrdemo.ingest.pipeline import IngestConfig, demonstrations, read_logs
from vrdemo.ingest.replay import replay_hand
from vrdemo.ingest.retarget import ROBOT_JOINTS, ROBOT_RANGES, RetargetConfig
from vrdemo.readers import read_log

RANGE = np.array([ROBOT_RANGES[j][1] - ROBOT_RANGES[j][0] for j in ROBOT_JOINTS])
PROX = [ROBOT_JOINTS.index(j) for j in ("f1_prox", "f2_prox", "f3_prox")]
F1, F3 = ROBOT_JOINTS.index("f1_prox"), ROBOT_JOINTS.index("f3_prox")


@pytest.fixture(scope="module")
def pose_sets(real_hands) -> list[Path]:
    return sorted(real_hands.glob("*_poses.jsonl"))


@pytest.fixture(scope="module")
def grasps(real_hands) -> list[Path]:
    return sorted(real_hands.glob("leap_*.jsonl"))


def share(
    pose_sets: list[Path], method: str, names: tuple[str, ...], retarget: dict | None = None
) -> dict[str, np.ndarray]:
    """{log: share of each robot joint's range} of every pose set's poses named one of `names`."""
    out = {}
    for path in pose_sets:
        log = read_log(path)
        theta, _ = hand_theta(log, RetargetConfig(method=method, **(retarget or {})))
        for i, name in enumerate(log.header.extra["poses"]):
            if name in names:
                out[f"{path.stem}:{name}"] = theta[i] / RANGE
    assert out, f"no pose named {names} in the corpus"
    return out


@pytest.mark.corpus
def test_the_corpus_is_real_varied_and_small(real_hands, pose_sets, grasps):
    assert len(pose_sets) == 4 and len(grasps) == 6
    operators = {read_log(p).header.operator for p in pose_sets + grasps}
    assert {"stewdio", "adarosecannon"} <= operators and len(operators) >= 4
    assert sum(p.stat().st_size for p in real_hands.iterdir()) < 2_000_000
    for path in pose_sets + grasps:
        assert read_log(path).header.extra["source"]["licence"] in ("MIT", "Apache-2.0")


@pytest.mark.corpus
def test_fist_closes_every_proximal_joint(pose_sets):
    for pose, value in share(pose_sets, "anatomical", ("fist", "asl s")).items():
        assert (value[PROX] >= 0.70).all(), (pose, value[PROX])


@pytest.mark.corpus
def test_flat_hand_stays_open(pose_sets):
    for pose, value in share(pose_sets, "anatomical", ("flat",)).items():
        assert (value[PROX] <= 0.15).all(), (pose, value[PROX])


@pytest.mark.corpus
def test_pinch_closes_f1_and_f3(pose_sets, grasps):
    for pose, value in share(pose_sets, "anatomical", ("pinch",)).items():
        assert value[F1] >= 0.3 and value[F3] >= 0.3, (pose, value)
    closed = {}
    for path in grasps:
        log = read_log(path)
        if log.header.extra["grasp"] != "pinch":
            continue
        theta, _ = hand_theta(log, RetargetConfig(method="anatomical"))
        closest = theta[np.argmax(theta[:, F1] + theta[:, F3])] / RANGE
        closed[path.name] = closest[F1] >= 0.3 and closest[F3] >= 0.3
    # leap_brian_pinch2 is 0.24 s of a quick pinch whose thumb Leap never shows opposed
    assert sum(closed.values()) >= 3 and len(closed) == 4, closed


@pytest.mark.corpus
def test_a_hook_grip_closes_the_finger(pose_sets):
    for pose, value in share(pose_sets, "anatomical", ("crook only index",)).items():
        assert value[F1] >= 0.6, (pose, value)


@pytest.mark.corpus
def test_relaxed_hands_of_different_people_spread_alike(pose_sets):
    spreads = {
        pose: value[0] * RANGE[0] for pose, value in share(pose_sets, "anatomical", ("rest", "relax")).items()
    }
    assert len(spreads) == 4
    assert max(spreads.values()) - min(spreads.values()) <= 0.3, spreads


NO_BANDS = {"relaxed_closure": 0.0, "relaxed_opposition": 0.0}


@pytest.mark.corpus
def test_a_relaxed_hand_closes_no_finger_by_default(pose_sets):
    # A relaxed hand's curl read as 63% closure of F2 in the approach; target <= 20% on every finger.
    # The defaults' relaxed bands (docs/ingest.md, measured on this corpus) leave that curl out.
    relaxed = ("rest", "relax")
    plain = share(pose_sets, "anatomical", relaxed, NO_BANDS)
    banded = share(pose_sets, "anatomical", relaxed)
    assert len(banded) == 4
    assert max(v[PROX].max() for v in plain.values()) > 0.25  # what the bands are for
    for pose, value in banded.items():
        assert (value[PROX] <= 0.20).all(), (pose, value[PROX])
    for pose, value in share(pose_sets, "anatomical", ("fist", "asl s")).items():
        assert (value[PROX] >= 0.70).all(), (pose, value[PROX])


@pytest.mark.corpus
def test_whole_hand_grabs_hold_spheres_in_other_draws(grasps):
    # A failure kind seen in real captures, a whole-hand grab of a sphere: the corpus's two Leap grabs, seeds 1-5
    grabs = [g for g in grasps if "grab" in g.stem]
    held = [s for seed in range(1, 6) for s in replay_successes(grabs, "anatomical", seed, kind="sphere")]
    assert len(held) == 10 and np.mean(held) >= 0.8, held


@pytest.mark.corpus
def test_the_mapping_1_reading_misses_what_mapping_2_gets(pose_sets):
    # the findings, kept as a comparison: mapping 1 leaves the hook open and fans relaxed hands apart
    hook = share(pose_sets, "joint_angles", ("crook only index",))
    assert all(v[F1] < 0.3 for v in hook.values())
    relaxed = [v[0] * RANGE[0] for v in share(pose_sets, "joint_angles", ("rest", "relax")).values()]
    assert max(relaxed) - min(relaxed) > 0.3


def replay_successes(
    grasps: list[Path], method: str, scene_seed: int | None = None, kind: str | None = None
) -> list[bool]:
    """Each real grasp replayed in its header's scene, or in the env's draw `scene_seed` of the same object kind
    (of `kind`, if given)."""
    logs = read_logs(grasps)
    if scene_seed is not None:
        batch = HandBatch(HandEnvConfig(), num_envs=1)
        try:
            for log in logs:
                log.header.scene = batch.sample_scene(
                    np.random.default_rng(scene_seed), seed=0, kind=kind or log.header.scene["kind"]
                ).to_dict()
        finally:
            batch.close()
    config = IngestConfig(retarget=RetargetConfig(method=method))
    return [ep.success for ep in replay_hand(demonstrations(logs, "hand", config), config.hand_env)]


@pytest.mark.corpus
def test_real_grasps_replayed_hold_their_object(grasps):
    anatomical, mapping_1 = replay_successes(grasps, "anatomical"), replay_successes(grasps, "joint_angles")
    assert np.mean(anatomical) >= 0.75, anatomical  # measured: 5 of 6 (docs/ingest.md)
    assert sum(anatomical) > sum(mapping_1)


@pytest.mark.corpus
def test_real_grasps_hold_in_other_scenes_too(grasps):
    # three more draws of each grasp's object: measured 12 of 18 (mapping 1: 3 of 18)
    anatomical = [s for seed in (1, 2, 3) for s in replay_successes(grasps, "anatomical", seed)]
    mapping_1 = [s for seed in (1, 2, 3) for s in replay_successes(grasps, "joint_angles", seed)]
    assert np.mean(anatomical) >= 0.6 and sum(anatomical) >= 2 * sum(mapping_1), (anatomical, mapping_1)


def model_log_beside(sample: Path, folder: Path) -> Path:
    """A log of the anatomical hand model (not vrdemo synth's, no retarget_method: read as any other tracker's) in the sample's scene."""
    return model_grasp_log(folder / "model_hand_grasp.jsonl", scene_of(sample))


@pytest.mark.corpus
def test_real_hands_are_read_with_the_anatomical_method(grasps):
    assert {RetargetConfig().method_for(read_log(p).header) for p in grasps} == {"anatomical"}


def test_which_method_reads_a_log(tmp_path):
    from vrdemo.paths import samples_dir
    from vrdemo.readers import LogError

    sample_path = next(samples_dir("hand-scripted").glob("*.jsonl"))
    sample = read_log(sample_path)
    config = RetargetConfig()
    assert (
        config.method_for(sample.header) == "joint_angles"
    )  # the scripted operator's samples: mapping 1, which wrote them
    other_path = model_log_beside(sample_path, tmp_path / "model")
    other = read_log(other_path)
    assert other.header.device == MODEL_DEVICE
    assert config.method_for(other.header) == "anatomical"  # any other device's hands
    assert RetargetConfig(method="joint_rotations").method_for(sample.header) == "joint_rotations"
    lines = other_path.read_text().splitlines()
    header = json.loads(lines[0])
    for value, expect in (("joint_rotations", "joint_rotations"), ("nonsense", None)):
        path = tmp_path / f"{value}.jsonl"
        path.write_text("\n".join([json.dumps(dict(header, retarget_method=value))] + lines[1:]) + "\n")
        log = read_log(path)
        if expect:
            assert hand_theta(log, config)[1] == expect
        else:
            with pytest.raises(ConfigError, match="retarget_method must be one of"):
                config.method_for(log.header)
    ovr = next(
        p for p in samples_dir("hand-scripted").glob("*.jsonl") if read_log(p).header.skeleton == "ovr24"
    )
    with pytest.raises(LogError, match="joint_rotations method reads OpenXR joint axes"):
        hand_theta(read_log(ovr), RetargetConfig(method="joint_rotations"))


def test_the_dataset_names_the_method_of_each_episode(tmp_path, temporary_store):
    from vrdemo.ingest.pipeline import ingest
    from vrdemo.paths import samples_dir
    from vrdemo.store.lerobot_io import read_episode_meta
    from vrdemo.store.versions import read_manifest

    sample = next(samples_dir("hand-scripted").glob("*.jsonl"))
    (tmp_path / "logs").mkdir()
    (tmp_path / "logs" / sample.name).write_bytes(sample.read_bytes())
    other = model_log_beside(sample, tmp_path / "logs")
    report = ingest([tmp_path / "logs"], out=tmp_path / "ds")
    by_file = {m["source_file"]: m["retarget_method"] for m in read_episode_meta(report.version)}
    assert by_file == {sample.name: "joint_angles", other.name: "anatomical"}
    manifest = read_manifest(report.version)
    assert manifest["retarget_methods"] == {"anatomical": 1, "joint_angles": 1}
    assert manifest["parameters"]["retarget"]["method"] == "auto"

"""The human-like scripted operator (vrdemo/synth/human.py, `vrdemo synth --operator human`)."""

import numpy as np
import pytest
from typer.testing import CliRunner

from vrdemo.cli import app
from vrdemo.ingest.pipeline import IngestConfig, demonstrations, read_logs
from vrdemo.ingest.replay import replay_hand
from vrdemo.ingest.retarget import ROBOT_JOINTS, ROBOT_RANGES, HandRetargeter, anatomical_features
from vrdemo.readers import read_log
from vrdemo.synth.human import GraspPlan, HandAnatomy, hand_joints

HIGH = np.array([ROBOT_RANGES[j][1] for j in ROBOT_JOINTS])
PROX = [ROBOT_JOINTS.index(j) for j in ("f1_prox", "f2_prox", "f3_prox")]


def test_the_anatomical_hand_meets_the_real_hands_targets():
    retargeter = HandRetargeter(method="anatomical")
    for seed in range(6):
        hand = HandAnatomy.draw(np.random.default_rng(seed))
        joints = hand_joints(
            hand, grip=np.array([0.0, 1.0]), fan=np.zeros(2), opposition=np.array([hand.thumb_open, 1.0])
        )
        share = retargeter.theta(anatomical_features(joints, "right")) / HIGH
        assert (share[0, PROX] <= 0.15).all() and (share[1, PROX] >= 0.7).all(), (seed, share)
        # DIP follows PIP at the hand's own ratio
        d = {k: v[1] for k, v in joints.items()}
        bones = [
            d[f"index_{a}"] - d[f"index_{b}"]
            for a, b in (("intermediate", "proximal"), ("distal", "intermediate"), ("tip", "distal"))
        ]
        angle = [
            np.arccos(np.dot(u, v) / np.linalg.norm(u) / np.linalg.norm(v)) for u, v in zip(bones, bones[1:])
        ]
        assert abs(angle[1] / angle[0] - hand.dip_ratio) < 1e-6


def test_the_plan_has_human_timing():
    t = np.arange(0, 1.9, 1 / 72)
    plans = [GraspPlan.draw(np.random.default_rng(seed), np.pi / 3) for seed in range(40)]
    for plan in plans:
        grip = plan.grip(t)
        assert np.all(grip[t < plan.close_start] == 0)  # nothing before the reaction and the preshape
        assert grip.max() >= plan.hold - 1e-9
        if plan.regrasp is None:
            assert abs(grip[-1] - plan.hold) < 0.02  # settled on the hold
        assert grip.max() <= plan.hold + plan.overshoot + 1e-9
    hesitant = next(p for p in plans if p.hesitation is not None and p.regrasp is None)
    at, pause = hesitant.hesitation
    stop = hesitant.close_start + at * hesitant.close_time
    inside = (t > stop + 0.01) & (t < stop + pause - 0.01)
    assert np.ptp(hesitant.grip(t)[inside]) < 1e-9  # the hand holds still while it hesitates
    regrasp = next(p for p in plans if p.regrasp is not None)
    g = regrasp.grip(t)
    first = np.argmax(g >= regrasp.hold - 1e-6)
    assert g[first:].min() < regrasp.hold - 0.2  # it opens again before the second closing
    assert len({round(p.reaction, 2) for p in plans}) > 10 and all(0.12 <= p.reaction <= 0.45 for p in plans)


def test_a_relaxed_hand_curls_and_the_default_bands_leave_it_open():
    """The operator's relaxed hand has its fingers curled, the middle more than the index (as the corpus's
    relaxed hands): read without the relaxed bands it closes F2 by more than a fifth for some people;
    with the defaults every finger stays at or below 20%, and the fist still closes them all."""
    from vrdemo.ingest.retarget import RetargetConfig

    no_bands = HandRetargeter(
        RetargetConfig(relaxed_closure=0.0, relaxed_opposition=0.0), method="anatomical"
    )
    default = HandRetargeter(method="anatomical")
    plain, banded = [], []
    for seed in range(12):
        hand = HandAnatomy.draw(np.random.default_rng([0, 1000 + seed]))
        joints = hand_joints(
            hand,
            grip=np.array([0.0, 1.0]),
            fan=np.zeros(2),
            opposition=np.array([hand.thumb_open, 1.0]),
            relaxed=np.ones(2),
        )
        features = anatomical_features(joints, "right")
        plain.append(no_bands.theta(features)[0, PROX] / HIGH[PROX])
        fist_and_relaxed = default.theta(features) / HIGH
        banded.append(fist_and_relaxed[0, PROX])
        assert (fist_and_relaxed[1, PROX] >= 0.7).all(), (seed, fist_and_relaxed[1])
        assert features[0, 2] > features[0, 1]  # middle_closure above index_closure: the middle curls more
    assert max(p[1] for p in plain) > 0.2 and (np.array(banded) <= 0.2).all(), (plain, banded)


def test_a_sphere_is_grabbed_with_the_whole_hand_in_some_plans():
    t = np.arange(0, 1.9, 1 / 72)
    spheres = [GraspPlan.draw(np.random.default_rng(seed), np.pi / 3, "sphere") for seed in range(40)]
    cubes = [GraspPlan.draw(np.random.default_rng(seed), np.pi / 3, "cube") for seed in range(40)]
    assert 8 <= sum(p.whole_hand for p in spheres) <= 32 and not any(p.whole_hand for p in cubes)
    grab = next(p for p in spheres if p.whole_hand)
    hand = HandAnatomy()
    features = anatomical_features(grab.joints(hand, t), "right")[-1]
    # the whole hand: the index closes less than the middle finger, the fan stays open around the ball
    assert features[1] < features[2] - 0.1 and 0.75 <= grab.index_reach <= 0.9 and grab.fan >= 0.55
    for plan in spheres + cubes:  # the preshape opens the relaxed curl by the plan's share, never more
        held = plan.relaxed_at(t)
        assert held[0] == 1.0 and abs(held[-1] - (1 - plan.opening)) < 1e-9 and 0.2 <= plan.opening <= 1.0


@pytest.mark.slow
def test_synth_human_writes_logs_ingest_replays(tmp_path):
    result = CliRunner().invoke(
        app,
        ["synth", "--stage", "hand", "--operator", "human", "--hand-per-object", "1", "--out", str(tmp_path)],
    )
    assert result.exit_code == 0, result.output
    paths = sorted((tmp_path / "hand").glob("*.jsonl"))
    assert len(paths) == 3 and "held their object" in result.output
    logs = read_logs(paths)
    assert all(
        log.header.extra["retarget_method"] == "anatomical" and log.header.operator.startswith("human")
        for log in logs
    )
    config = IngestConfig()
    demos = demonstrations(logs, "hand", config)
    assert {d.method for d in demos} == {"anatomical"}
    assert all(ep.success for ep in replay_hand(demos, config.hand_env))
    assert not list((tmp_path / "hand").glob(".*"))  # nothing left aside
    again = CliRunner().invoke(
        app,
        [
            "synth",
            "--stage",
            "hand",
            "--operator",
            "human",
            "--hand-per-object",
            "1",
            "--out",
            str(tmp_path / "b"),
        ],
    )
    assert again.exit_code == 0
    assert [p.read_bytes() for p in paths] == [
        p.read_bytes() for p in sorted((tmp_path / "b" / "hand").glob("*.jsonl"))
    ]
    assert read_log(paths[0]).header.extra["grasp_plan"]["reaction"] > 0

"""`vrdemo quality` on hand-made episodes whose idle, flicker and tracking loss are known."""

import json
import shlex

import numpy as np
import pytest
from typer.testing import CliRunner

from handmade import HAND_FRAMES, hand_dataset, steady_hand_actions
from vrdemo.cli import app
from vrdemo.dataset.loading import open_dataset
from vrdemo.dataset.quality import QualityConfig, assess, idle_runs, reversals
from vrdemo.envs.lift.config import ZoneConfig
from vrdemo.envs.lift.geometry import zone_distance

runner = CliRunner()


@pytest.fixture(scope="module")
def known(tmp_path_factory):
    """Six hand episodes: 0 idles 10 decisions at the start and 5 at the end, 1 flickers on one branch
    (19 reversals), 2 lost tracking for 20 decisions, 3 failed its replay though the operator saw it succeed."""
    actions = [steady_hand_actions(seed=i) for i in range(6)]
    actions[0][:10] = 0
    actions[0][-5:] = 0
    actions[1][:, 2] = 0
    actions[1][20:40, 2] = [1, 2] * 10
    metas = [{} for _ in range(6)]
    metas[2] = {"held_decisions": 20, "untracked_frames": 31}
    metas[3] = {"live_outcome": {"success": True, "decisions": 80}}
    successes = [True, True, True, False, True, True]
    return hand_dataset(tmp_path_factory.mktemp("quality") / "hand", actions, metas, successes)


def test_scores_match_the_constructed_episodes(known):
    result = assess(open_dataset(known))
    rows = {r["episode"]: r for r in result["ranking"]}
    dt = 1 / 50
    assert (rows[0]["idle_lead"], rows[0]["idle_tail"]) == (10, 5)
    assert rows[0]["idle_share"] == pytest.approx(15 / HAND_FRAMES) and rows[0][
        "idle_lead_s"
    ] == pytest.approx(10 * dt)
    assert rows[4]["idle_share"] == 0 and rows[4]["flicker_per_s"] == 0
    assert rows[1]["flicker_by_branch"]["f1_prox"] == pytest.approx(19 / (HAND_FRAMES * dt))
    assert (
        rows[1]["flicker_per_s"] == pytest.approx(19 / 1.6) and rows[1]["flicker_by_branch"]["f1_spread"] == 0
    )
    assert rows[2]["held_decisions"] == 20 and rows[2]["tracking_loss"] == pytest.approx(0.25)
    assert rows[3]["replay_success"] is False and rows[3]["live_success"] is True


def test_outliers_carry_their_reasons_and_rank_first(known):
    result = assess(open_dataset(known))
    rows = {r["episode"]: r for r in result["ranking"]}
    assert sorted(result["outliers"]) == [0, 1, 2, 3]
    assert not rows[4]["outlier"] and not rows[5]["outlier"]
    assert "replay failed" in rows[3]["reasons"] and any("live" in r for r in rows[3]["reasons"])
    assert {r["episode"] for r in result["ranking"][:4]} == {0, 1, 2, 3}
    assert rows[3]["rank"] < rows[1]["rank"]  # two reasons before one
    assert any(r.startswith("idle share") for r in rows[0]["reasons"]) and any(
        r.startswith("idle lead-in") for r in rows[0]["reasons"]
    )
    assert any(r.startswith("flicker") for r in rows[1]["reasons"])
    assert any(r.startswith("tracking loss: 20 held") for r in rows[2]["reasons"])
    strict = assess(open_dataset(known), QualityConfig(max_tracking_loss=0.3, outlier_z=100))
    assert sorted(strict["outliers"]) == [3]  # only the absolute reasons remain


def test_the_printed_filter_drops_the_outliers(known, temporary_store):
    result = runner.invoke(app, ["quality", str(known), "--json"])
    assert result.exit_code == 0, result.stdout
    data = json.loads(result.stdout)
    command = shlex.split(data["filter_command"])
    assert command[:3] == ["vrdemo", "edit", "filter"]
    made = runner.invoke(app, command[1:])
    assert made.exit_code == 0, made.stdout
    kept = open_dataset(temporary_store / "datasets" / "hand" / "v1")
    assert [m["source_file"] for m in kept.vrdemo_episodes] == ["ep4.jsonl", "ep5.jsonl"]
    table = runner.invoke(app, ["quality", str(known)])
    text = " ".join(table.stdout.split())  # the table wraps to the terminal's width
    assert (
        table.exit_code == 0
        and "episode 3: replay failed; the operator saw it succeed live" in text
        and data["filter_command"] in text
    )


def test_quality_of_a_dataset_from_elsewhere(tmp_path):
    """Continuous actions, no vrdemo metadata: idle, flicker, duration and path length apply; tracking does not."""
    from vrdemo.store.lerobot_io import lerobot_dataset_class, quiet_lerobot

    LeRobotDataset = lerobot_dataset_class()
    features = {
        "observation.state": {"dtype": "float32", "shape": (2,), "names": None},
        "action": {"dtype": "float32", "shape": (2,), "names": ["vx", "vy"]},
    }
    with quiet_lerobot():
        ds = LeRobotDataset.create(
            "someone/pusher", fps=10, features=features, root=tmp_path / "other", use_videos=False
        )
        for e in range(5):
            path = np.cumsum(np.ones((30, 2)) * 0.1, axis=0)  # moves steadily: no reversal
            if e == 2:
                path[:12] = 0  # stands still for 12 decisions first
            for a in path:
                ds.add_frame(
                    {
                        "observation.state": np.zeros(2, np.float32),
                        "action": a.astype(np.float32),
                        "task": "push",
                    }
                )
            ds.save_episode()
        ds.finalize()
    result = assess(open_dataset(tmp_path / "other"))
    rows = {r["episode"]: r for r in result["ranking"]}
    assert (
        rows[2]["idle_lead"] == 12 and rows[0]["idle_lead"] == 1
    )  # the first decision has no change to show
    assert rows[0]["flicker_per_s"] == 0 and rows[0]["path_length"] == pytest.approx(
        29 * 0.1 * np.sqrt(2), rel=1e-5
    )
    assert "tracking_loss" not in rows[0] and rows[0]["replay_success"] is None
    assert result["outliers"] == [2]


def test_small_pieces():
    assert idle_runs(np.array([True, True, False, True, False, True])) == (2, 1)
    assert idle_runs(np.array([True, True])) == (2, 2)
    assert reversals(np.array([1, 0, 2, 2, 0, 0, 1, 1])) == 2  # keeps between do not break a reversal
    zones = ZoneConfig()
    up = np.array([0.0, 0.0, 1.0])
    assert zone_distance(np.array([0, 0, 0.07]), np.zeros(3), up, 0.03, 0.06, "top", zones) == 0
    assert zone_distance(
        np.array([0.05, 0, 0.07]), np.zeros(3), up, 0.03, 0.06, "top", zones
    ) == pytest.approx(0.035)
    assert zone_distance(np.array([0.05, 0, 0.0]), np.zeros(3), up, 0.03, 0.06, "side", zones) == 0
    assert zone_distance(
        np.array([0.1, 0, 0.0]), np.zeros(3), -up, 0.03, 0.06, "side", zones
    ) == pytest.approx(0.035)


def test_quality_names_an_unknown_dataset(tmp_path):
    result = runner.invoke(app, ["quality", str(tmp_path / "nope")])
    assert result.exit_code == 2 and "no such folder" in result.stdout


def test_the_lift_tail_is_the_hesitation_before_the_activation():
    idle = np.array([True, True, False, False, True, True, True, False])  # the last decision activates
    assert idle_runs(idle, activated=True) == (2, 3)
    assert idle_runs(np.array([True, True, False]), activated=True) == (2, 0)

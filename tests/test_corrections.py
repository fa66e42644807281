"""Corrections while a policy drives (HG-DAgger): vrdemo record --policy, its logs, ingest, training."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from test_training import small
from vrdemo.cli import app
from vrdemo.config import ConfigError
from vrdemo.dataset.hand import hand_episode_plots
from vrdemo.dataset.loading import open_dataset
from vrdemo.dataset.quality import assess
from vrdemo.dataset.serve import VizServer
from vrdemo.envs.hand.config import HandEnvConfig
from vrdemo.envs.hand.sim import HandBatch
from vrdemo.ingest.pipeline import IngestConfig, ingest
from vrdemo.paths import samples_dir
from vrdemo.policies.checkpoint import load_policy, save_policy
from vrdemo.policies.demos import aggregate, load_demos
from vrdemo.policies.run import train_stage
from vrdemo.policies.trainer import Trainer
from vrdemo.readers import LogError, read_log
from vrdemo.record.config import RecordConfig
from vrdemo.record.corrector import corrector_config, corrector_ingest_config, run_corrector
from vrdemo.record.feed import log_frames
from vrdemo.record.live import LiveEpisode, new_batch
from vrdemo.record.policy_control import LivePolicy, PolicyDriver, Takeover
from vrdemo.record.session import RecordSession

runner = CliRunner()
HAND_LOG = samples_dir("hand-scripted") / "hand_sphere_00.jsonl"


@pytest.fixture(scope="module")
def hand_policy(tmp_path_factory, hand_demos) -> Path:
    """A hand policy: a few BC steps on the scripted samples (it needs to act, not to grasp well)."""
    root = tmp_path_factory.mktemp("policy")
    trainer = Trainer(small(pretrain={"epochs": 3}), hand_demos)
    trainer.pretrain()
    save_policy(root / "hand.pt", trainer.net, "hand", 38, {"dataset": None})
    trainer.close()
    return root / "hand.pt"


def _driven_episode(policy: Path, takeover_from: float, takeover_until: float, seed: int = 3):
    """The sample's frames as a headset sends them, with the takeover flag held over [from, until) s."""
    header, frames = log_frames(HAND_LOG)
    config = IngestConfig()
    fields = {
        k: v
        for k, v in header.items()
        if k not in ("format", "version", "scene", "stage", "skeleton", "coordinates")
    }
    fields.update(coordinates="openxr", skeleton="webxr25")
    driver = PolicyDriver(LivePolicy(policy, "hand", 38), Takeover(None, 0.7), {"closure": None}, seed=seed)
    episode = LiveEpisode("hand", new_batch("hand", config), header["scene"], fields, config, driver=driver)
    sent, k, t0 = [], 0, frames[0]["t"]
    while episode.outcome is None:
        frame = dict(frames[min(k, len(frames) - 1)])
        if k >= len(frames):
            frame["t"] = frames[-1]["t"] + (k - len(frames) + 1) / 72
        if takeover_from <= frame["t"] - t0 < takeover_until:
            frame["takeover"] = True
        episode.add_frame(frame)
        sent.append(frame)
        k += 1
    return episode, driver, sent


def test_interventions_round_trip_through_the_log_ingest_and_the_dataset(hand_policy, tmp_path):
    episode, driver, sent = _driven_episode(hand_policy, 0.5, 1.0)
    flags = np.array(driver.intervention)
    assert 0 < flags.sum() < len(flags)  # the policy drove, and the operator held part of it
    path = episode.write(tmp_path / "raw")
    header = json.loads(path.read_text().split("\n", 1)[0])
    assert header["policy_control"]["intervention"] == flags.tolist()
    assert header["policy_control"]["policy"]["sha256"] == driver.policy.sha256
    report = ingest([path.parent], out=tmp_path / "ds")
    assert report.warnings == []  # the replay ends as the live episode did
    ds = open_dataset(report.version)
    assert np.array_equal(ds.frames["action.discrete"], np.stack(episode.actions))
    assert np.array_equal(ds.frames["intervention"].reshape(-1), flags)
    proposed = np.stack(driver.proposed)
    assert np.array_equal(ds.frames["action.policy"], proposed)
    # the policy never acts while the operator holds control: there the operator's command is stepped
    policy_steps = ~flags
    assert np.array_equal(ds.frames["action.discrete"][policy_steps], proposed[policy_steps])
    assert not np.array_equal(ds.frames["action.discrete"][flags], proposed[flags])
    meta = ds.vrdemo_episodes[0]
    assert meta["policy"]["path"] == str(hand_policy) and meta["intervention_share"] == pytest.approx(
        flags.mean(), abs=1e-4
    )
    row = assess(ds)["ranking"][0]
    assert row["intervention_share"] == pytest.approx(flags.mean()) and "#" in row["intervention_where"]
    served = VizServer(report.version)._rows()[0]  # vrdemo viz serve's table
    assert served["intervention_share"] == row["intervention_share"]
    assert served["intervention_where"] == row["intervention_where"]
    titles = [
        title for title, _ in hand_episode_plots(ds, 0)
    ]  # the joint plot shades the operator's stretches
    assert titles and titles[0] == "θ vs τ per joint"


def test_a_handover_mid_episode_is_recorded_at_the_exact_decision(hand_policy):
    episode, driver, sent = _driven_episode(hand_policy, 0.5, 10.0)
    # decision k samples the latest frame at or before t_0 + k dt: the operator holds it from the first
    # decision whose sampled frame carries the flag, and keeps it
    t = np.array([f["t"] for f in sent]) - sent[0]["t"]
    first = int(np.ceil((t[np.flatnonzero(t >= 0.5)[0]] - 1e-9) / 0.02))
    flags = np.array(driver.intervention)
    assert not flags[:first].any() and flags[first:].all()


def test_a_handover_by_closing_the_hand_has_hysteresis():
    takeover = Takeover(closure=1.2, release=0.7)
    theta = lambda c: np.array([0, 0, c, c, c, 0, 0, 0], float)  # noqa: E731
    seen = [takeover.operator(False, theta(c)) for c in (0.3, 1.0, 1.25, 1.0, 0.8, 0.6, 1.1)]
    assert seen == [False, False, True, True, True, False, False]
    assert takeover.operator(True, theta(0.0))  # the button takes control whatever the hand does


def test_a_policy_of_the_wrong_stage_is_refused_at_start(tmp_path):
    lift = Trainer(small("lift", algorithm="ppo", network={"lstm": False}), None)
    save_policy(tmp_path / "lift.pt", lift.net, "lift", 36, {})
    lift.close()
    with pytest.raises(ConfigError, match="lift-stage policy, but a hand-stage one is needed"):
        RecordSession(RecordConfig(stage="hand", out=str(tmp_path / "raw"), policy=str(tmp_path / "lift.pt")))
    result = runner.invoke(
        app, ["record", "--stage", "hand", "--policy", str(tmp_path / "lift.pt"), "--out", str(tmp_path)]
    )
    assert result.exit_code != 0 and "hand-stage one is needed" in " ".join(result.stdout.split())
    with pytest.raises(ConfigError, match="no such policy file"):
        RecordSession(RecordConfig(stage="hand", out=str(tmp_path / "raw"), policy=str(tmp_path / "none.pt")))


def test_a_malformed_policy_record_in_a_log_is_a_clear_refusal(hand_policy, tmp_path):
    episode, _, _ = _driven_episode(hand_policy, 0.5, 1.0)
    path = episode.write(tmp_path / "raw")
    lines = path.read_text().split("\n", 1)
    header = json.loads(lines[0])
    header["policy_control"]["proposed"][3] = [0, 1, 2]
    path.write_text(json.dumps(header) + "\n" + lines[1])
    with pytest.raises(LogError, match="policy_control: proposed must hold"):
        ingest([path], out=tmp_path / "ds")


def test_aggregation_is_deterministic_and_weights_the_operator_frames(hand_policy, hand_demos, tmp_path):
    episode, driver, _ = _driven_episode(hand_policy, 0.5, 1.0)
    report = ingest([episode.write(tmp_path / "raw").parent], out=tmp_path / "ds")
    corrections = load_demos(report.version, "hand", operator_only=True)
    assert int(corrections.mask.sum()) == sum(driver.intervention)  # the operator's frames only
    if episode.outcome.success:  # corrections.successful_only keeps an episode that succeeded
        assert int(load_demos(report.version, "hand", True, successful_only=True).mask.sum()) == int(
            corrections.mask.sum()
        )
    else:
        with pytest.raises(ConfigError, match="in an episode that succeeded"):
            load_demos(report.version, "hand", operator_only=True, successful_only=True)
    with pytest.raises(ConfigError, match="not a corrections dataset"):
        load_demos(samples_dataset(tmp_path), "hand", operator_only=True)
    once = aggregate(hand_demos, [corrections], 1)
    again = aggregate(hand_demos, [corrections], 1)
    assert torch.equal(once.obs, again.obs) and torch.equal(once.mask, again.mask)
    assert once.fingerprint == again.fingerprint != aggregate(hand_demos, [corrections], 3).fingerprint
    thrice = aggregate(hand_demos, [corrections], 3)
    extra = int(corrections.mask.sum())
    assert int(thrice.mask.sum()) == int(hand_demos.mask.sum()) + 3 * extra
    assert int(once.mask.sum()) == int(hand_demos.mask.sum()) + extra
    # the demonstrations they join are named, never guessed (the newest version may be the corrections)
    with pytest.raises(ConfigError, match="name the demonstrations they join"):
        train_stage(small(), corrections=[report.version])
    with pytest.raises(ConfigError, match="as the demonstrations and as corrections"):
        train_stage(small(), dataset=report.version, corrections=[report.version])


def samples_dataset(tmp_path: Path) -> Path:
    return ingest([samples_dir("hand-scripted")], out=tmp_path / "samples").version


@pytest.mark.slow
@pytest.mark.parametrize("hands", ["human", "scripted"])
def test_synthetic_corrector_records_through_the_server_and_training_aggregates_it(
    hand_policy, hands, tmp_path
):
    batch = HandBatch(HandEnvConfig(), num_envs=1)
    rng = np.random.default_rng(5)
    scenes = [batch.sample_scene(rng, kind="sphere").to_dict() for _ in range(4)]
    batch.close()
    (tmp_path / "scenes.json").write_text(json.dumps(scenes))
    config = corrector_config(tmp_path / "raw", hand_policy, tmp_path / "scenes.json", hands=hands)
    rows = run_corrector(config, 4, hands=hands)
    assert len(rows) == 4
    # the look-ahead's verdict is the policy's own outcome: an episode it left to the policy ends as foreseen
    for r in rows:
        assert (r.takeover is not None) == r.foreseen_failure
        if r.takeover is None:
            assert r.success and r.operator_decisions == 0
        else:
            assert r.operator_decisions == r.decisions - r.takeover
    assert any(r.takeover is not None for r in rows)  # a policy after 3 BC epochs fails some spheres
    logs = sorted((tmp_path / "raw").glob("*.jsonl"))
    assert [read_log(p).header.extra["policy_control"]["intervention"].count(True) for p in logs] == [
        r.operator_decisions for r in rows
    ]
    report = ingest([tmp_path / "raw"], out=tmp_path / "ds", config=corrector_ingest_config(hands))
    assert report.warnings == []  # every replay ends as the episode did live
    demos = samples_dataset(tmp_path)
    result = runner.invoke(
        app,
        [
            "train",
            "--steps",
            "0",
            "--dataset",
            str(demos),
            "--corrections",
            str(report.version),
            "--parent",
            str(hand_policy),
            "--config",
            str(_bc_config(tmp_path)),
            "--run",
            "corrected",
        ],
    )
    assert result.exit_code == 0, result.stdout
    manifest = json.loads(
        (tmp_path / "store" / "policies" / "hand" / "v1" / "vrdemo_manifest.json").read_text()
    )
    assert manifest["corrections"] == [str(report.version)] and manifest["parent_policy"] == str(hand_policy)
    assert set(manifest["parents"]) >= {str(demos), str(report.version), str(hand_policy)}
    load_policy(tmp_path / "store" / "policies" / "hand" / "v1" / "hand.pt", "hand")


def _bc_config(root: Path) -> Path:
    import yaml

    from vrdemo.config import to_dict

    path = root / "bc.yaml"
    path.write_text(yaml.safe_dump(to_dict(small(pretrain={"epochs": 2}, eval_episodes=8))))
    return path


@pytest.mark.slow
def test_a_lift_policy_drives_and_the_grip_takes_over_and_ingest_replays_it(tmp_path):
    lift = Trainer(small("lift", algorithm="ppo", network={"lstm": False}), None)
    save_policy(tmp_path / "lift.pt", lift.net, "lift", 36, {})
    lift.close()
    header, frames = log_frames(samples_dir("lift") / "lift_top_00.jsonl")
    config = IngestConfig()
    fields = {k: v for k, v in header.items() if k not in ("format", "version", "scene", "stage")}
    fields.update(coordinates="openxr")
    policy = LivePolicy(tmp_path / "lift.pt", "lift", 36)
    driver = PolicyDriver(policy, Takeover(None, 0.7), {"button": "grip"}, seed=1)
    episode = LiveEpisode(
        "lift",
        new_batch("lift", config),
        header["scene"],
        fields,
        config,
        driver=driver,
        takeover_button="grip",
    )
    k, t0 = 0, frames[0]["t"]
    while episode.outcome is None:
        frame = json.loads(json.dumps(frames[min(k, len(frames) - 1)]))
        if k >= len(frames):
            frame["t"] = frames[-1]["t"] + (k - len(frames) + 1) / 72
        frame.setdefault("buttons", {})["grip"] = 0.4 <= frame["t"] - t0 < 1.2
        episode.add_frame(frame)
        k += 1
        assert k < 20000
    flags = np.array(driver.intervention)
    assert 0 < flags.sum() < len(flags)
    report = ingest([episode.write(tmp_path / "raw").parent], out=tmp_path / "ds")
    ds = open_dataset(report.version)
    assert np.array_equal(ds.frames["action.discrete"], np.stack(episode.actions))
    assert np.array_equal(ds.frames["intervention"].reshape(-1), flags)


@pytest.mark.slow
def test_record_corrector_command_records_headless_and_refuses_without_a_policy(hand_policy, tmp_path):
    batch = HandBatch(HandEnvConfig(), num_envs=1)
    rng = np.random.default_rng(2)
    (tmp_path / "scenes.json").write_text(json.dumps([batch.sample_scene(rng).to_dict() for _ in range(2)]))
    batch.close()
    args = [
        "record",
        "--corrector",
        "2",
        "--scenes",
        str(tmp_path / "scenes.json"),
        "--out",
        str(tmp_path / "raw"),
    ]
    refused = runner.invoke(app, args)
    assert refused.exit_code == 2 and "--policy" in refused.stdout
    result = runner.invoke(app, [*args, "--policy", str(hand_policy)])
    assert result.exit_code == 0, result.stdout
    summary = json.loads((tmp_path / "raw" / "corrections.json").read_text())
    assert summary["episodes"] == 2 and len(list((tmp_path / "raw").glob("*.jsonl"))) == 2
    assert summary["operator_decisions"] == sum(e["operator_decisions"] for e in summary["episodes_detail"])

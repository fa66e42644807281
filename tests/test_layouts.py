"""vrdemo's dataset layouts: LeRobot's feature conventions (layout 2), the older layout still read
everywhere, `vrdemo edit convert`, and the one rule from a continuous action to the env's commands."""

import json

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from layouts import write_layout1
from tiny_training import train_config
from vrdemo.cli import app
from vrdemo.dataset.edit import convert_dataset
from vrdemo.dataset.loading import DatasetError, open_dataset, stage_frames
from vrdemo.dataset.quality import assess
from vrdemo.dataset.summary import summarize
from vrdemo.dataset.validate import validate
from vrdemo.envs import stages
from vrdemo.envs.stage_commands import continuous_to_discrete, rule, sim_targets
from vrdemo.ingest.pipeline import ingest
from vrdemo.paths import samples_dir
from vrdemo.policies.demos import load_demos
from vrdemo.policies.trainer import Trainer
from vrdemo.store.lerobot_io import LAYOUT
from vrdemo.store.versions import file_hashes

runner = CliRunner()
pytestmark = pytest.mark.slow  # the module ingests both stages' samples (about a minute on 2 cores)


@pytest.fixture(scope="module")
def samples(tmp_path_factory):
    """The shipped samples ingested once (layout 2), and the same episodes in layout 1."""
    root = tmp_path_factory.mktemp("layouts")
    new = {stage: ingest([samples_dir(stage)], out=root / stage).version for stage in ("hand", "lift")}
    old = {stage: write_layout1(new[stage], root / f"{stage}_layout1") for stage in new}
    return new, old


def test_layout2_features_follow_lerobot(samples):
    new, _ = samples
    for stage, version in new.items():
        spec = stages.get(stage)
        info = json.loads((version / "meta" / "info.json").read_text())["features"]
        assert info["observation.state"]["names"] == list(spec.state_names)
        assert info["observation.environment_state"]["names"] == list(spec.environment_names)
        assert info["action"]["dtype"] == "float32" and info["action"]["names"] == list(spec.continuous_names)
        assert info["action.discrete"]["dtype"] == "int64"
        assert info["action.discrete"]["names"] == list(spec.action_names)
        assert "action.continuous" not in info
        ds = open_dataset(version)
        assert ds.layout == LAYOUT == ds.manifest["layout"] and ds.stage == stage
        stats = json.loads((version / "meta" / "stats.json").read_text())
        for key in ("observation.state", "observation.environment_state", "action"):
            assert {"mean", "std", "min", "max"} <= set(stats[key])  # what LeRobot's normalisation reads


def test_continuous_to_discrete_agrees_with_ingest_on_the_samples(samples):
    """The rule a LeRobot policy's actions go through is ingest's: replaying each sample's recorded
    continuous command through it, in the env, gives the recorded discrete commands, every decision."""
    new, _ = samples
    ds = open_dataset(new["hand"])
    read = stage_frames(ds)
    spec = stages.HAND
    episodes = [int(e) for e in ds.episodes["episode_index"]]
    sim = spec.make_sim(len(episodes), nthread=1)
    try:
        for slot, e in enumerate(episodes):
            sim.reset(slot, spec.scene.from_dict(ds.vrdemo_episodes[slot]["scene"]))
        rows = np.array([list(range(*ds.episode_slice(e).indices(ds.num_frames))) for e in episodes])
        for k in range(rows.shape[1]):
            targets, step = sim_targets("hand", sim)
            asked = continuous_to_discrete("hand", read.continuous[rows[:, k]], targets, step)
            np.testing.assert_array_equal(asked, read.discrete[rows[:, k]], err_msg=f"decision {k}")
            sim.step(asked)
    finally:
        sim.close()
    assert step == rule("hand").step(stages.HAND.sim_config())  # the default step the rule falls back on
    lift = open_dataset(new["lift"])
    read = stage_frames(lift)
    control = lift.frames["agent_control"].reshape(-1).astype(bool)
    ik_target = read.observation[:, [stages.LIFT.obs_names.index(f"ik_target.{a}") for a in "xyz"]]
    asked = continuous_to_discrete("lift", read.continuous, ik_target)
    np.testing.assert_array_equal(asked[control], read.discrete[control])
    assert (read.discrete[~control] == 0).all()  # the env ignores the commands while the skill runs
    # every kind of command occurs, so the agreement is not vacuous
    for values in (stage_frames(ds).discrete, read.discrete[control]):
        assert set(np.unique(values)) >= {0, 1}
    with pytest.raises(ValueError, match="unknown stage 'nonesuch'"):
        continuous_to_discrete("nonesuch", read.continuous, ik_target)


def test_both_layouts_read_alike(samples):
    """Every reader of vrdemo (the trainer's demos, inspect, quality, validate) sees the same from the
    old layout as from the new."""
    new, old = samples
    for stage in new:
        a, b = open_dataset(new[stage]), open_dataset(old[stage])
        assert (a.layout, b.layout) == (2, 1) and b.stage == stage
        ra, rb = stage_frames(a), stage_frames(b)
        for name in ("observation", "discrete", "continuous"):
            np.testing.assert_array_equal(getattr(ra, name), getattr(rb, name), err_msg=name)
        da, db = load_demos(new[stage], stage), load_demos(old[stage], stage)
        assert torch.equal(da.obs, db.obs) and torch.equal(da.actions, db.actions)
        assert torch.equal(da.mask, db.mask)
        sa, sb = summarize(a), summarize(b)
        assert sa["actions"] == sb["actions"] and sa["actions"]["kind"] == "discrete"
        assert (sa["layout"], sb["layout"]) == (2, 1)
        qa, qb = assess(a), assess(b)
        assert json.dumps(qa["episodes"], sort_keys=True) == json.dumps(qb["episodes"], sort_keys=True)
        assert validate(new[stage]) == [] and validate(old[stage]) == []


def test_training_is_bit_identical_on_either_layout(samples):
    new, old = samples
    nets = []
    for version in (new["hand"], old["hand"]):
        cfg = train_config(
            {
                "stage": "hand",
                "max_steps": 1024,
                "num_envs": 2,
                "checkpoint_every": 10**9,
                "eval_episodes": 4,
                "ppo": {"buffer_size": 512, "time_horizon": 32, "batch_size": 64},
                "network": {"sequence_length": 32},
                "pretrain": {"epochs": 2},
            }
        )
        trainer = Trainer(cfg, load_demos(version, "hand"))
        trainer.pretrain()
        trainer.train()
        trainer.close()
        nets.append([m.state_dict() for m in (trainer.net, trainer.disc) if m is not None])
    for mine, theirs in zip(*nets):
        for (name, a), b in zip(mine.items(), theirs.values()):
            assert torch.equal(a, b), name


def test_convert_writes_a_new_version_and_keeps_the_old(samples, tmp_path):
    new, old = samples
    for stage in new:
        before = file_hashes(old[stage])
        result = runner.invoke(app, ["edit", "convert", str(old[stage]), "--out", str(tmp_path / stage)])
        assert result.exit_code == 0, result.stdout
        version = tmp_path / stage / "v1"
        assert f"wrote {version}" in " ".join(result.stdout.split())
        assert file_hashes(old[stage]) == before  # the old version is never rewritten
        converted, ingested = open_dataset(version), open_dataset(new[stage])
        assert converted.layout == 2 and converted.manifest["from_layout"] == 1
        assert converted.manifest["parents"] == [str(old[stage])]
        assert converted.manifest["inputs"] == ingested.manifest["inputs"]  # the lineage reaches the logs
        assert converted.vrdemo_episodes == ingested.vrdemo_episodes
        assert converted.info["features"] == ingested.info["features"]
        for key in ingested.info["features"]:
            np.testing.assert_array_equal(converted.frames[key], ingested.frames[key], err_msg=key)
        assert validate(version, lerobot=True) == []
        again, reused = convert_dataset(old[stage], out=tmp_path / stage)
        assert reused and again == version
    result = runner.invoke(app, ["edit", "convert", str(new["hand"])])
    assert result.exit_code == 2 and "already layout 2" in result.stdout
    result = runner.invoke(app, ["edit", "merge", str(new["hand"]), str(old["hand"]), "--out", str(tmp_path)])
    said = " ".join(result.stdout.split())
    assert result.exit_code == 2 and f"convert the older with `vrdemo edit convert {old['hand']}`" in said


def test_lerobot_check_refuses_the_old_layout_naming_the_conversion(samples):
    new, old = samples
    result = runner.invoke(app, ["validate", "--lerobot", str(old["hand"])])
    said = " ".join(result.stdout.split())
    assert result.exit_code == 2, said
    assert f"{old['hand']}: a layout-1 vrdemo dataset" in said
    assert f"vrdemo edit convert {old['hand']}" in said
    assert runner.invoke(app, ["validate", "--lerobot", str(new["hand"])]).exit_code == 0
    with pytest.raises(DatasetError, match="already layout 2"):
        convert_dataset(new["lift"])

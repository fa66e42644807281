"""Resuming the lift stage: the sims save all of their state, and a killed lift run resumes bit-exactly.

The lift's state is the largest of the two stages' (the phases, the IK target, the
grasp skill's memory and generator...), and a lift run takes the longest, so it is
the one whose --resume most needs to be exact. The hand stage's resume is
tested in test_training.py.
"""

import numpy as np
import pytest
import torch

from tiny_training import train_config
from vrdemo.config import ConfigError
from vrdemo.envs.hand.config import HandEnvConfig
from vrdemo.envs.hand.sim import HandBatch
from vrdemo.envs.lift.config import LiftEnvConfig
from vrdemo.envs.lift.sim import LiftBatch
from vrdemo.policies.checkpoint import save_policy
from vrdemo.policies.networks import PolicyNet
from vrdemo.policies.skill import PolicySkill
from vrdemo.policies.trainer import Trainer

# Short lift episodes, so that slots reach, grasp, lift, test and restart within a few hundred steps.
SHORT_LIFT = LiftEnvConfig(n_pos=30, n_grasp=8, lift_steps=4, force_test_seconds=0.04)
LIFT_BRANCHES = (3, 3, 3, 3, 3, 2)


def _random_actions(rng, n, branches):
    return np.stack([rng.integers(0, b, n) for b in branches], axis=1)


@pytest.mark.parametrize(
    "make, branches",
    [
        (lambda: HandBatch(HandEnvConfig(n_grasp=10), num_envs=5, nthread=2), (3,) * 8),
        (lambda: LiftBatch(SHORT_LIFT, num_envs=5, nthread=2), LIFT_BRANCHES),
    ],
)
def test_every_per_slot_field_is_saved_or_declared_not_state(make, branches):
    """A new per-slot array that get_state would leave out fails here, not silently in a resumed run."""
    sim, rng = make(), np.random.default_rng(0)
    for i in range(sim.num_envs):
        sim.reset(i, sim.sample_scene(rng))
    assert sim.undeclared_fields() == []
    for _ in range(15):
        result = sim.step(_random_actions(rng, sim.num_envs, branches))
        for i in np.flatnonzero(result.terminated):
            sim.reset(i, sim.sample_scene(rng))
    assert sim.undeclared_fields() == []
    sim.extra_per_slot = np.zeros(sim.num_envs)  # what a stage that forgot to declare a field looks like
    assert sim.undeclared_fields() == ["extra_per_slot"]
    sim.close()


def test_a_restored_lift_sim_steps_exactly_as_the_original():
    rng = np.random.default_rng(3)
    sim = LiftBatch(SHORT_LIFT, num_envs=4, nthread=2)
    for i in range(4):
        sim.reset(i, sim.sample_scene(rng))
    for _ in range(20):  # into the grasp, where the skill and the phases carry state
        sim.step(_random_actions(rng, 4, LIFT_BRANCHES))
    saved = sim.get_state()
    other = LiftBatch(SHORT_LIFT, num_envs=4, nthread=1)
    other.reset(0, sim.sample_scene(np.random.default_rng(9)))
    other.set_state(saved)
    for _ in range(30):
        actions = _random_actions(rng, 4, LIFT_BRANCHES)
        a, b = sim.step(actions), other.step(actions)
        assert (
            np.array_equal(a.obs, b.obs)
            and np.array_equal(a.reward, b.reward)
            and np.array_equal(a.terminated, b.terminated)
        )
    for name in LiftBatch.state_fields:
        assert np.array_equal(getattr(sim, name), getattr(other, name)), name
    del saved["arrays"]["phase"]
    with pytest.raises(ConfigError, match="lacks phase"):
        other.set_state(saved)
    sim.close()
    other.close()


def _lift_config():
    return train_config(
        {
            "stage": "lift",
            "algorithm": "ppo",
            "max_steps": 4 * 64 * 4,
            "num_envs": 4,
            "checkpoint_every": 4 * 64 * 2,
            "eval_episodes": 8,
            "ppo": {"buffer_size": 256, "time_horizon": 64, "batch_size": 64},
            "network": {"lstm": False, "hidden_units": 32},
            "pretrain": {"epochs": 0},
        }
    )


def _trainer(skill_path):
    config = _lift_config()
    # As train_stage builds it: a fresh skill from the file; its memory and generator come from the checkpoint.
    return Trainer(
        config,
        None,
        env_config=SHORT_LIFT,
        skill=PolicySkill(skill_path, config.num_envs, seed=config.seed),
        nthread=2,
    )


@pytest.mark.slow
def test_a_killed_lift_run_resumes_bit_exactly(tmp_path):
    hand = PolicyNet(
        38, (3,) * 8, train_config({"network": {"hidden_units": 16, "memory_size": 16}}).network, 1
    )
    save_policy(
        tmp_path / "hand.pt", hand, "hand", 38, {}
    )  # a recurrent skill: its LSTM memories must resume too
    straight = _trainer(tmp_path / "hand.pt")
    straight.train()
    checkpoint = tmp_path / "checkpoint.pt"
    killed = _trainer(tmp_path / "hand.pt")
    killed.train(
        checkpoint=checkpoint, stop_after_updates=3
    )  # a checkpoint after update 2, killed after update 3
    killed.close()
    del killed  # the process "dies" here, update 3 lost
    resumed = _trainer(tmp_path / "hand.pt")
    resumed.load(checkpoint)
    assert (
        resumed.state.updates == 2 and not resumed.env.control().all()
    )  # some slots were in the grasp, lift or test
    resumed.train(checkpoint=checkpoint)
    assert resumed.state.steps == straight.state.steps == 4 * 64 * 4
    for (name, a), b in zip(straight.net.state_dict().items(), resumed.net.state_dict().values()):
        assert torch.equal(a, b), name
    for a, b in zip(
        straight.optimizer.state_dict()["state"].values(), resumed.optimizer.state_dict()["state"].values()
    ):
        assert all(torch.equal(a[k], b[k]) for k in a)
    assert _numbers(resumed.state.history) == _numbers(straight.state.history)
    assert resumed.state.episodes == straight.state.episodes > 0
    for name in LiftBatch.state_fields:
        assert np.array_equal(getattr(straight.env.sim, name), getattr(resumed.env.sim, name)), name
    skill_a, skill_b = straight.env.sim.skill.get_state(), resumed.env.sim.skill.get_state()
    assert all(np.array_equal(skill_a[k], skill_b[k]) for k in skill_a)
    straight.close()
    resumed.close()


def _numbers(history: list[dict]) -> list[dict]:
    """A run's per-update rows without the wall-clock times."""
    return [{k: v for k, v in row.items() if k != "wall_s"} for row in history]

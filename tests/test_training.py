import json
import pickle

import numpy as np
import pytest
import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
from typer.testing import CliRunner

from tiny_training import train_config
from vrdemo.cli import app
from vrdemo.config import ConfigError
from vrdemo.ingest.pipeline import ingest
from vrdemo.paths import samples_dir
from vrdemo.policies.algorithms import bc_epochs, gail_update
from vrdemo.policies.buffer import Rollout, gae, to_sequences
from vrdemo.policies.checkpoint import load_policy, save_policy
from vrdemo.policies.config import TrainConfig
from vrdemo.policies.demos import load_demos
from vrdemo.policies.diagnostics import advice
from vrdemo.policies.episodes import evaluate
from vrdemo.policies.networks import Discriminator
from vrdemo.policies.stage_env import StepOutcome
from vrdemo.policies.trainer import Trainer

runner = CliRunner()


def small(stage="hand", **changes) -> TrainConfig:
    return train_config(
        {
            "stage": stage,
            "max_steps": 4096,
            "num_envs": 16,
            "checkpoint_every": 10**9,
            "eval_episodes": 20,
            "ppo": {"buffer_size": 1024, "time_horizon": 32, "batch_size": 64},
            "network": {"sequence_length": 32},
            "pretrain": {"epochs": 0},
        },
        **changes,
    )


class SignEnv:
    """A tiny env: observe x in [-1, 1]; branch 0 should be 1 when x > 0, else 2; 8-step episodes, reward 1/8 per hit."""

    stage = "toy"
    branches = (3,)
    obs_dim = 2

    def __init__(self, num_envs=16, seed=0):
        self.num_envs = num_envs
        self.rng = np.random.default_rng(seed)
        self.t = np.zeros(num_envs, int)
        self.obs = self._draw(num_envs)

    def _draw(self, n):
        return np.column_stack([self.rng.uniform(-1, 1, n), np.zeros(n)]).astype(np.float32)

    def control(self):
        return np.ones(self.num_envs, bool)

    def step(self, actions):
        want = np.where(self.obs[:, 0] > 0, 1, 2)
        reward = (actions[:, 0] == want).astype(np.float32) / 8
        self.t += 1
        done = self.t >= 8
        self.t[done] = 0
        self.obs = self._draw(self.num_envs)
        return StepOutcome(self.obs, reward, done, done, reward > 0, self.control())

    def close(self):
        pass


def test_ppo_improves_a_tiny_env():
    cfg = small(
        algorithm="ppo",
        max_steps=16_384,
        network={"lstm": False, "hidden_units": 32},
        ppo={"learning_rate": 3e-3, "buffer_size": 2048, "batch_size": 256},
    )
    trainer = Trainer(cfg, None, env=SignEnv())

    def hit_rate():
        env = SignEnv(256, seed=7)
        logits, _, _ = trainer.net(torch.from_numpy(env.obs)[:, None])
        return float((logits[:, 0].argmax(-1).numpy() == np.where(env.obs[:, 0] > 0, 1, 2)).mean())

    before = hit_rate()
    trainer.train()
    assert before < 0.7 and hit_rate() > 0.95, (before, hit_rate())


@pytest.mark.slow
def test_bc_imitates_the_scripted_expert(hand_demos):
    cfg = small(pretrain={"epochs": 40, "val_fraction": 0.2})
    trainer = Trainer(cfg, hand_demos)
    report = trainer.pretrain()
    assert report["pretrain/train_loss"] < 0.5 * report["pretrain/first_loss"]
    assert report["pretrain/train_accuracy"] > 0.8 and report["pretrain/val_accuracy"] > 0.7
    outcomes = evaluate(trainer.net, "hand", 48, seed=5, num_envs=48)
    trainer.close()
    assert np.mean([o["success"] for o in outcomes]) >= 0.6  # BC alone on 15 demonstrations


def test_gail_discriminator_separates_expert_from_random(hand_demos):
    torch.manual_seed(0)  # the initial weights do not depend on which tests ran before in this worker
    disc = Discriminator(38, (3,) * 8, 128, use_actions=False)
    opt = torch.optim.Adam(disc.parameters(), lr=3e-4)
    gen = torch.Generator().manual_seed(0)
    expert_obs, expert_actions = hand_demos.frames()
    for _ in range(500):
        idx = torch.randint(0, len(expert_obs), (128,), generator=gen)
        random_obs = torch.rand(128, 38, generator=gen) * 2 - 1
        info = gail_update(
            disc, opt, random_obs, expert_actions[idx], expert_obs[idx], expert_actions[idx], 10.0, gen
        )
    assert info["gail/accuracy"] > 0.9


def test_bc_without_memory_trains_on_decisions_and_caps_a_pass(hand_demos):
    flat = hand_demos.decisions()
    obs, actions = hand_demos.frames()
    assert (
        flat.obs.shape == (len(obs), 1, 38)
        and torch.equal(flat.frames()[0], obs)
        and torch.equal(flat.frames()[1], actions)
    )
    trainer = Trainer(
        small(network={"lstm": False}, bc={"batch_size": 64, "samples_per_update": 256}), hand_demos
    )
    assert trainer.bc_demos.episodes == len(obs) and trainer._episodes_per_batch(64) == 64
    steps = []
    step = trainer.bc_optimizer.step
    trainer.bc_optimizer.step = lambda *a, **k: (steps.append(1), step(*a, **k))
    bc_epochs(
        trainer.net,
        trainer.bc_optimizer,
        trainer.bc_demos,
        3,
        64,
        trainer.generator,
        trainer._episodes_per_batch(256),
    )
    assert len(steps) == 3 * 4  # 256 of the demonstrations' decisions per pass, 64 per step
    steps.clear()
    bc_epochs(trainer.net, trainer.bc_optimizer, trainer.bc_demos, 1, 64, trainer.generator)
    assert len(steps) == -(-len(obs) // 64)  # uncapped: every decision once
    trainer.close()


def test_bc_strength_anneals_to_zero_at_its_step(hand_demos):
    trainer = Trainer(small(max_steps=10_000, bc={"strength": 0.2, "steps": 4000}), hand_demos)
    for steps, expected in ((0, 0.2), (2000, 0.1), (4000, 0.0), (9000, 0.0)):
        trainer.state.steps = steps
        assert trainer.bc_strength() == pytest.approx(expected)
    trainer.close()


def _rollout(T=6, N=2):
    rng = np.random.default_rng(0)
    dones = np.zeros((T, N), bool)
    dones[2, 0] = True  # env 0's episode ends after step 2
    return Rollout(
        obs=rng.normal(size=(T, N, 3)).astype(np.float32),
        actions=np.zeros((T, N, 1), np.int64),
        logp=np.zeros((T, N), np.float32),
        values=np.full((T, N, 1), 0.5, np.float32),
        rewards=np.zeros((T, N, 1), np.float32),
        dones=dones,
        control=np.ones((T, N), bool),
        next_values=np.full((N, 1), 0.5, np.float32),
        start_h=np.ones((N, 4), np.float32),
        start_c=np.ones((N, 4), np.float32),
    )


def test_gae_by_hand():
    r = _rollout(T=3, N=1)
    r.rewards[2, 0, 0] = 1.0
    r.dones[:] = False
    r.dones[2, 0] = True
    returns, adv = gae(r, [0.9], 0.5)
    # step 2 ends the episode: delta = 1 - 0.5; step 1: delta = 0 + 0.9*0.5 - 0.5, adv = delta + 0.9*0.5*adv2
    assert adv[2, 0, 0] == pytest.approx(0.5)
    assert adv[1, 0, 0] == pytest.approx(-0.05 + 0.45 * 0.5)
    assert returns[2, 0, 0] == pytest.approx(1.0)


def test_macro_steps_are_not_discounted():
    r = _rollout(T=4, N=1)
    r.dones[:] = False
    r.dones[3, 0] = True
    r.rewards[3, 0, 0] = 1.0
    r.values[:] = 0.0
    r.control[1:, 0] = False  # the agent activated at step 0; the skill runs steps 1-3
    returns, _ = gae(r, [0.5], 1.0)
    assert returns[0, 0, 0] == pytest.approx(0.5)  # one discount, for the one decision, not 0.5 ** 4


def test_sequences_keep_episode_boundaries():
    r = _rollout()
    returns, adv = gae(r, [0.99], 0.95)
    seq = to_sequences(r, returns, adv)
    assert seq.obs.shape[0] == 3  # env 0: steps 0-2 and 3-5; env 1: 0-5
    assert seq.value_mask.sum(1).tolist() == [3, 3, 6]
    np.testing.assert_array_equal(seq.obs[1, :3], r.obs[3:6, 0])  # the second piece starts at the new episode
    assert (
        np.all(seq.h0[0] == 1) and np.all(seq.h0[1] == 0) and np.all(seq.h0[2] == 1)
    )  # zero memory at an episode start


@pytest.mark.slow
@pytest.mark.parametrize(
    "hand_env",
    [{}, {"objects": ["cube", "box", "handled", "ring"], "spawn": {"friction": [0.5, 1.0]}}],
    ids=["primitives", "procedural shapes"],
)
def test_resume_after_a_kill_matches_an_uninterrupted_run(hand_demos, tmp_path, hand_env):
    cfg = small(max_steps=1024 * 3, hand_env=hand_env)
    straight = Trainer(cfg, hand_demos)
    straight.train(stop_after_updates=2)
    interrupted = Trainer(cfg, hand_demos)
    interrupted.train(stop_after_updates=1)
    interrupted.save(tmp_path / "checkpoint.pt")
    interrupted.close()
    del interrupted  # the process "dies" here
    resumed = Trainer(cfg, hand_demos)
    resumed.load(tmp_path / "checkpoint.pt")
    resumed.train(stop_after_updates=1)
    assert resumed.state.steps == straight.state.steps
    for (name, a), b in zip(straight.net.state_dict().items(), resumed.net.state_dict().values()):
        assert torch.equal(a, b), name
    for a, b in zip(straight.disc.parameters(), resumed.disc.parameters()):
        assert torch.equal(a, b)
    assert _numbers(resumed.state.history) == _numbers(
        straight.state.history
    )  # the diagnostics resume exactly too
    assert "policy/approx_kl" in resumed.state.history[-1]
    assert [s.to_dict() for s in resumed.env.sim.scenes] == [s.to_dict() for s in straight.env.sim.scenes]
    straight.close()
    resumed.close()


@pytest.mark.slow
@pytest.mark.parametrize("critic", ["separate", "shared"])
def test_update_threads_train_bit_identical(hand_demos, critic):
    """The update's chains (the actor's, a separate critic's, the discriminator's) side by side on threads train
    exactly what one thread trains: weights, optimizer moments, random states and every logged number."""
    cfg = small(max_steps=1024 * 2, network={"critic": critic})
    one, two = Trainer(cfg, hand_demos, update_threads=1), Trainer(cfg, hand_demos, update_threads=2)
    assert bool(two._part_optimizers) == (critic == "separate") and not one._part_optimizers
    for trainer in (one, two):
        trainer.train()
        trainer.close()
    for mine, theirs in ((one.net, two.net), (one.disc, two.disc)):
        for (name, a), b in zip(mine.state_dict().items(), theirs.state_dict().values()):
            assert torch.equal(a, b), name
    for mine, theirs in ((one.optimizer, two.optimizer), (one.disc_optimizer, two.disc_optimizer)):
        states = mine.state_dict()["state"], theirs.state_dict()["state"]
        assert states[0].keys() == states[1].keys() and len(states[0]) == len(
            list(mine.param_groups[0]["params"])
        )
        for a, b in zip(states[0].values(), states[1].values()):
            assert all(torch.equal(a[k], b[k]) for k in a)
    assert torch.equal(one.generator.get_state(), two.generator.get_state())
    assert one.rng.bit_generator.state == two.rng.bit_generator.state
    assert _numbers(one.state.history) == _numbers(two.state.history) and len(one.state.history) == 2


def test_a_failing_update_chain_raises_its_error(hand_demos):
    trainer = Trainer(small(), hand_demos, update_threads=2)

    def broken(*args):
        raise RuntimeError("discriminator step failed")

    trainer._gail_step = broken  # type: ignore[method-assign]
    with pytest.raises(RuntimeError, match="discriminator step failed"):
        trainer.update()
    trainer.close()


def test_advice_for_a_gail_run_whose_discriminator_wins():
    """The measured failure (PPO + GAIL, no success, D on states telling the policy's frames apart) gets a hint
    naming the change that made it learn; a run that learned, a D that does not win, or one already reading the
    actions or with BC gets none."""
    won = [{"gail/accuracy_policy": 0.5}] * 3 + [{"gail/accuracy_policy": 0.95}] * 5
    said = advice(small(algorithm="ppo+gail"), won, 0.0)
    assert len(said) == 1 and "gail.use_actions=true" in said[0] and "95%" in said[0]
    assert advice(small(algorithm="ppo+gail"), won, 0.4) == []
    assert advice(small(algorithm="ppo+gail"), [{"gail/accuracy_policy": 0.6}] * 5, 0.0) == []
    assert advice(small(algorithm="ppo+gail", gail={"use_actions": True}), won, 0.0) == []
    assert (
        advice(small(algorithm="ppo+gail+bc"), won, 0.0) == []
        and advice(small(algorithm="ppo"), won, 0.0) == []
    )
    assert advice(small(algorithm="ppo+gail"), [], 0.0) == []


def _numbers(history: list[dict]) -> list[dict]:
    """A run's per-update rows without the wall-clock times."""
    return [{k: v for k, v in row.items() if k != "wall_s"} for row in history]


def _tiny_run(demos, diagnostics: bool) -> Trainer:
    cfg = small(
        max_steps=2048, num_envs=2, ppo={"buffer_size": 512, "time_horizon": 32}, pretrain={"epochs": 2}
    )
    trainer = Trainer(cfg, demos, diagnostics=diagnostics)
    trainer.pretrain()
    trainer.train()
    trainer.close()
    return trainer


@pytest.mark.slow
def test_diagnostics_leave_training_bit_identical(hand_demos):
    """Approximate KL, clip fraction, explained variance... are read, never written: the same run without them
    ends with the same weights, optimizer moments and per-update numbers."""
    seen, blind = _tiny_run(hand_demos, True), _tiny_run(hand_demos, False)
    for mine, theirs in ((seen.net, blind.net), (seen.disc, blind.disc)):
        for (name, a), b in zip(mine.state_dict().items(), theirs.state_dict().values()):
            assert torch.equal(a, b), name
    for mine, theirs in (
        (seen.optimizer, blind.optimizer),
        (seen.disc_optimizer, blind.disc_optimizer),
        (seen.bc_optimizer, blind.bc_optimizer),
    ):
        for a, b in zip(mine.state_dict()["state"].values(), theirs.state_dict()["state"].values()):
            assert all(torch.equal(a[k], b[k]) for k in a)
    assert torch.equal(seen.generator.get_state(), blind.generator.get_state())
    assert seen.rng.bit_generator.state == blind.rng.bit_generator.state
    rows_seen, rows_blind = _numbers(seen.state.history), _numbers(blind.state.history)
    assert len(rows_seen) == 4 and [{k: r[k] for k in b} for r, b in zip(rows_seen, rows_blind)] == rows_blind
    added = set(rows_seen[-1]) - set(rows_blind[-1])
    assert added >= {
        "policy/approx_kl",
        "policy/clip_fraction",
        "value/explained_variance_extrinsic",
        "value/explained_variance_gail",
        "advantage/mean_gail",
        "advantage/std_extrinsic",
        "value/loss_gail",
        "schedule/bc_learning_rate",
        *(f"policy/entropy_branch{j}" for j in range(8)),
    }
    for row in rows_seen:
        assert all(np.isfinite(row[k]) for k in added), row
        assert row["policy/approx_kl"] >= 0 and 0 <= row["policy/clip_fraction"] <= 1
        assert all(0 < row[f"policy/entropy_branch{j}"] <= np.log(3) + 1e-6 for j in range(8))
        assert row["value/explained_variance_gail"] <= 1 and row["advantage/std_gail"] > 0
        assert 0 <= row["gail/accuracy_policy"] <= 1 and 0 <= row["gail/accuracy_expert"] <= 1
    assert sum(rows_seen[0][f"policy/entropy_branch{j}"] for j in range(8)) == pytest.approx(
        rows_seen[0]["policy/entropy"], rel=1e-5
    )


def test_policy_files_load_safely_and_refuse_the_wrong_stage(hand_demos, tmp_path):
    trainer = Trainer(small(), hand_demos)
    save_policy(tmp_path / "hand.pt", trainer.net, "hand", 38, {"note": "test"})
    net, meta = load_policy(tmp_path / "hand.pt", stage="hand")
    assert meta["note"] == "test" and net.recurrent
    with pytest.raises(ConfigError, match="hand-stage policy, but a lift-stage one"):
        load_policy(tmp_path / "hand.pt", stage="lift")

    class Payload:
        def __reduce__(self):
            return (print, ("this must never run",))

    torch.save({"format": "vrdemo.policy", "evil": Payload()}, tmp_path / "evil.pt")
    with pytest.raises(ConfigError, match="refused"):
        load_policy(tmp_path / "evil.pt")
    (tmp_path / "notes.pt").write_bytes(pickle.dumps({"x": 1}))
    with pytest.raises(ConfigError, match="not a PyTorch checkpoint"):
        load_policy(tmp_path / "notes.pt")
    trainer.close()


def test_lift_run_refuses_a_skill_of_the_wrong_stage(tmp_path):
    lift = Trainer(small("lift", algorithm="ppo", network={"lstm": False}), None)
    save_policy(tmp_path / "lift.pt", lift.net, "lift", 36, {})
    lift.close()
    result = runner.invoke(app, ["finetune", "--skill", str(tmp_path / "lift.pt"), "--steps", "10"])
    assert result.exit_code == 2 and "a lift-stage policy, but a hand-stage one is needed" in result.stdout


@pytest.mark.slow
def test_train_command_writes_a_version(temporary_store):
    ingest([samples_dir("hand-scripted")])
    result = runner.invoke(
        app,
        [
            "train",
            "--steps",
            "2048",
            "--envs",
            "16",
            "--run",
            "t1",
            "--config",
            str(_tiny_config(temporary_store)),
        ],
    )
    assert result.exit_code == 0, result.stdout
    version = temporary_store / "policies" / "hand" / "v1"
    for name in ("hand.pt", "config.yaml", "metrics.json", "vrdemo_manifest.json", "training_curve.png"):
        assert (version / name).is_file(), name
    assert any((version / "tensorboard").iterdir())
    last = json.loads((version / "metrics.json").read_text())["history"][-1]
    events = EventAccumulator(str(version / "tensorboard")).Reload()
    for key in (
        "policy/approx_kl",
        "policy/clip_fraction",
        "value/explained_variance_gail",
        "gail/accuracy_policy",
        "policy/entropy_branch7",
    ):
        assert np.isfinite(last[key]), key  # the diagnostics reach metrics.json and TensorBoard
        assert events.Scalars(key)[-1].value == pytest.approx(last[key], rel=1e-6), key
    _, meta = load_policy(version / "hand.pt", stage="hand")
    assert meta["dataset"].endswith("datasets/hand/v1") and meta["dataset_fingerprint"]
    import yaml

    saved = temporary_store / "runs" / "hand" / "t1" / "config.yaml"
    written = yaml.safe_load(saved.read_text())
    del (
        written["train"]["ppo"]["ratio_clip"],
        written["train"]["bc"]["loss_reduction"],
    )  # as a run from before these options: it ran with vrdemo's semantics of then (joint, sum)
    saved.write_text(yaml.safe_dump(written))
    resume = ["train", "--resume", "last", "--steps", "2048", "--envs", "16"]
    resume += ["--config", str(_tiny_config(temporary_store))]
    refused = runner.invoke(app, resume)  # today's defaults are ML-Agents' (per_branch, mean)
    assert refused.exit_code == 2 and "started with another config" in " ".join(refused.output.split())
    again = runner.invoke(app, resume + ["--set", "ppo.ratio_clip=joint", "--set", "bc.loss_reduction=sum"])
    assert again.exit_code == 0, again.stdout  # resuming a finished run only re-evaluates and writes v2
    assert (temporary_store / "policies" / "hand" / "v2" / "hand.pt").is_file()


def _tiny_config(root):
    import yaml

    from vrdemo.config import to_dict

    cfg = small(pretrain={"epochs": 5}, eval_episodes=16)
    path = root / "tiny.yaml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(to_dict(cfg)))
    return path


def test_zero_steps_trains_bc_pretraining_only(temporary_store):
    with pytest.raises(ConfigError, match="BC pretraining only"):
        small(max_steps=0, algorithm="ppo+gail")  # no BC to pretrain with
    with pytest.raises(ConfigError, match="BC pretraining only"):
        small(max_steps=0)  # pretrain.epochs 0
    ingest([samples_dir("hand-scripted")])
    result = runner.invoke(
        app, ["train", "--steps", "0", "--run", "bc", "--config", str(_tiny_config(temporary_store))]
    )
    assert result.exit_code == 0, result.stdout
    said = " ".join(result.stdout.split())
    assert "BC pretraining: action accuracy" in said and "after BC pretraining only (no RL steps)" in said
    version = temporary_store / "policies" / "hand" / "v1"
    metrics = json.loads((version / "metrics.json").read_text())
    assert metrics["steps"] == 0 and metrics["history"] == [] and metrics["pretrain"]["pretrain/episodes"] > 0
    assert 0.0 <= metrics["eval"]["success"] <= 1.0 and metrics["eval"]["episodes"] == 16
    # exactly the pretrained network: the same pretraining again, without the run, gives the same weights
    cfg = small(pretrain={"epochs": 5}, eval_episodes=16, max_steps=0)
    trainer = Trainer(cfg, load_demos(temporary_store / "datasets" / "hand" / "v1", "hand"))
    trainer.pretrain()
    net, _ = load_policy(version / "hand.pt", stage="hand")
    for (name, a), b in zip(trainer.net.state_dict().items(), net.state_dict().values()):
        assert torch.equal(a, b), name
    trainer.close()

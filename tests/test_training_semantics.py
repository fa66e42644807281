"""ML-Agents' behaviours as options (docs/training.md, "ML-Agents vs vrdemo"), each by a hand-computed case."""

import math

import numpy as np
import pytest
import torch
from torch import nn

from tiny_training import train_config
from vrdemo.config import ConfigError, to_dict
from vrdemo.policies.algorithms import (
    VAIL_BETA_STEP,
    VAIL_INFORMATION,
    bc_epochs,
    bc_loss,
    clipped_surrogate,
    gail_update,
    gradient_penalty,
    vail_kl,
)
from vrdemo.policies.config import BEFORE_MLAGENTS_DEFAULTS as OURS
from vrdemo.policies.config import NetworkConfig, TrainConfig, saved_network_config, saved_train_config
from vrdemo.policies.networks import VAIL_CODE, Discriminator, PolicyNet, branch_log_probs_entropy
from vrdemo.policies.stage_env import StepOutcome
from vrdemo.policies.trainer import Trainer, decayed


def config(**changes) -> TrainConfig:
    """A tiny hand-stage config with vrdemo's former semantics ("ours"), so that each test
    switches on the ML-Agents behaviour it checks (the defaults now) and compares the two."""
    return train_config(
        {
            "stage": "hand",
            "max_steps": 4096,
            "num_envs": 4,
            "checkpoint_every": 10**9,
            "ppo": {"buffer_size": 64, "time_horizon": 8, "batch_size": 16, **OURS["ppo"]},
            "network": {"sequence_length": 8, "hidden_units": 16, **OURS["network"]},
            "gail": dict(OURS["gail"]),
            "bc": dict(OURS["bc"]),
            "pretrain": {"epochs": 0},
        },
        **changes,
    )


def test_the_defaults_are_mlagents_behaviours_and_old_files_keep_ours(tmp_path):
    mlagents = {
        "network": {"critic": "separate", "init": "mlagents"},
        "ppo": {"schedule": "linear_to_floor", "max_grad_norm": 0.0, "ratio_clip": "per_branch"},
        "gail": {"penalty_on": "sigmoid", "penalty_interpolation": "per_element"},
        "bc": {"learning_rate_schedule": "mlagents", "loss_reduction": "mean", "max_grad_norm": 0.0},
    }
    defaults = to_dict(TrainConfig())
    assert {s: {k: defaults[s][k] for k in keys} for s, keys in mlagents.items()} == mlagents
    assert set(OURS) == set(mlagents) and all(set(OURS[s]) == set(mlagents[s]) for s in mlagents)
    # a run folder's config.yaml or a policy file from before these keys existed read as what they ran with
    old = defaults | {s: {k: v for k, v in defaults[s].items() if k not in mlagents[s]} for s in mlagents}
    restored = to_dict(saved_train_config(old, "config.yaml"))
    assert all(restored[s][k] == OURS[s][k] for s in OURS for k in OURS[s])
    assert saved_network_config({"hidden_units": 8}, "x").critic == "shared"
    assert saved_network_config({"critic": "separate"}, "x").critic == "separate"


class TwoBranchEnv:
    """Observe a coin; two branches (2 and 3 actions), 4-step episodes, reward when branch 0 copies the coin."""

    stage = "toy"
    branches = (2, 3)
    obs_dim = 2

    def __init__(self, num_envs=4):
        self.num_envs = num_envs
        self.rng = np.random.default_rng(0)
        self.t = np.zeros(num_envs, int)
        self.obs = self._draw()

    def _draw(self):
        coin = self.rng.integers(0, 2, self.num_envs)
        return np.column_stack([coin, 1 - coin]).astype(np.float32)

    def control(self):
        return np.ones(self.num_envs, bool)

    def step(self, actions):
        reward = (actions[:, 0] == self.obs[:, 0]).astype(np.float32)
        self.t += 1
        done = self.t >= 4
        self.t[done] = 0
        self.obs = self._draw()
        return StepOutcome(self.obs, reward, done, done, reward > 0, self.control())

    def get_state(self):
        return {"rng": self.rng.bit_generator.state, "t": self.t.copy(), "obs": self.obs.copy()}

    def set_state(self, state):
        self.rng.bit_generator.state = state["rng"]
        self.t, self.obs = state["t"].copy(), state["obs"].copy()

    def close(self):
        pass


# ------------------------------------------------------------------ 1. ratio clipping
def test_two_branch_ratio_clip_by_hand():
    """Old probabilities 0.5 and 0.5, new 0.7 and 0.4, advantage 1, epsilon 0.2.
    Joint: r = 0.28 / 0.25 = 1.12, inside the clip: 1.12. Per branch (ML-Agents): r = 1.4 -> 1.2 and r = 0.8 -> 0.8,
    their mean 1.0; the clipped branch passes no gradient."""
    new = torch.tensor([math.log(0.7), math.log(0.4)], requires_grad=True)
    old = torch.tensor([math.log(0.5), math.log(0.5)])
    advantage = torch.tensor(1.0)
    joint = clipped_surrogate(new.sum() - old.sum(), advantage, 0.2)
    assert joint.item() == pytest.approx(1.12)
    per_branch = clipped_surrogate(new - old, advantage[None], 0.2).mean(-1)
    assert per_branch.item() == pytest.approx(1.0)
    (grad,) = torch.autograd.grad(per_branch, new)
    assert grad[0].item() == 0.0 and grad[1].item() == pytest.approx(0.8 / 2)
    negative = clipped_surrogate(
        new - old, -advantage[None], 0.2
    )  # A < 0: the min keeps the unclipped 1.4 and the clipped 0.8
    assert negative.tolist() == pytest.approx([-1.4, -0.8])


def test_per_branch_log_probs_reach_the_update():
    for lstm in (True, False):
        trainer = Trainer(
            config(algorithm="ppo", ppo={"ratio_clip": "per_branch"}, network={"lstm": lstm}),
            None,
            env=TwoBranchEnv(),
        )
        batch = trainer._collect()
        valid = batch.value_mask
        assert batch.logp_branches.shape == batch.actions.shape
        np.testing.assert_allclose(batch.logp_branches[valid].sum(-1), batch.logp[valid], atol=1e-5)
        row = trainer.update()
        assert np.isfinite(row["loss/policy"]) and 0 <= row["policy/clip_fraction_per_branch"] <= 1
        assert (
            0 < row["policy/entropy_branch0"] <= math.log(2) + 1e-6
            and math.log(2) < row["policy/entropy_branch1"] <= math.log(3) + 1e-6
        )
        trainer.close()


# ---------------------------------------------------------------- 2. separate critic
def test_separate_critic_has_its_own_body_and_memory():
    torch.manual_seed(0)
    net = PolicyNet(2, (2, 3), NetworkConfig(hidden_units=8, memory_size=8, critic="separate"), 2)
    H = net.lstm.hidden_size
    obs = torch.randn(3, 5, 2)
    logits, values, (h, c) = net(obs)
    assert h.shape == (1, 3, 2 * H) and values.shape == (3, 5, 2)
    actor_only, (h_actor, _) = net.lstm(net.body(obs))
    assert torch.allclose(net.policy_head(actor_only), logits) and torch.allclose(
        h_actor, h[..., :H]
    )  # the actor's half is the actor's LSTM
    with torch.no_grad():
        for p in (*net.critic_body.parameters(), *net.critic_lstm.parameters()):
            p.add_(0.5)
    logits_after, values_after, (h_after, _) = net(obs)
    assert torch.equal(logits_after, logits) and torch.equal(
        h_after[..., :H], h[..., :H]
    )  # the critic's weights never reach the policy
    assert not torch.allclose(values_after, values)
    values_after.sum().backward()
    assert all(
        p.grad is None
        for p in (*net.body.parameters(), *net.lstm.parameters(), *net.policy_head.parameters())
    )
    flat = PolicyNet(2, (2, 3), NetworkConfig(hidden_units=8, lstm=False, critic="separate"), 1)
    assert flat.initial_state(3) is None and flat(torch.randn(3, 1, 2))[1].shape == (3, 1, 1)


def test_resume_with_a_separate_critic_is_exact(tmp_path):
    """The critic's parameters and Adam moments, and its memories in the running LSTM state, come back."""
    cfg = config(algorithm="ppo", max_steps=64 * 3, network={"critic": "separate"})
    straight = Trainer(cfg, None, env=TwoBranchEnv())
    straight.train(stop_after_updates=2)
    interrupted = Trainer(cfg, None, env=TwoBranchEnv())
    interrupted.train(stop_after_updates=1)
    interrupted.save(tmp_path / "checkpoint.pt")
    resumed = Trainer(cfg, None, env=TwoBranchEnv())
    resumed.load(tmp_path / "checkpoint.pt")
    resumed.train(stop_after_updates=1)
    for (name, a), b in zip(straight.net.state_dict().items(), resumed.net.state_dict().values()):
        assert torch.equal(a, b), name
    assert any(name.startswith("critic_lstm") for name in straight.net.state_dict())
    assert all(torch.equal(a, b) for a, b in zip(straight.lstm_state, resumed.lstm_state))
    rows = [
        [{k: v for k, v in r.items() if k != "wall_s"} for r in t.state.history] for t in (straight, resumed)
    ]
    assert rows[0] == rows[1]


# ------------------------------------------------------------ 6. values at episode ends
def test_gae_bootstraps_a_chosen_episode_end_by_hand():
    """Reward 1 at the last of 3 steps, values 0.5, gamma 0.9, lambda 0.5, the episode ends after step 2.
    Terminal: A2 = 1 - 0.5. Bootstrapped with V(last observation) = 0.8: A2 = 1 + 0.9 x 0.8 - 0.5 = 1.22,
    A1 = (0.9 x 0.5 - 0.5) + 0.9 x 0.5 x 1.22 = 0.499."""
    from vrdemo.policies.buffer import Rollout, gae

    dones = np.array([[False], [False], [True]])
    rollout = Rollout(
        np.zeros((3, 1, 2), np.float32),
        np.zeros((3, 1, 1), np.int64),
        np.zeros((3, 1), np.float32),
        np.full((3, 1, 1), 0.5, np.float32),
        np.array([[[0.0]], [[0.0]], [[1.0]]], np.float32),
        dones,
        np.ones((3, 1), bool),
        np.full((1, 1), 0.5, np.float32),
        None,
        None,
    )
    assert gae(rollout, [0.9], 0.5)[1][2, 0, 0] == pytest.approx(0.5)
    rollout.end_values = np.array([[[0.0]], [[0.0]], [[0.8]]], np.float32)
    _, advantages = gae(rollout, [0.9], 0.5)
    assert advantages[2, 0, 0] == pytest.approx(1.22) and advantages[1, 0, 0] == pytest.approx(0.499)


class TimeLimitEnv(TwoBranchEnv):
    """TwoBranchEnv whose 4-step episodes end by a time limit, with the last observations kept."""

    def __init__(self):
        super().__init__()
        self.finals = []

    def step(self, actions):
        out = super().step(actions)
        final = np.where(
            out.done[:, None], np.float32(0.5), out.obs
        )  # a last observation no new episode starts with
        self.finals.append(final)
        return StepOutcome(
            out.obs, out.reward, out.done, np.zeros_like(out.done), out.success, out.control, final
        )


def test_time_limits_bootstrap_with_the_last_observation():
    env = TimeLimitEnv()
    trainer = Trainer(
        config(algorithm="ppo", network={"lstm": False}, ppo={"bootstrap_truncated": True}), None, env=env
    )
    rollout = trainer._rollout()
    _, value, _ = trainer.net(torch.from_numpy(np.stack(env.finals))[:, :, None].flatten(0, 1))
    value = value.reshape(rollout.dones.shape + (1,)).detach().numpy()
    assert rollout.dones.sum() == 8
    np.testing.assert_allclose(rollout.end_values[rollout.dones], value[rollout.dones], rtol=1e-6)
    assert not rollout.end_values[~rollout.dones].any()
    plain = Trainer(config(algorithm="ppo", network={"lstm": False}), None, env=TwoBranchEnv())
    assert plain._rollout().end_values is None  # the default: every end terminal, nothing extra computed
    trainer.close()
    plain.close()


def test_which_signals_bootstrap_at_an_end(hand_demos):
    """gail.terminal_at_end false (ML-Agents before Release 15): GAIL's value at every end; ppo.bootstrap_truncated:
    every signal at a time limit only. Slot 0 ends by its task, slot 1 by a time limit, slot 2 runs on."""

    def ends(**changes):
        trainer = Trainer(config(algorithm="ppo+gail", num_envs=3, **changes), hand_demos)
        obs = trainer.env.obs
        out = StepOutcome(
            obs,
            np.zeros(3, np.float32),
            np.array([True, True, False]),
            np.array([True, False, False]),
            np.zeros(3, bool),
            np.ones(3, bool),
            obs,
        )
        _, value, _ = trainer.net(torch.from_numpy(obs)[:, None], trainer.lstm_state)
        got, value = trainer._end_values(out), value[:, 0].detach().numpy()
        trainer.close()
        return got, value

    got, value = ends(gail={"terminal_at_end": False})
    np.testing.assert_allclose(got, [[0, value[0, 1]], [0, value[1, 1]], [0, 0]], rtol=1e-6)
    got, value = ends(ppo={"bootstrap_truncated": True})
    np.testing.assert_allclose(got, [[0, 0], value[1], [0, 0]], rtol=1e-6)


# --------------------------------------------------------------------- 3. schedules
def test_epsilon_lr_beta_at_half_the_schedule():
    """ML-Agents: (initial - floor)(1 - t/T) + floor; ours: max(floor, initial (1 - t/T))."""
    assert decayed(0.2, 0.1, 5_000_000, 10_000_000, "linear_to_floor") == pytest.approx(0.15)
    assert decayed(0.2, 0.1, 5_000_000, 10_000_000, "linear") == pytest.approx(0.1)
    assert decayed(0.01, 1e-5, 5_000_000, 10_000_000, "linear_to_floor") == pytest.approx(0.005005)
    assert decayed(1e-4, 1e-10, 5_000_000, 10_000_000, "linear_to_floor") == pytest.approx(5.00000005e-5)
    assert decayed(0.2, 0.1, 12_000_000, 10_000_000, "linear_to_floor") == pytest.approx(0.1)  # held past T
    assert decayed(0.2, 0.1, 5_000_000, 10_000_000, "constant") == 0.2


def test_schedule_steps_set_the_horizon():
    """The paper: annealed over 10M, stopped at 7M; here T = 4 x max_steps, read after one 64-step update."""
    trainer = Trainer(
        config(algorithm="ppo", max_steps=128, ppo={"schedule": "linear_to_floor", "schedule_steps": 256}),
        None,
        env=TwoBranchEnv(),
    )
    row = trainer.update()
    assert row["schedule/epsilon"] == pytest.approx((0.2 - 0.1) * (1 - 64 / 256) + 0.1)
    trainer.close()


# --------------------------------------------------------------------------- 4. BC
def test_bc_learning_rate_at_a_given_step(hand_demos):
    """At 5M steps of a 7M run, BC annealed over 10M, PPO rate 1e-4, strength 0.1.
    ML-Agents: (1e-4 x 0.1 - 1e-10)(1 - 5/10) + 1e-10; ours: 1e-4 (1 - 5/7) x 0.1 (1 - 5/10)."""
    ours = Trainer(config(max_steps=7_000_000, num_envs=2, bc={"steps": 10_000_000}), hand_demos)
    theirs = Trainer(
        config(
            max_steps=7_000_000, num_envs=2, bc={"steps": 10_000_000, "learning_rate_schedule": "mlagents"}
        ),
        hand_demos,
    )
    for trainer in (ours, theirs):
        trainer.state.steps = 5_000_000
    ppo_lr = decayed(1e-4, 1e-10, 5_000_000, 7_000_000, "linear")
    assert ours.bc_learning_rate(ppo_lr) == pytest.approx(1e-4 * (2 / 7) * 0.05)
    assert theirs.bc_learning_rate(ppo_lr) == pytest.approx((1e-5 - 1e-10) * 0.5 + 1e-10)
    theirs.config.bc.steps = 0  # over the run's 7M steps (ML-Agents would keep a constant rate)
    assert theirs.bc_learning_rate(ppo_lr) == pytest.approx((1e-5 - 1e-10) * (2 / 7) + 1e-10)
    ours.close()
    theirs.close()


def _two_branch_net() -> PolicyNet:
    net = PolicyNet(2, (2, 3), NetworkConfig(hidden_units=4, num_layers=1, lstm=False), 1)
    with torch.no_grad():
        net.policy_head.weight.zero_()
        net.policy_head.bias.copy_(
            torch.tensor([0.0, math.log(3), 0.0, 0.0, 0.0])
        )  # p = (1/4, 3/4) and (1/3, 1/3, 1/3)
    return net


def test_bc_loss_summed_or_averaged_over_branches_by_hand():
    """Expert actions (0, 2): cross-entropies ln 4 and ln 3; summed ln 12, ML-Agents' mean ln 12 / 2."""
    net = _two_branch_net()
    obs, actions, mask = torch.zeros(1, 1, 2), torch.tensor([[[0, 2]]]), torch.ones(1, 1, dtype=torch.bool)
    assert bc_loss(net, obs, actions, mask)[0].item() == pytest.approx(math.log(12))
    assert bc_loss(net, obs, actions, mask, "mean")[0].item() == pytest.approx(math.log(12) / 2)


def test_bc_never_moves_the_value_head(hand_demos):
    """ML-Agents' BC optimises the actor only; the value head (and a separate critic) gets no BC gradient,
    so BC over all parameters already leaves it alone."""
    for critic in ("shared", "separate"):
        trainer = Trainer(config(num_envs=2, network={"critic": critic}), hand_demos)
        critic_part = [
            *trainer.net.value_head.parameters(),
            *(trainer.net.critic_body.parameters() if trainer.net.critic_body else ()),
            *(trainer.net.critic_lstm.parameters() if trainer.net.critic_lstm else ()),
        ]
        critic_before = [p.clone() for p in critic_part]
        body_before = [p.clone() for p in trainer.net.body.parameters()]
        bc_epochs(trainer.net, trainer.bc_optimizer, trainer.bc_demos, 1, 4, trainer.generator)
        assert all(torch.equal(a, b) for a, b in zip(critic_before, critic_part)), critic
        assert not all(torch.equal(a, b) for a, b in zip(body_before, trainer.net.body.parameters()))
        trainer.close()


# ------------------------------------------------------------- 7. gradient clipping
@pytest.mark.parametrize("norm, clipped", [(0.5, True), (0.0, False)])
def test_gradient_clipping_can_be_turned_off(hand_demos, monkeypatch, norm, clipped):
    calls = []
    clip = torch.nn.utils.clip_grad_norm_
    monkeypatch.setattr(
        torch.nn.utils, "clip_grad_norm_", lambda params, value: (calls.append(value), clip(params, value))[1]
    )
    trainer = Trainer(config(algorithm="ppo", ppo={"max_grad_norm": norm}), None, env=TwoBranchEnv())
    trainer.update()
    assert bool(calls) == clipped and all(c == norm for c in calls)
    trainer.close()
    calls.clear()
    net = PolicyNet(38, (3,) * 8, NetworkConfig(lstm=False, hidden_units=8, num_layers=1), 1)
    bc_epochs(
        net,
        torch.optim.Adam(net.parameters()),
        hand_demos.decisions(),
        1,
        512,
        torch.Generator().manual_seed(0),
        512,
        norm,
    )
    assert bool(calls) == clipped  # BC's step likewise


# ------------------------------------------------------------ 5. gradient penalty
def _one_layer_discriminator() -> Discriminator:
    disc = Discriminator(2, (3,), 4, use_actions=False)
    disc.net = nn.Linear(2, 1)
    with torch.no_grad():
        disc.net.weight.copy_(torch.tensor([[3.0, 4.0]]))
        disc.net.bias.zero_()
    return disc


def test_gradient_penalty_on_a_one_layer_discriminator_by_hand():
    """f = w.x with w = (3, 4): |grad logit| = 5 everywhere, penalty (5 - 1)^2 = 16. On the sigmoid (ML-Agents) at x = 0:
    |grad| = sigma'(0) |w| = 5 / 4, penalty (1.25 - 1)^2 = 0.0625."""
    disc = _one_layer_discriminator()
    gen = torch.Generator().manual_seed(0)
    policy, expert = torch.randn(6, 2, generator=gen), torch.randn(6, 2, generator=gen)
    assert gradient_penalty(disc, policy, expert, gen).item() == pytest.approx(16.0)
    assert gradient_penalty(disc, policy, expert, gen, interpolation="per_element").item() == pytest.approx(
        16.0
    )
    zero = torch.zeros(6, 2)
    assert gradient_penalty(disc, zero, zero, gen, on="sigmoid").item() == pytest.approx(0.0625, rel=1e-5)
    assert gradient_penalty(
        disc, zero, zero, gen, on="sigmoid", interpolation="per_element"
    ).item() == pytest.approx(0.0625, rel=1e-5)


def test_per_element_interpolation_draws_one_alpha_per_input():
    """One alpha per element (ML-Agents' torch.rand(input.shape)) puts a mixed point off the segment between the two."""
    disc = _one_layer_discriminator()
    seen = []
    disc.forward = lambda x: (seen.append(x.detach().clone()), nn.Linear.forward(disc.net, x).squeeze(-1))[1]
    policy, expert = torch.zeros(200, 2), torch.ones(200, 2)
    gradient_penalty(disc, policy, expert, torch.Generator().manual_seed(0), interpolation="per_sample")
    gradient_penalty(disc, policy, expert, torch.Generator().manual_seed(0), interpolation="per_element")
    per_sample, per_element = seen
    assert torch.equal(per_sample[:, 0], per_sample[:, 1])  # on the diagonal: one alpha for both coordinates
    assert (
        per_element[:, 0] - per_element[:, 1]
    ).abs().mean() > 0.2  # E|a - b| = 1/3 for independent uniforms


# ---------------------------------------------------------------------- VAIL
def test_vail_kl_is_the_two_codes_gaussian_kls_by_hand():
    """sigma = (1, 2), expert mean (1, 0), policy mean (0, 2): KL(N(mu, s^2) || N(0, 1)) = 0.5 sum(mu^2 + s^2 - 1 - ln s^2)
    is 0.5 (1 + 3 - ln 4) = 1.3069 for the expert and 0.5 (4 + 3 - ln 4) = 2.8069 for the policy: 4.1137 together."""
    sigma = torch.tensor([1.0, 2.0])
    kl = vail_kl(sigma, torch.tensor([[0.0, 2.0]]), torch.tensor([[1.0, 0.0]]))
    assert kl.item() == pytest.approx(0.5 * (1 + 3 - math.log(4)) + 0.5 * (4 + 3 - math.log(4)), rel=1e-6)
    normal = torch.distributions.Normal
    both = sum(
        torch.distributions.kl_divergence(normal(torch.tensor(mean), sigma), normal(0.0, 1.0)).sum()
        for mean in ([0.0, 2.0], [1.0, 0.0])
    )
    assert kl.item() == pytest.approx(both.item(), rel=1e-6)


def test_vail_discriminator_step_and_its_dual_weight():
    """beta starts at 0, so the KL term weighs nothing in the first step, and beta takes one dual step:
    max(0, 0.0005 (KL - 0.5)). ML-Agents' initialisation gives z's mean a gain of 0.1, so a fresh code carries
    less than 0.5 nats and beta stays 0; a code ten times larger carries more and beta grows.
    The reward reads z's mean (no noise: the same twice), training a sampled z."""
    for gain, grows in ((1.0, False), (10.0, True)):
        torch.manual_seed(0)
        disc = Discriminator(5, (3, 3), 16, use_actions=True, init="mlagents", use_vail=True)
        assert (
            disc.net[-1].out_features == VAIL_CODE and disc.estimator is not None and disc.beta.item() == 0.0
        )
        assert {"z_sigma", "estimator.weight", "beta"} <= set(disc.state_dict())
        with torch.no_grad():
            disc.net[-1].weight.mul_(gain)
        optimizer = torch.optim.Adam(disc.parameters(), lr=1e-3)
        gen = torch.Generator().manual_seed(1)
        obs, actions = torch.randn(32, 5, generator=gen), torch.randint(0, 3, (32, 2), generator=gen)
        x, expert_x = disc.inputs(obs, actions), disc.inputs(obs + 1.0, actions)
        assert torch.equal(disc(x), disc(x)) and not torch.equal(disc(x, gen), disc(x))
        with torch.no_grad():
            expected_kl = vail_kl(disc.z_sigma, disc.net(x), disc.net(expert_x)).item()
        info = gail_update(
            disc, optimizer, obs, actions, obs + 1.0, actions, 10.0, gen, "sigmoid", "per_element"
        )
        assert info["gail/vail_beta"] == 0.0 and info["gail/vail_kl"] == pytest.approx(expected_kl, rel=1e-5)
        assert disc.beta.item() == pytest.approx(max(0.0, VAIL_BETA_STEP * (expected_kl - VAIL_INFORMATION)))
        assert (disc.beta.item() > 0) == grows and (expected_kl > VAIL_INFORMATION) == grows


def test_training_with_vail_logs_its_kl_and_resumes_exactly(hand_demos, tmp_path):
    cfg = config(algorithm="ppo+gail", max_steps=64 * 3, gail={**OURS["gail"], "use_vail": True})
    straight, first = Trainer(cfg, hand_demos), Trainer(cfg, hand_demos)
    for trainer in (straight, first):  # a code that carries more than VAIL's 0.5 nats, so that beta moves
        with torch.no_grad():
            trainer.disc.net[-1].weight.mul_(10.0)
    straight.train(stop_after_updates=2)
    first.train(stop_after_updates=1)
    first.save(tmp_path / "checkpoint.pt")
    resumed = Trainer(cfg, hand_demos)
    resumed.load(tmp_path / "checkpoint.pt")
    resumed.train(stop_after_updates=1)
    assert straight.disc.beta.item() > 0 and torch.equal(straight.disc.beta, resumed.disc.beta)
    for (name, a), b in zip(straight.disc.state_dict().items(), resumed.disc.state_dict().values()):
        assert torch.equal(a, b), name
    row = straight.state.history[-1]
    assert np.isfinite(row["gail/vail_kl"]) and row["gail/vail_kl"] > 0 and "gail/vail_beta" in row
    for trainer in (straight, first, resumed):
        trainer.close()


# ---------------------------------------------------------------- 8. initialisation
def test_mlagents_initialisation():
    torch.manual_seed(0)
    net = PolicyNet(38, (3,) * 8, NetworkConfig(init="mlagents", hidden_units=128), 2)
    H = net.lstm.hidden_size
    for name in ("bias_ih_l0", "bias_hh_l0"):  # forget gate + 1 in both bias vectors, like lstm_layer
        bias = getattr(net.lstm, name)
        assert (
            torch.all(bias[H : 2 * H] == 1.0) and torch.all(bias[:H] == 0) and torch.all(bias[2 * H :] == 0)
        )
    first = net.body[0].weight
    assert first.std().item() == pytest.approx(1 / math.sqrt(38), rel=0.05)  # Kaiming normal, linear gain
    assert net.policy_head.weight.std().item() == pytest.approx(0.1 / math.sqrt(H), rel=0.1)
    bound = math.sqrt(6 / (H + 1))  # Xavier uniform of a (1, H) value head
    assert (
        net.value_head.weight.abs().max().item() <= bound
        and net.value_head.weight.abs().max().item() > 0.8 * bound
    )
    assert torch.all(net.policy_head.bias == 0) and torch.all(net.body[0].bias == 0)
    weights_ih = net.lstm.weight_ih_l0
    assert weights_ih.abs().max().item() <= math.sqrt(6 / (H + 128))  # Xavier uniform per (H, in) gate block
    separate = PolicyNet(38, (3,) * 8, NetworkConfig(init="mlagents", critic="separate"), 2)
    assert torch.all(separate.critic_lstm.bias_hh_l0[H : 2 * H] == 1.0) and torch.all(
        separate.critic_body[0].bias == 0
    )
    disc = Discriminator(38, (3,) * 8, 128, False, init="mlagents")
    assert disc.net[-1].weight.abs().max().item() <= 0.2 * math.sqrt(6 / 129)
    torch.manual_seed(0)
    default = PolicyNet(38, (3,) * 8, NetworkConfig(init="torch"), 2)
    assert not torch.all(default.lstm.bias_ih_l0[H : 2 * H] == 1.0)  # the default stays PyTorch's


# ------------------------------------------------------------------------ config
@pytest.mark.parametrize(
    "changes, key",
    [
        ({"ppo": {"ratio_clip": "branch"}}, "ppo.ratio_clip"),
        ({"ppo": {"schedule": "cosine"}}, "ppo.schedule"),
        ({"ppo": {"max_grad_norm": -1.0}}, "max_grad_norm"),
        ({"bc": {"learning_rate_schedule": "ppo"}}, "bc.learning_rate_schedule"),
        ({"bc": {"loss_reduction": "max"}}, "bc.loss_reduction"),
        ({"gail": {"penalty_on": "input"}}, "gail.penalty_on"),
        ({"gail": {"penalty_interpolation": "per_batch"}}, "gail.penalty_interpolation"),
        ({"network": {"init": "xavier"}}, "network.init"),
        ({"network": {"critic": "own"}}, "network.critic"),
    ],
)
def test_unknown_option_values_are_refused_by_name(changes, key):
    with pytest.raises(ConfigError, match=key):
        config(**changes).validate()


@pytest.mark.parametrize("branches", [(3, 3, 3), (2, 3)])
def test_branch_log_probs_and_entropies_are_each_branchs_categorical(branches):
    net = PolicyNet(4, branches, NetworkConfig(lstm=False), 1)
    logits = torch.randn(5, 7, sum(branches), generator=torch.Generator().manual_seed(1))
    actions = torch.stack([torch.randint(0, n, (5, 7)) for n in branches], -1)
    per_branch, entropy = branch_log_probs_entropy(net, logits, actions)
    for j, part in enumerate(torch.split(logits, list(branches), -1)):
        dist = torch.distributions.Categorical(logits=part)
        torch.testing.assert_close(per_branch[..., j], dist.log_prob(actions[..., j]))
        torch.testing.assert_close(entropy[..., j], dist.entropy())

"""The three learning signals of the paper, each one function: PPO, GAIL, BC.

Tensor shapes: sequences are (P, L, ...) with masks (P, L); the MLP (lift)
policy uses L = 1 (every step its own sequence). Every loss is a mean over
the masked steps.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch
from torch import nn

from vrdemo.policies.buffer import Sequences
from vrdemo.policies.demos import Demos
from vrdemo.policies.networks import Discriminator, PolicyNet, branch_log_probs_entropy

EPS = 1e-7


def masked_mean(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    mask = mask.float()
    return (x * mask).sum() / mask.sum().clamp(min=1.0)


# --------------------------------------------------------------------------- BC
def bc_loss(
    net: PolicyNet, obs: torch.Tensor, actions: torch.Tensor, mask: torch.Tensor, reduction: str = "sum"
) -> tuple[torch.Tensor, torch.Tensor]:
    """Cross-entropy summed (or, `reduction` "mean", as ML-Agents averaged) over branches, and per-branch accuracy.

    obs (E, L, D): whole demonstration episodes from a zero LSTM state, so the
    recurrent policy sees each demonstration as it unfolded.
    """
    logits, _, _ = net(obs)
    loss = torch.zeros(obs.shape[:2])
    correct = torch.zeros(obs.shape[:2])
    for j, part in enumerate(net.split(logits)):
        loss = loss + nn.functional.cross_entropy(
            part.reshape(-1, part.shape[-1]), actions[..., j].reshape(-1), reduction="none"
        ).reshape(obs.shape[:2])
        correct = correct + (part.argmax(-1) == actions[..., j]).float()
    if reduction == "mean":
        loss = loss / len(net.branches)
    return masked_mean(loss, mask), masked_mean(correct / len(net.branches), mask)


def bc_epochs(
    net: PolicyNet,
    optimizer: torch.optim.Optimizer,
    demos: Demos,
    epochs: int,
    episodes_per_batch: int,
    generator: torch.Generator,
    episodes_per_pass: int = 0,
    max_grad_norm: float = 0.5,
    reduction: str = "sum",
) -> float:
    """`epochs` passes over the demonstration episodes (or over `episodes_per_pass` of them, drawn afresh
    each pass, when that is positive); the last pass's mean loss. `max_grad_norm` 0: no clipping (ML-Agents)."""
    mean = 0.0
    count = min(episodes_per_pass, demos.episodes) if episodes_per_pass > 0 else demos.episodes
    for _ in range(epochs):
        order = torch.randperm(demos.episodes, generator=generator)[:count]
        losses = []
        for start in range(0, count, episodes_per_batch):
            idx = order[start : start + episodes_per_batch]
            loss, _ = bc_loss(net, demos.obs[idx], demos.actions[idx], demos.mask[idx], reduction)
            optimizer.zero_grad()
            loss.backward()
            if max_grad_norm > 0:
                nn.utils.clip_grad_norm_(net.parameters(), max_grad_norm)
            optimizer.step()
            losses.append(loss.item())
        mean = float(np.mean(losses))
    return mean


# ------------------------------------------------------------------------- GAIL
VAIL_INFORMATION = 0.5  # the KL (nats) VAIL's beta holds the code to: ML-Agents' mutual_information
VAIL_BETA_STEP = 0.0005  # beta's dual ascent step per discriminator step: ML-Agents' alpha


def vail_kl(sigma: torch.Tensor, policy_mean: torch.Tensor, expert_mean: torch.Tensor) -> torch.Tensor:
    """KL(N(mu, sigma^2) || N(0, 1)) of the policy's and the expert's codes, summed over z and the two, averaged
    over the minibatch (as ML-Agents: one sigma for every input)."""
    variance = sigma**2
    per_input = 1 + variance.log() - 0.5 * expert_mean**2 - 0.5 * policy_mean**2 - variance
    return -per_input.sum(-1).mean()


def gail_reward(
    disc: Discriminator, obs: torch.Tensor, actions: torch.Tensor | None, strength: float
) -> torch.Tensor:
    """strength * -log(1 - D(s)), D the probability that s came from the expert."""
    with torch.no_grad():
        d = torch.sigmoid(disc(disc.inputs(obs, actions)))
    return -torch.log(1.0 - d + EPS) * strength


def gradient_penalty(
    disc: Discriminator,
    policy_in: torch.Tensor,
    expert_in: torch.Tensor,
    generator: torch.Generator,
    on: str = "logit",
    interpolation: str = "per_sample",
) -> torch.Tensor:
    """mean((|grad_x f(x)| - 1)^2) at x = alpha * expert + (1 - alpha) * policy, f the logit or (ML-Agents) sigmoid(logit);
    alpha one per sample or (ML-Agents) one per element."""
    alpha = torch.rand(
        policy_in.shape if interpolation == "per_element" else (policy_in.shape[0], 1), generator=generator
    )
    mixed = (alpha * expert_in + (1 - alpha) * policy_in).requires_grad_(True)
    # VAIL: through a sampled code, as D trains
    logit = disc(mixed, generator) if disc.use_vail else disc(mixed)
    out = logit if on == "logit" else torch.sigmoid(logit)
    grad = torch.autograd.grad(out.sum(), mixed, create_graph=True)[0]
    return ((torch.sqrt((grad**2).sum(-1) + EPS) - 1) ** 2).mean()


def gail_update(
    disc: Discriminator,
    optimizer: torch.optim.Optimizer,
    policy_obs: torch.Tensor,
    policy_actions: torch.Tensor,
    expert_obs: torch.Tensor,
    expert_actions: torch.Tensor,
    penalty: float,
    generator: torch.Generator,
    penalty_on: str = "logit",
    penalty_interpolation: str = "per_sample",
) -> dict:
    """One discriminator step: binary cross-entropy (expert 1, policy 0) + gradient penalty (+ with VAIL the
    bottleneck's beta x (KL - VAIL_INFORMATION), then beta's dual step)."""
    policy_in = disc.inputs(policy_obs, policy_actions)
    expert_in = disc.inputs(expert_obs, expert_actions)
    policy_code, expert_code = disc.net(policy_in), disc.net(expert_in)
    noise = generator if disc.use_vail else None
    d_policy = torch.sigmoid(disc.logit(policy_code, noise))
    d_expert = torch.sigmoid(disc.logit(expert_code, noise))
    loss = -(torch.log(d_expert + EPS) + torch.log(1.0 - d_policy + EPS)).mean()
    total = loss + penalty * gradient_penalty(
        disc, policy_in, expert_in, generator, penalty_on, penalty_interpolation
    )
    vail = {}
    if disc.use_vail:
        kl = vail_kl(disc.z_sigma, policy_code, expert_code)
        total = total + disc.beta * (kl - VAIL_INFORMATION)
        vail = {"gail/vail_kl": kl.item(), "gail/vail_beta": disc.beta.item()}
    optimizer.zero_grad()
    total.backward()
    optimizer.step()
    with torch.no_grad():
        if disc.use_vail:
            disc.beta.copy_(torch.clamp(disc.beta + VAIL_BETA_STEP * (kl - VAIL_INFORMATION), min=0.0))
        expert_right, policy_right = (d_expert > 0.5).float().mean(), (d_policy < 0.5).float().mean()
    return {
        **vail,
        "gail/loss": loss.item(),
        "gail/accuracy": (0.5 * (expert_right + policy_right)).item(),
        "gail/accuracy_expert": expert_right.item(),
        "gail/accuracy_policy": policy_right.item(),
        "gail/expert_d": d_expert.mean().item(),
        "gail/policy_d": d_policy.mean().item(),
    }


# -------------------------------------------------------------------------- PPO
def clipped_surrogate(log_ratio: torch.Tensor, advantages: torch.Tensor, epsilon: float) -> torch.Tensor:
    """PPO's min(r A, clip(r, 1 - eps, 1 + eps) A), r = exp(log_ratio), elementwise."""
    ratio = torch.exp(log_ratio)
    return torch.min(ratio * advantages, torch.clamp(ratio, 1 - epsilon, 1 + epsilon) * advantages)


class PolicyTerms(NamedTuple):
    """The policy loss's intermediate tensors, detached, for the diagnostics (vrdemo/policies/diagnostics.py)."""

    branch_entropy: torch.Tensor  # (P, L, B)
    logp: torch.Tensor  # (P, L) under the current parameters
    old_logp: torch.Tensor  # (P, L) when the rollout sampled
    policy_mask: torch.Tensor
    branch_log_ratio: torch.Tensor | None = None  # (P, L, B) with ratio_clip per_branch


class ValueTerms(NamedTuple):
    value_losses: torch.Tensor  # (P, L, S) clipped value loss per signal, detached
    value_mask: torch.Tensor


def minibatch_inputs(batch: Sequences, index: np.ndarray) -> tuple[torch.Tensor, tuple | None]:
    """The minibatch's observations (P, L, D) and, for a recurrent policy, the memories its sequences start from."""
    obs = torch.from_numpy(batch.obs[index])
    if batch.h0 is None:
        return obs, None
    assert batch.c0 is not None
    return obs, (torch.from_numpy(batch.h0[index])[None], torch.from_numpy(batch.c0[index])[None])


def policy_loss(
    net: PolicyNet,
    batch: Sequences,
    index: np.ndarray,
    logits: torch.Tensor,
    epsilon: float,
    beta: float,
    ratio_clip: str = "joint",
) -> tuple[torch.Tensor, dict, PolicyTerms]:
    """Clipped surrogate - beta * entropy, from the minibatch's logits (P, L, A).

    `ratio_clip` "joint": one ratio pi(a|s) / pi_old(a|s) over all branches; "per_branch" (ML-Agents): one
    ratio per branch, each clipped, the surrogate averaged over the branches."""
    actions = torch.from_numpy(batch.actions[index])
    per_branch, branch_entropy = branch_log_probs_entropy(net, logits, actions)  # one log-softmax for both
    logp, entropy = per_branch.sum(-1), branch_entropy.sum(-1)
    policy_mask = torch.from_numpy(batch.policy_mask[index])
    advantages = torch.from_numpy(batch.advantages[index])
    old_logp = torch.from_numpy(batch.logp[index])
    log_ratio = None
    if ratio_clip == "per_branch":
        assert batch.logp_branches is not None, "a per-branch ratio needs the rollout's per-branch log-probs"
        log_ratio = per_branch - torch.from_numpy(batch.logp_branches[index])
        surrogate = clipped_surrogate(log_ratio, advantages[..., None], epsilon).mean(-1)
    else:
        surrogate = clipped_surrogate(logp - old_logp, advantages, epsilon)
    surrogate_loss = -masked_mean(surrogate, policy_mask)
    entropy_mean = masked_mean(entropy, policy_mask)
    terms = PolicyTerms(
        branch_entropy.detach(),
        logp.detach(),
        old_logp,
        policy_mask,
        None if log_ratio is None else log_ratio.detach(),
    )
    info = {"loss/policy": surrogate_loss.item(), "policy/entropy": entropy_mean.item()}
    return surrogate_loss - beta * entropy_mean, info, terms


def value_loss(
    batch: Sequences, index: np.ndarray, values: torch.Tensor, epsilon: float
) -> tuple[torch.Tensor, dict, ValueTerms]:
    """0.5 x the clipped value loss, averaged over the signals, from the minibatch's values (P, L, S)."""
    value_mask = torch.from_numpy(batch.value_mask[index])
    old_values = torch.from_numpy(batch.values[index])
    returns = torch.from_numpy(batch.returns[index])
    clipped = old_values + torch.clamp(values - old_values, -epsilon, epsilon)
    value_losses = torch.max((returns - values) ** 2, (returns - clipped) ** 2)
    loss = masked_mean(value_losses.mean(-1), value_mask)
    return 0.5 * loss, {"loss/value": loss.item()}, ValueTerms(value_losses.detach(), value_mask)


def ppo_loss(
    net: PolicyNet,
    batch: Sequences,
    index: np.ndarray,
    epsilon: float,
    beta: float,
    ratio_clip: str = "joint",
) -> tuple[torch.Tensor, dict, PolicyTerms, ValueTerms]:
    """PPO's whole loss from one forward pass: the policy loss + the value loss (see both)."""
    obs, state = minibatch_inputs(batch, index)
    logits, values, _ = net(obs, state)
    actor, actor_info, policy_terms = policy_loss(net, batch, index, logits, epsilon, beta, ratio_clip)
    critic, critic_info, value_terms = value_loss(batch, index, values, epsilon)
    return actor + critic, {**actor_info, **critic_info}, policy_terms, value_terms


def actor_loss(
    net: PolicyNet,
    batch: Sequences,
    index: np.ndarray,
    epsilon: float,
    beta: float,
    ratio_clip: str = "joint",
) -> tuple[torch.Tensor, dict, PolicyTerms]:
    """The policy loss through a separate critic's actor alone: its gradients are those of `ppo_loss`."""
    obs, state = minibatch_inputs(batch, index)
    actor_state = None if state is None else net.halves(state)[0]
    logits, _ = net.actor(obs, actor_state)
    return policy_loss(net, batch, index, logits, epsilon, beta, ratio_clip)


def critic_loss(
    net: PolicyNet, batch: Sequences, index: np.ndarray, epsilon: float
) -> tuple[torch.Tensor, dict, ValueTerms]:
    """The value loss through a separate critic alone: its gradients are those of `ppo_loss`."""
    obs, state = minibatch_inputs(batch, index)
    critic_state = None if state is None else net.halves(state)[1]
    values, _ = net.critic(obs, critic_state)
    return value_loss(batch, index, values, epsilon)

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
from vrdemo.policies.networks import Discriminator, PolicyNet, log_prob_entropy

EPS = 1e-7


def masked_mean(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    mask = mask.float()
    return (x * mask).sum() / mask.sum().clamp(min=1.0)


# --------------------------------------------------------------------------- BC
def bc_loss(net: PolicyNet, obs: torch.Tensor, actions: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Cross-entropy summed over branches (ML-Agents' BC), and per-branch accuracy.

    obs (E, L, D): whole demonstration episodes from a zero LSTM state, so the
    recurrent policy sees each demonstration as it unfolded.
    """
    logits, _, _ = net(obs)
    loss = torch.zeros(obs.shape[:2])
    correct = torch.zeros(obs.shape[:2])
    for j, part in enumerate(net.split(logits)):
        loss = loss + nn.functional.cross_entropy(part.reshape(-1, part.shape[-1]), actions[..., j].reshape(-1), reduction="none").reshape(obs.shape[:2])
        correct = correct + (part.argmax(-1) == actions[..., j]).float()
    return masked_mean(loss, mask), masked_mean(correct / len(net.branches), mask)


def bc_epochs(net: PolicyNet, optimizer: torch.optim.Optimizer, demos: Demos, epochs: int, episodes_per_batch: int,
              generator: torch.Generator, episodes_per_pass: int = 0) -> float:
    """`epochs` passes over the demonstration episodes (or over `episodes_per_pass` of them, drawn afresh
    each pass, when that is positive); the last pass's mean loss."""
    mean = 0.0
    count = min(episodes_per_pass, demos.episodes) if episodes_per_pass > 0 else demos.episodes
    for _ in range(epochs):
        order = torch.randperm(demos.episodes, generator=generator)[:count]
        losses = []
        for start in range(0, count, episodes_per_batch):
            idx = order[start : start + episodes_per_batch]
            loss, _ = bc_loss(net, demos.obs[idx], demos.actions[idx], demos.mask[idx])
            optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(net.parameters(), 0.5)
            optimizer.step()
            losses.append(loss.item())
        mean = float(np.mean(losses))
    return mean


# ------------------------------------------------------------------------- GAIL
def gail_reward(disc: Discriminator, obs: torch.Tensor, actions: torch.Tensor | None, strength: float) -> torch.Tensor:
    """strength * -log(1 - D(s)), D the probability that s came from the expert."""
    with torch.no_grad():
        d = torch.sigmoid(disc(disc.inputs(obs, actions)))
    return -torch.log(1.0 - d + EPS) * strength


def gail_update(disc: Discriminator, optimizer: torch.optim.Optimizer, policy_obs: torch.Tensor, policy_actions: torch.Tensor,
                expert_obs: torch.Tensor, expert_actions: torch.Tensor, penalty: float, generator: torch.Generator) -> dict:
    """One discriminator step: binary cross-entropy (expert 1, policy 0) + gradient penalty."""
    policy_in = disc.inputs(policy_obs, policy_actions)
    expert_in = disc.inputs(expert_obs, expert_actions)
    d_policy = torch.sigmoid(disc(policy_in))
    d_expert = torch.sigmoid(disc(expert_in))
    loss = -(torch.log(d_expert + EPS) + torch.log(1.0 - d_policy + EPS)).mean()
    # ML-Agents' penalty: interpolate expert and policy inputs, push |grad D| towards 1.
    alpha = torch.rand(policy_in.shape[0], 1, generator=generator)
    mixed = (alpha * expert_in + (1 - alpha) * policy_in).requires_grad_(True)
    grad = torch.autograd.grad(disc(mixed).sum(), mixed, create_graph=True)[0]
    gradient_penalty = ((torch.sqrt((grad**2).sum(-1) + EPS) - 1) ** 2).mean()
    total = loss + penalty * gradient_penalty
    optimizer.zero_grad()
    total.backward()
    optimizer.step()
    with torch.no_grad():
        expert_right, policy_right = (d_expert > 0.5).float().mean(), (d_policy < 0.5).float().mean()
    return {"gail/loss": loss.item(), "gail/accuracy": (0.5 * (expert_right + policy_right)).item(), "gail/accuracy_expert": expert_right.item(),
            "gail/accuracy_policy": policy_right.item(), "gail/expert_d": d_expert.mean().item(), "gail/policy_d": d_policy.mean().item()}


# -------------------------------------------------------------------------- PPO
class PPOTerms(NamedTuple):
    """The loss's intermediate tensors, detached, for the diagnostics (vrdemo/policies/diagnostics.py)."""

    logits: torch.Tensor  # (P, L, A)
    logp: torch.Tensor  # (P, L) under the current parameters
    old_logp: torch.Tensor  # (P, L) when the rollout sampled
    policy_mask: torch.Tensor
    value_losses: torch.Tensor  # (P, L, S) clipped value loss per signal
    value_mask: torch.Tensor


def ppo_loss(net: PolicyNet, batch: Sequences, index: np.ndarray, epsilon: float, beta: float) -> tuple[torch.Tensor, dict, PPOTerms]:
    """Clipped surrogate + clipped value loss per signal (averaged) - beta * entropy."""
    obs = torch.from_numpy(batch.obs[index])
    state = None
    if batch.h0 is not None:
        state = (torch.from_numpy(batch.h0[index])[None], torch.from_numpy(batch.c0[index])[None])
    logits, values, _ = net(obs, state)
    actions = torch.from_numpy(batch.actions[index])
    logp, entropy = log_prob_entropy(net, logits, actions)
    policy_mask = torch.from_numpy(batch.policy_mask[index])
    value_mask = torch.from_numpy(batch.value_mask[index])
    advantages = torch.from_numpy(batch.advantages[index])
    old_logp = torch.from_numpy(batch.logp[index])
    ratio = torch.exp(logp - old_logp)
    surrogate = torch.min(ratio * advantages, torch.clamp(ratio, 1 - epsilon, 1 + epsilon) * advantages)
    policy_loss = -masked_mean(surrogate, policy_mask)
    old_values = torch.from_numpy(batch.values[index])
    returns = torch.from_numpy(batch.returns[index])
    clipped = old_values + torch.clamp(values - old_values, -epsilon, epsilon)
    value_losses = torch.max((returns - values) ** 2, (returns - clipped) ** 2)
    value_loss = masked_mean(value_losses.mean(-1), value_mask)  # averaged over signals
    entropy_mean = masked_mean(entropy, policy_mask)
    loss = policy_loss + 0.5 * value_loss - beta * entropy_mean
    terms = PPOTerms(logits.detach(), logp.detach(), old_logp, policy_mask, value_losses.detach(), value_mask)
    return loss, {"loss/policy": policy_loss.item(), "loss/value": value_loss.item(), "policy/entropy": entropy_mean.item()}, terms

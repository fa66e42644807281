"""What an update did, for reading a run that does not learn (docs/training.md, "Diagnostics").

Per PPO minibatch (`policy_step`, `value_step`): CleanRL's approximate KL, the mean of
(r - 1) - log r over the decisions (>= 0, 0 when the policy did not move); the
clip fraction, the share of decisions whose joint ratio left [1 - eps, 1 + eps]
(with ppo.ratio_clip per_branch also the share of branch ratios that did);
the entropy of each action branch; the clipped value loss of each reward signal.
Per update buffer (`buffer_stats`): explained variance of each signal's value
estimate, 1 - Var(G - V) / Var(G) over the experiences (1 is perfect, 0 no
better than a constant, negative worse), and the mean and spread of each
signal's advantage G - V before the signals are averaged and normalised.

Every function reads tensors the update already computed, under no_grad, draws
no random numbers and writes no parameter: a run with diagnostics is
bit-identical to one without (tests/test_training.py).
"""

from __future__ import annotations

import numpy as np
import torch

from vrdemo.policies.buffer import Sequences
from vrdemo.policies.config import TrainConfig

SIGNALS = ("extrinsic", "gail")  # reward signals in their value-head order


@torch.no_grad()
def policy_step(
    branch_entropy: torch.Tensor,
    logp: torch.Tensor,
    old_logp: torch.Tensor,
    policy_mask: torch.Tensor,
    branch_log_ratio: torch.Tensor | None,
    epsilon: float,
    branches: tuple[int, ...],
) -> dict:
    """branch_entropy (P, L, B); logp, old_logp, policy_mask (P, L); branch_log_ratio (P, L, B) when the ratio is
    clipped per branch (ppo.ratio_clip), else None (the fields of algorithms.PolicyTerms).

    Everything per decision is stacked into one (P, L, K) tensor and averaged at once: this runs on every
    minibatch, so it costs a handful of tensor operations, not one per number."""
    log_ratio = logp - old_logp
    ratio = torch.exp(log_ratio)
    columns = [
        ((ratio - 1) - log_ratio)[..., None],
        ((ratio - 1).abs() > epsilon).float()[..., None],
        branch_entropy,
    ]
    names = ["policy/approx_kl", "policy/clip_fraction"] + [
        f"policy/entropy_branch{j}" for j in range(len(branches))
    ]
    if branch_log_ratio is not None:
        columns.append(((torch.exp(branch_log_ratio) - 1).abs() > epsilon).float().mean(-1, keepdim=True))
        names.append("policy/clip_fraction_per_branch")
    return dict(zip(names, _masked_means(torch.cat(columns, -1), policy_mask)))


@torch.no_grad()
def value_step(value_losses: torch.Tensor, value_mask: torch.Tensor) -> dict:
    """The clipped value loss of each reward signal: value_losses (P, L, S) before the mean over signals."""
    return dict(
        zip(
            [f"value/loss_{SIGNALS[s]}" for s in range(value_losses.shape[-1])],
            _masked_means(value_losses, value_mask),
        )
    )


def _masked_means(x: torch.Tensor, mask: torch.Tensor) -> list[float]:
    """Mean of each last-axis column of x (P, L, K) over the steps where mask (P, L) holds."""
    mask = mask.float()
    return ((x * mask[..., None]).sum((0, 1)) / mask.sum().clamp(min=1.0)).tolist()


def buffer_stats(batch: Sequences) -> dict:
    """Explained variance and advantage mean/std per signal over the update's experiences."""
    valid = batch.value_mask
    returns, values = (
        batch.returns[valid].astype(np.float64),
        batch.values[valid].astype(np.float64),
    )  # (n, S)
    row = {}
    for s in range(returns.shape[-1]):
        spread = returns[:, s].var()
        # Constant returns (no reward seen yet) explain nothing either way: report 0, not NaN.
        row[f"value/explained_variance_{SIGNALS[s]}"] = (
            float(1.0 - (returns[:, s] - values[:, s]).var() / spread) if spread > 0 else 0.0
        )
        advantage = returns[:, s] - values[:, s]
        row[f"advantage/mean_{SIGNALS[s]}"] = float(advantage.mean())
        row[f"advantage/std_{SIGNALS[s]}"] = float(advantage.std())
    return row


def advice(config: TrainConfig, history: list[dict], success: float) -> list[str]:
    """What to try after a run that did not learn, read from its last updates (docs/training.md, "Diagnostics").

    The one case measured so far: PPO + GAIL without BC that never succeeds while its discriminator, on states
    alone, tells the policy's frames apart (docs/results.md: the human-like samples, 0.0% with every seed;
    with the actions in D's input, 66.8%)."""
    if not history or success >= 0.05 or not config.uses_gail or config.uses_bc or config.gail.use_actions:
        return []
    last = history[-min(5, len(history)) :]
    told_apart = float(np.mean([row.get("gail/accuracy_policy", 0.0) for row in last]))
    if told_apart < 0.9:
        return []
    return [
        f"PPO + GAIL found no success and its discriminator still tells {told_apart:.0%} of the policy's frames "
        "from the demonstrations': on states alone it can win by what a policy cannot copy step by step (an "
        "operator's timing). Try `--set gail.use_actions=true` (D reads the actions too; 0.0% -> 66.8% on the "
        "human-like samples, docs/results.md), or BC (`--algorithm ppo+gail+bc`)."
    ]

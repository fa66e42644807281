"""Rollout storage, GAE per reward signal, and training sequences.

A rollout is `time_horizon` steps of all N slots: arrays (T, N, ...). At the
horizon the trajectory is cut and bootstrapped with the value of the next
observation (ML-Agents' time_horizon). Advantages are computed per reward
signal with its own gamma, then averaged over signals (ML-Agents), and
normalised over the update buffer.

Macro steps (lift stage): a step whose observation is not an agent decision
(`control` False: the skill, lift and force test run) gets gamma = lambda = 1,
so the time inside one activation is not discounted, and it is left out of the
policy, entropy and BC losses; its value is still learned.

Sequences for the LSTM: each slot's column is cut at episode ends into pieces;
each piece is a sequence padded to T with a mask, starting from the LSTM state
the rollout had at its first step (zeros at an episode's start), so no
sequence crosses an episode boundary.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Rollout:
    obs: np.ndarray  # (T, N, D) float32
    actions: np.ndarray  # (T, N, B) int64
    logp: np.ndarray  # (T, N)
    values: np.ndarray  # (T, N, S) value estimates per signal
    rewards: np.ndarray  # (T, N, S) reward per signal (extrinsic, then GAIL)
    dones: np.ndarray  # (T, N) episode ended after this step
    control: np.ndarray  # (T, N) this step's observation was an agent decision
    next_values: np.ndarray  # (N, S) value of the observation after the last step
    start_h: np.ndarray | None  # (N, H) LSTM state at the rollout's first step
    start_c: np.ndarray | None
    # (T, N, B) per-branch log-probabilities (ppo.ratio_clip: per_branch)
    logp_branches: np.ndarray | None = None
    # (T, N, S) value to bootstrap an episode that ended after step t with (0: terminal)
    end_values: np.ndarray | None = None


def gae(rollout: Rollout, gammas: list[float], lambd: float) -> tuple[np.ndarray, np.ndarray]:
    """Returns (T, N, S) and advantages (T, N, S) with per-step gamma and lambda."""
    T, N, S = rollout.values.shape
    returns = np.zeros((T, N, S), np.float32)
    advantages = np.zeros((T, N, S), np.float32)
    control = rollout.control.astype(np.float32)
    for s, gamma in enumerate(gammas):
        step_gamma = np.where(control > 0, gamma, 1.0)  # inside a macro step nothing is discounted
        step_lambda = np.where(control > 0, lambd, 1.0)
        last = np.zeros(N, np.float32)
        next_value = rollout.next_values[:, s]
        for t in reversed(range(T)):
            ended = rollout.dones[t]
            # By default every episode end is terminal: the hand stage ends with its force test, and
            # the lift's n_pos timeout ends it unrewarded, with no reward left to come. `end_values`
            # (ppo.bootstrap_truncated, gail.terminal_at_end false) bootstraps chosen ends instead.
            bootstrap = np.where(
                ended, 0.0 if rollout.end_values is None else rollout.end_values[t, :, s], next_value
            )
            delta = rollout.rewards[t, :, s] + step_gamma[t] * bootstrap - rollout.values[t, :, s]
            last = delta + step_gamma[t] * step_lambda[t] * np.where(ended, 0.0, last)
            advantages[t, :, s] = last
            returns[t, :, s] = last + rollout.values[t, :, s]
            next_value = rollout.values[t, :, s]
    return returns, advantages


@dataclass
class Sequences:
    """Padded training sequences: every array (P, L, ...) with mask (P, L)."""

    obs: np.ndarray
    actions: np.ndarray
    logp: np.ndarray
    values: np.ndarray
    returns: np.ndarray
    advantages: np.ndarray  # (P, L) averaged over signals
    policy_mask: np.ndarray  # (P, L) counts in the policy losses (a decision, not padding)
    value_mask: np.ndarray  # (P, L) not padding
    h0: np.ndarray | None  # (P, H)
    c0: np.ndarray | None
    logp_branches: np.ndarray | None = None  # (P, L, B), with ppo.ratio_clip: per_branch

    @property
    def steps(self) -> int:
        return int(self.value_mask.sum())


def to_sequences(rollout: Rollout, returns: np.ndarray, advantages: np.ndarray) -> Sequences:
    """Cut each slot's column at episode ends; pad every piece to T."""
    T, N = rollout.dones.shape
    pieces = []
    for i in range(N):
        start = 0
        for t in range(T):
            if rollout.dones[t, i] or t == T - 1:
                pieces.append((i, start, t + 1))
                start = t + 1
    P = len(pieces)
    adv = advantages.mean(axis=2)

    def pad(source: np.ndarray, fill=0) -> np.ndarray:
        out = np.full((P, T) + source.shape[2:], fill, dtype=source.dtype)
        for p, (i, a, b) in enumerate(pieces):
            out[p, : b - a] = source[a:b, i]
        return out

    mask = np.zeros((P, T), bool)
    for p, (i, a, b) in enumerate(pieces):
        mask[p, : b - a] = True
    h0 = c0 = None
    if rollout.start_h is not None:
        assert rollout.start_c is not None  # a recurrent rollout stores both halves of the state
        h0 = np.zeros((P, rollout.start_h.shape[1]), np.float32)
        c0 = np.zeros_like(h0)
        for p, (i, a, b) in enumerate(pieces):
            if a == 0:  # continues the episode that was running when the rollout began
                h0[p], c0[p] = rollout.start_h[i], rollout.start_c[i]
    return Sequences(
        obs=pad(rollout.obs),
        actions=pad(rollout.actions),
        logp=pad(rollout.logp.astype(np.float32)),
        values=pad(rollout.values),
        returns=pad(returns),
        advantages=pad(adv),
        policy_mask=pad(rollout.control) & mask,
        value_mask=mask,
        h0=h0,
        c0=c0,
        logp_branches=None if rollout.logp_branches is None else pad(rollout.logp_branches),
    )


def concat(parts: list[Sequences]) -> Sequences:
    def cat(name):
        values = [getattr(p, name) for p in parts]
        return None if values[0] is None else np.concatenate(values)

    return Sequences(*[cat(f) for f in Sequences.__dataclass_fields__])

"""Demonstrations from a stage's LeRobot dataset, as tensors for BC and GAIL."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from vrdemo.config import ConfigError
from vrdemo.dataset.loading import open_dataset, stage_frames
from vrdemo.envs import stages


@dataclass
class Demos:
    obs: torch.Tensor  # (E, L, D) episodes padded to the longest
    actions: torch.Tensor  # (E, L, B)
    mask: torch.Tensor  # (E, L) a real agent decision (not padding, not a skill step)
    source: str  # dataset path
    fingerprint: str  # the dataset manifest's fingerprint (or a hash of its data files)

    @property
    def episodes(self) -> int:
        return int(self.obs.shape[0])

    def frames(self) -> tuple[torch.Tensor, torch.Tensor]:
        """All decision frames flattened: obs (F, D), actions (F, B)."""
        m = self.mask.reshape(-1)
        return self.obs.reshape(-1, self.obs.shape[-1])[m], self.actions.reshape(-1, self.actions.shape[-1])[
            m
        ]

    def subset(self, index: list[int]) -> "Demos":
        return Demos(self.obs[index], self.actions[index], self.mask[index], self.source, self.fingerprint)

    def decisions(self) -> "Demos":
        """Every decision as an episode of its own: (F, 1, D). A policy without memory needs no
        episode context, and BC batches then hold exactly batch_size experiences, no padding."""
        obs, actions = self.frames()
        return Demos(
            obs[:, None],
            actions[:, None],
            torch.ones(len(obs), 1, dtype=torch.bool),
            self.source,
            self.fingerprint,
        )


def load_demos(
    path: str | Path, stage: str, operator_only: bool = False, successful_only: bool = False
) -> Demos:
    """A dataset's decisions; with `operator_only` (a corrections dataset), only the frames where the
    operator held control (its `intervention` feature): where the policy acted there is nothing to imitate.
    With `successful_only`, only the episodes that succeeded (their `next.success` at the end)."""
    ds = open_dataset(path)
    if operator_only and "intervention" not in ds.frames:
        raise ConfigError(
            f"{path}: no intervention feature: not a corrections dataset (record one with vrdemo record --policy, then ingest it)"
        )
    if ds.stage is not None and ds.stage != stage:
        raise ConfigError(f"{path}: a {ds.stage}-stage dataset, not {stage}")
    obs_dim = stages.get(stage).obs_size
    read = stage_frames(ds)
    if read.observation is None or read.observation.shape[1] != obs_dim:
        raise ConfigError(f"{path}: the observation is not the {stage} stage's {obs_dim} values")
    if read.discrete is None:
        raise ConfigError(f"{path}: no discrete commands (action.discrete) to learn from")
    episodes = [int(e) for e in ds.episodes["episode_index"]]
    length = max(int(n) for n in ds.episodes["length"])
    E, B = len(episodes), read.discrete.shape[1]
    obs = np.zeros((E, length, obs_dim), np.float32)
    actions = np.zeros((E, length, B), np.int64)
    mask = np.zeros((E, length), bool)
    for k, e in enumerate(episodes):
        f = ds.episode_frames(e)
        n = len(f["index"])
        rows = ds.episode_slice(e)
        obs[k, :n] = read.observation[rows]
        actions[k, :n] = read.discrete[rows]
        control = f.get("agent_control")
        mask[k, :n] = True if control is None else control.reshape(n).astype(bool)
        if operator_only:
            mask[k, :n] &= f["intervention"].reshape(n).astype(bool)
        if successful_only and not bool(np.asarray(f["next.success"]).reshape(n)[-1]):
            mask[k, :n] = False
    fingerprint = (
        ds.manifest.get("fingerprint") or hashlib.sha256(obs.tobytes() + actions.tobytes()).hexdigest()
    )
    held: np.ndarray = np.ones(E, bool)
    if operator_only or successful_only:
        which = (
            f"{'operator frames' if operator_only else 'frames'}{' of successes' if successful_only else ''}"
        )
        fingerprint = hashlib.sha256(f"{which} of {fingerprint}".encode()).hexdigest()
        held = np.asarray(mask.any(axis=1))  # an episode the policy drove throughout teaches nothing here
        if not held.any():
            raise ConfigError(
                f"{path}: the operator never held control in it{' in an episode that succeeded' if successful_only else ''}; no corrected frame to learn from"
            )
    return Demos(
        torch.from_numpy(obs[held]),
        torch.from_numpy(actions[held]),
        torch.from_numpy(mask[held]),
        str(path),
        fingerprint,
    )


def aggregate(demos: Demos, corrections: list[Demos], weight: int) -> Demos:
    """HG-DAgger's aggregate: the demonstrations and each corrections dataset's operator frames,
    every corrected episode `weight` times (BC batches and the GAIL expert pool draw from it alike).
    Episodes are padded to the longest; the order is fixed, so the aggregate is deterministic."""
    parts = [demos] + [c for c in corrections for _ in range(weight)]
    length = max(int(p.obs.shape[1]) for p in parts)

    def padded(x: torch.Tensor) -> torch.Tensor:
        pad = length - x.shape[1]
        if pad == 0:
            return x
        return torch.cat([x, torch.zeros((x.shape[0], pad, *x.shape[2:]), dtype=x.dtype)], 1)

    fingerprint = hashlib.sha256(
        json.dumps([demos.fingerprint, [c.fingerprint for c in corrections], weight]).encode()
    ).hexdigest()
    return Demos(
        torch.cat([padded(p.obs) for p in parts]),
        torch.cat([padded(p.actions) for p in parts]),
        torch.cat([padded(p.mask) for p in parts]),
        demos.source,
        fingerprint,
    )

"""Demonstrations from a stage's LeRobot dataset, as tensors for BC and GAIL."""

from __future__ import annotations

import hashlib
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


def load_demos(path: str | Path, stage: str) -> Demos:
    ds = open_dataset(path)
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
    fingerprint = (
        ds.manifest.get("fingerprint") or hashlib.sha256(obs.tobytes() + actions.tobytes()).hexdigest()
    )
    return Demos(
        torch.from_numpy(obs), torch.from_numpy(actions), torch.from_numpy(mask), str(path), fingerprint
    )

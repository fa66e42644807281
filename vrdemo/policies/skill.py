"""A trained hand-stage policy in the lift env's skill slot (envs/skill.py's interface)."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import torch

from vrdemo.envs import stages
from vrdemo.policies.checkpoint import load_policy
from vrdemo.policies.networks import sample_actions


def file_sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class PolicySkill:
    """act(obs, slots, first): one LSTM memory per lift slot, reset where a grasp starts.

    Actions are sampled, as in the hand stage's own evaluation, from a generator
    seeded at construction whose state, with the memories, is saved on resume.
    """

    def __init__(self, path: str | Path, num_slots: int, seed: int = 0, greedy: bool = False):
        self.path = Path(path)
        self.net, self.meta = load_policy(self.path, stage=stages.HAND.name)
        self.sha256 = file_sha256(self.path)
        self.greedy = greedy
        self.generator = torch.Generator().manual_seed(seed)
        self.state = self.net.initial_state(num_slots)

    @torch.no_grad()
    def act(self, obs: np.ndarray, slots: np.ndarray, first: np.ndarray) -> np.ndarray:
        index = torch.as_tensor(np.asarray(slots), dtype=torch.long)
        state = None
        if self.state is not None:
            h, c = self.state[0][:, index].clone(), self.state[1][:, index].clone()
            keep = torch.from_numpy(~np.asarray(first, bool)).float()[None, :, None]
            state = (h * keep, c * keep)
        logits, _, new_state = self.net(torch.from_numpy(np.asarray(obs, np.float32))[:, None], state)
        if new_state is not None:
            assert self.state is not None  # a recurrent net started with a state
            self.state[0][:, index], self.state[1][:, index] = new_state
        return sample_actions(self.net, logits[:, 0], self.generator, self.greedy).numpy()

    def get_state(self) -> dict:
        out = {"generator": self.generator.get_state().numpy()}
        if self.state is not None:
            out["h"], out["c"] = self.state[0].numpy().copy(), self.state[1].numpy().copy()
        return out

    def set_state(self, state: dict) -> None:
        self.generator.set_state(torch.from_numpy(np.asarray(state["generator"], np.uint8)))
        if "h" in state:
            self.state = (
                torch.from_numpy(np.asarray(state["h"]).copy()),
                torch.from_numpy(np.asarray(state["c"]).copy()),
            )

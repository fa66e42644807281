"""A trained policy driving a live episode while the operator watches, and the operator taking over.

`vrdemo record --policy` (HG-DAgger): at every decision the policy proposes an
action from the env's observation, its memory carried on as in an evaluation
episode; the operator's command is stepped instead while the operator holds
control. The operator takes control by a deliberate act and hands it back on
release: a frame's `takeover: true` (the page's T key, or a controller button
the page maps to it), the lift controller's `takeover_button` (the grip), or in
the hand stage a hand closed beyond `takeover_closure` (kept until it opens
below `release_closure`). What ingest needs to rebuild the episode goes into
the log (ingest/interventions.py); nothing here is read back by ingest.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from vrdemo.config import ConfigError
from vrdemo.ingest.interventions import PolicyControl
from vrdemo.policies.checkpoint import load_policy, policy_file
from vrdemo.policies.networks import sample_actions
from vrdemo.policies.skill import file_sha256

PROXIMAL = slice(2, 5)  # the hand's branch order: F1/F2 spread, F1-F3 proximal, F1-F3 distal


class LivePolicy:
    """One policy file, loaded once per session; `start` begins an episode's memory and sampling."""

    def __init__(self, path: str | Path, stage: str, obs_size: int):
        self.path = policy_file(path, stage)
        self.net, self.meta = load_policy(self.path, stage)  # another stage's file is refused here
        expected = int(self.net.norm.mean.shape[0])
        if expected != obs_size:
            raise ConfigError(
                f"{self.path}: the policy reads {expected} observation values; this {stage}-stage env gives {obs_size}"
            )
        self.sha256 = file_sha256(self.path)
        self.state: tuple[torch.Tensor, torch.Tensor] | None = None
        self.generator = torch.Generator()

    def describe(self) -> dict:
        return {"path": str(self.path), "sha256": self.sha256, "stage": str(self.meta["stage"])}

    def start(self, seed: int) -> None:
        self.state = self.net.initial_state(1)
        self.generator = torch.Generator().manual_seed(seed)

    @torch.no_grad()
    def propose(self, obs: np.ndarray) -> np.ndarray:
        """The policy's action (B,) for one observation, sampled as in an evaluation episode."""
        x = torch.from_numpy(np.asarray(obs, np.float32)[None, None])
        logits, _, self.state = self.net(x, self.state)
        return sample_actions(self.net, logits[:, 0], self.generator)[0].numpy()


class Takeover:
    """Who holds control, decision by decision: the operator while a takeover act lasts."""

    def __init__(self, closure: float | None, release: float):
        self.closure, self.release = closure, release
        self.closed = False  # the hand is closed beyond the threshold (until it opens below release)

    def operator(self, pressed: bool, command: np.ndarray | None) -> bool:
        if self.closure is not None and command is not None:
            closure = float(np.mean(command[PROXIMAL]))
            self.closed = closure > self.release if self.closed else closure >= self.closure
        return bool(pressed or self.closed)


class PolicyDriver:
    """A live episode's policy side: the proposals and who acted, decision by decision."""

    def __init__(self, policy: LivePolicy, takeover: Takeover, rule: dict, seed: int):
        self.policy, self.takeover, self.rule = policy, takeover, rule
        policy.start(seed)
        self.proposed: list[np.ndarray] = []
        self.intervention: list[bool] = []

    def act(self, obs: np.ndarray, operator_actions: np.ndarray, pressed: bool, command) -> np.ndarray:
        """Decision's actions (1, B): the operator's while they hold control, else the policy's."""
        proposed = self.policy.propose(obs)
        operator = self.takeover.operator(pressed, command)
        self.proposed.append(proposed)
        self.intervention.append(operator)
        return operator_actions if operator else proposed[None].astype(np.int64)

    @property
    def in_control(self) -> str:
        return "operator" if self.intervention and self.intervention[-1] else "policy"

    def record(self) -> dict:
        width = self.proposed[0].shape[0] if self.proposed else 0
        control = PolicyControl(
            self.policy.describe(),
            np.array(self.proposed, np.int64).reshape(len(self.proposed), width),
            np.array(self.intervention, bool),
        )
        return control.to_dict(self.rule)


__all__ = ["LivePolicy", "PolicyDriver", "Takeover"]

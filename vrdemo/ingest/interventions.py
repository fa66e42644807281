"""Episodes a policy drove while the operator watched: who acted at each decision (HG-DAgger).

`vrdemo record --policy` lets a trained policy act in the live env; the operator
takes over by a deliberate act and hands back on release (docs/record.md). The
log holds the operator's frames as always, and its header (or, in a session
log, the episode's end marker) holds `policy_control`:

    {"policy": {"path": ..., "sha256": ..., "stage": ...},
     "proposed": [[a_1, ..., a_B], ...],   # the policy's action at every decision, K rows
     "intervention": [false, ..., true],   # K flags: the operator's command was stepped
     "takeover": {...}}                     # the rule that decided it (record's settings)

So ingest rebuilds the episode exactly without running the policy again: at a
decision the operator held, the operator's command is discretized as in any
demonstration; elsewhere the logged proposal is stepped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vrdemo import jsonsafe
from vrdemo.readers import LogError, RawLog

HEADER_KEY = "policy_control"


@dataclass
class PolicyControl:
    policy: dict  # path, sha256 and stage of the policy that drove
    proposed: np.ndarray  # (K, B) int64: the policy's action at each decision
    intervention: np.ndarray  # (K,) bool: the operator's command was stepped instead

    @property
    def decisions(self) -> int:
        return len(self.intervention)

    def to_dict(self, takeover: dict) -> dict:
        return {
            "policy": self.policy,
            "proposed": self.proposed.tolist(),
            "intervention": [bool(x) for x in self.intervention],
            "takeover": takeover,
        }


def read_policy_control(log: RawLog, branches: tuple[int, ...]) -> PolicyControl | None:
    """The log's `policy_control`, checked against the stage's action branches; None for a plain
    demonstration. A malformed one is a LogError naming the header (line 1)."""
    data = log.header.extra.get(HEADER_KEY)
    if data is None:
        return None

    def bad(problem: str) -> LogError:
        return LogError(log.path, 1, f"header: {HEADER_KEY}: {problem}")

    if not isinstance(data, dict):
        raise bad("must be an object")
    policy, proposed, flags = data.get("policy"), data.get("proposed"), data.get("intervention")
    if not isinstance(policy, dict):
        raise bad("policy must be an object naming the policy that drove")
    if not isinstance(flags, list) or not all(type(f) is bool for f in flags):
        raise bad("intervention must be a list of true/false, one per decision")
    width = len(branches)
    if (
        not isinstance(proposed, list)
        or len(proposed) != len(flags)
        or not all(
            isinstance(row, list) and len(row) == width and all(jsonsafe.integer(a) for a in row)
            for row in proposed
        )
    ):
        raise bad(f"proposed must hold {len(flags)} rows (one per decision) of {width} integer actions")
    actions = np.array(proposed, np.int64).reshape(len(flags), width)
    if len(actions) and (np.any(actions < 0) or np.any(actions >= np.asarray(branches))):
        raise bad(f"proposed holds an action outside the branches' sizes {list(branches)}")
    return PolicyControl(policy, actions, np.array(flags, bool))


def apply_policy_control(actions: np.ndarray, controls: list, k: int) -> np.ndarray:
    """Decision k's actions (N, B), given the operator's discretized commands: each row whose
    episode a policy drove (`controls[i]`, None for a demonstration) steps the policy's logged
    proposal wherever the operator did not hold control. Past a record's end the operator's
    command stands (a replay that runs longer than the recording has diverged; ingest says so)."""
    for i, control in enumerate(controls):
        if control is not None and k < control.decisions and not control.intervention[k]:
            actions[i] = control.proposed[k]
    return actions


def intervention_flags(control: PolicyControl | None, decisions: int) -> np.ndarray:
    """(decisions,) bool: the operator acted, per decision (every decision of a demonstration)."""
    flags = np.ones(decisions, bool)
    if control is not None:
        n = min(decisions, control.decisions)
        flags[:n] = control.intervention[:n]
    return flags


def proposed_actions(control: PolicyControl | None, decisions: int, width: int) -> np.ndarray:
    """(decisions, B) int64: the policy's proposals; -1 where no policy proposed (a demonstration)."""
    out = np.full((decisions, width), -1, np.int64)
    if control is not None:
        n = min(decisions, control.decisions)
        out[:n] = control.proposed[:n]
    return out


__all__ = [
    "HEADER_KEY",
    "PolicyControl",
    "apply_policy_control",
    "intervention_flags",
    "proposed_actions",
    "read_policy_control",
]

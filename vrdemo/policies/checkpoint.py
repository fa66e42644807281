"""Policy files and training states, saved atomically, loaded without running code.

A policy file (`hand.pt`, `lift.pt`) is a plain dictionary of tensors, numbers
and strings: format, version, stage, observation size, action branches, the
network config and the state dict. It is read with `torch.load(weights_only=True)`,
which refuses anything that would execute code, and checked before use: a file
that is not a vrdemo policy, or one of the other stage, is a clear error.
A training state (for --resume) adds the optimizers, the schedules' step, the
RNG states and the simulator's state, all as tensors and plain containers.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np
import torch

from vrdemo.config import ConfigError, to_dict
from vrdemo.policies.config import saved_network_config
from vrdemo.policies.networks import PolicyNet

FORMAT = "vrdemo.policy"
VERSION = 1
SIGNALS = ("extrinsic", "gail")


def atomic_save(obj, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    os.close(fd)
    try:
        torch.save(obj, tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def policy_payload(net: PolicyNet, stage: str, obs_dim: int, meta: dict) -> dict:
    return {
        "format": FORMAT,
        "version": VERSION,
        "stage": stage,
        "obs_dim": obs_dim,
        "branches": list(net.branches),
        "signals": net.value_head.out_features,
        "network": json.dumps(to_dict(net.config)),
        "meta": json.dumps(meta),
        "state_dict": net.state_dict(),
    }


def save_policy(path: Path, net: PolicyNet, stage: str, obs_dim: int, meta: dict) -> None:
    atomic_save(policy_payload(net, stage, obs_dim, meta), path)


def read_checkpoint(path: str | Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such policy file")
    data = _safe_load(path, "policy file")
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ConfigError(f"{path}: not a vrdemo policy file (no '{FORMAT}' format marker)")
    if data.get("version") != VERSION:
        raise ConfigError(f"{path}: policy format version {data.get('version')}; this vrdemo reads {VERSION}")
    return data


def _safe_load(path: Path, what: str):
    import zipfile

    if not zipfile.is_zipfile(path):
        raise ConfigError(f"{path}: not a vrdemo {what} (not a PyTorch checkpoint at all)")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        if "weights_only" in str(exc) or "Unsupported global" in str(exc):
            raise ConfigError(
                f"{path}: refused: it holds objects that loading would have to run code for (vrdemo files hold only tensors and plain values)"
            ) from None
        raise ConfigError(f"{path}: not a readable vrdemo {what} ({type(exc).__name__})") from None


def load_policy(path: str | Path, stage: str | None = None) -> tuple[PolicyNet, dict]:
    """The network (eval mode) and the file's metadata; refuses another stage's file."""
    data = read_checkpoint(path)
    if stage is not None and data["stage"] != stage:
        raise ConfigError(f"{path}: a {data['stage']}-stage policy, but a {stage}-stage one is needed here")
    network = saved_network_config(json.loads(data["network"]), f"{path}: network")
    net = PolicyNet(int(data["obs_dim"]), tuple(data["branches"]), network, int(data["signals"]))
    net.load_state_dict(data["state_dict"])
    net.eval()
    return net, {"stage": data["stage"], **json.loads(data["meta"])}


def to_tensors(obj):
    """numpy arrays -> tensors (recursively), so weights_only loading accepts the state."""
    if isinstance(obj, np.ndarray):
        return {"__ndarray__": torch.from_numpy(np.ascontiguousarray(obj)), "dtype": str(obj.dtype)}
    if isinstance(obj, dict):
        return {k: to_tensors(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_tensors(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def from_tensors(obj):
    if isinstance(obj, dict):
        if "__ndarray__" in obj:
            return obj["__ndarray__"].numpy().astype(obj["dtype"])
        return {k: from_tensors(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [from_tensors(v) for v in obj]
    return obj


def save_training_state(path: Path, state: dict) -> None:
    atomic_save(to_tensors(dict(state, format=FORMAT + ".training", version=VERSION)), path)


def load_training_state(path: Path) -> dict:
    if not path.is_file():
        raise ConfigError(f"{path}: no training state to resume from")
    data = _safe_load(path, "training state")
    if not isinstance(data, dict) or data.get("format") != FORMAT + ".training":
        raise ConfigError(f"{path}: not a vrdemo training state")
    return from_tensors(data)

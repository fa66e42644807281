"""Policy files and training states, saved atomically, loaded without running code.

A policy file (`hand.pt`, `lift.pt`) is a plain dictionary of tensors, numbers
and strings: format, version, stage, observation size, action branches, the
network config and the state dict. It is read with `torch.load(weights_only=True)`,
which refuses anything that would execute code, and then checked against its
schema (`POLICY_SCHEMA`, and the network it describes must take its weights): a
file that is not a vrdemo policy, one of the other stage, or one with the format
marker but malformed contents is a clear ConfigError naming the file and the key.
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

from vrdemo import jsonsafe
from vrdemo.config import ConfigError, to_dict
from vrdemo.envs import stages
from vrdemo.policies.config import saved_network_config
from vrdemo.policies.networks import PolicyNet

FORMAT = "vrdemo.policy"
VERSION = 1
SIGNALS = ("extrinsic", "gail")
# What each key of a policy file holds: (check, what the message says it must be).
POLICY_SCHEMA = {
    "stage": (lambda v: isinstance(v, str) and v in stages.names(), "the name of a registered stage"),
    "obs_dim": (lambda v: jsonsafe.integer(v) and v > 0, "a positive integer"),
    "branches": (
        lambda v: isinstance(v, list) and bool(v) and all(jsonsafe.integer(b) and b > 0 for b in v),
        "a list of positive integers",
    ),
    "signals": (lambda v: jsonsafe.integer(v) and 1 <= v <= len(SIGNALS), f"1..{len(SIGNALS)}"),
    "network": (lambda v: isinstance(v, str), "the network config as JSON text"),
    "meta": (lambda v: isinstance(v, str), "the metadata as JSON text"),
    "state_dict": (
        lambda v: isinstance(v, dict) and all(isinstance(t, torch.Tensor) for t in v.values()),
        "a mapping of parameter name: tensor",
    ),
}
# A training state's keys, as POLICY_SCHEMA (what Trainer.save writes).
TRAINING_SCHEMA = {
    **{key: (lambda v: isinstance(v, dict), "a mapping") for key in ("net", "optimizer", "rng", "train")},
    **{
        key: (lambda v: isinstance(v, dict), "a mapping")
        for key in ("disc", "disc_optimizer", "bc_optimizer")
    },
    "torch_rng": (lambda v: isinstance(v, torch.Tensor), "a tensor"),
    "lstm": (lambda v: isinstance(v, list), "a list"),
}
TRAIN_COUNTERS = ("steps", "updates", "episodes")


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
    version = data.get("version")
    if not jsonsafe.integer(version) or version != VERSION:
        raise ConfigError(f"{path}: policy format version {version!r}; this vrdemo reads {VERSION}")
    check_schema(data, POLICY_SCHEMA, path, "policy file")
    spec = stages.get(data["stage"])
    if data["obs_dim"] != spec.obs_size or tuple(data["branches"]) != tuple(spec.branches):
        raise ConfigError(
            f"{path}: malformed policy file: obs_dim {data['obs_dim']} and branches {data['branches']} are not "
            f"the {data['stage']} stage's ({spec.obs_size} and {list(spec.branches)})"
        )
    for key in ("network", "meta"):
        try:
            decoded = jsonsafe.loads(data[key])
        except jsonsafe.JSONInputError as exc:
            raise ConfigError(f"{path}: malformed policy file: {key} is not JSON ({exc})") from None
        if not isinstance(decoded, dict):
            raise ConfigError(f"{path}: malformed policy file: {key} must be a JSON object")
    for name, tensor in data["state_dict"].items():
        if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
            raise ConfigError(f"{path}: malformed policy file: weight {name} is not finite (NaN or infinity)")
    return data


def check_schema(data: dict, schema: dict, path: Path, what: str) -> None:
    """Each key of `schema` present in `data` and holding what its check accepts."""
    for key, (accepts, expected) in schema.items():
        if key not in data:
            raise ConfigError(f"{path}: malformed {what}: {key!r} missing")
        if not accepts(data[key]):
            shown = repr(data[key]) if not isinstance(data[key], dict | list) else type(data[key]).__name__
            raise ConfigError(f"{path}: malformed {what}: {key} must be {expected}, got {shown[:80]}")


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


def policy_file(path: str | Path, stage: str) -> Path:
    """A policy version folder's file (policies/<stage>/vN -> vN/<stage>.pt); a file as it is."""
    path = Path(path)
    return path / f"{stage}.pt" if path.is_dir() else path


def load_policy(path: str | Path, stage: str | None = None) -> tuple[PolicyNet, dict]:
    """The network (eval mode) and the file's metadata; refuses another stage's file."""
    data = read_checkpoint(path)
    if stage is not None and data["stage"] != stage:
        raise ConfigError(f"{path}: a {data['stage']}-stage policy, but a {stage}-stage one is needed here")
    network = saved_network_config(jsonsafe.loads(data["network"]), f"{path}: network")
    net = PolicyNet(int(data["obs_dim"]), tuple(data["branches"]), network, int(data["signals"]))
    try:
        net.load_state_dict(data["state_dict"])
    except RuntimeError as exc:  # missing, unexpected or wrongly shaped weights
        detail = " ".join(str(exc).split())
        raise ConfigError(
            f"{path}: malformed policy file: its weights do not fit its network ({detail[:200]})"
        ) from None
    net.eval()
    return net, {"stage": data["stage"], **jsonsafe.loads(data["meta"])}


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
    check_schema(data, TRAINING_SCHEMA, path, "training state")
    counters = data["train"]
    for key in TRAIN_COUNTERS:
        if not (jsonsafe.integer(counters.get(key)) and counters[key] >= 0):
            raise ConfigError(
                f"{path}: malformed training state: train.{key} must be a count, got {counters.get(key)!r}"
            )
    if not all(isinstance(counters.get(key), list) for key in ("recent", "history")):
        raise ConfigError(f"{path}: malformed training state: train.recent and train.history must be lists")
    if not jsonsafe.number(counters.get("wall")):
        raise ConfigError(f"{path}: malformed training state: train.wall must be a number of seconds")
    return from_tensors(data)

"""Hand-made vrdemo datasets: episodes whose idle, flicker and tracking loss are known by construction."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np

from vrdemo.store.lerobot_io import write_dataset
from vrdemo.store.versions import build_version, write_manifest

HAND_FRAMES = 80  # the hand stage's n_grasp


def steady_hand_actions(frames: int = HAND_FRAMES, seed: int = 0) -> np.ndarray:
    """Every branch increases now and then, never reverses, never idles for long."""
    rng = np.random.default_rng(seed)
    actions = np.zeros((frames, 8), np.int64)
    actions[:, 0] = 1  # one branch always moves: no decision is idle
    actions[:, 1:] = rng.integers(0, 2, size=(frames, 7))  # keep or increase: no reversal
    return actions


def _episode(
    actions: np.ndarray, obs_width: int, continuous_width: int, success: bool, control=None, obs=None
):
    k = len(actions)
    rng = np.random.default_rng(k)
    return SimpleNamespace(
        obs=obs if obs is not None else rng.normal(size=(k, obs_width)).astype(np.float32),
        action=actions,
        continuous=np.cumsum(rng.normal(scale=0.01, size=(k, continuous_width)), axis=0).astype(np.float32),
        reward=np.zeros(k, np.float32),
        done=np.zeros(k, bool),
        success=success,
        agent_control=np.ones(k, bool) if control is None else control,
        info={"object": "cube", "task": "top"},
    )


def hand_dataset(
    root: Path,
    actions: list[np.ndarray],
    metas: list[dict] | None = None,
    successes: list[bool] | None = None,
) -> Path:
    """A hand-stage dataset version under `root` with these actions per episode (vrdemo's schema)."""
    successes = successes or [True] * len(actions)
    episodes = [_episode(a, 38, 8, s) for a, s in zip(actions, successes)]
    metas = metas or [{} for _ in actions]
    metas = [
        dict(
            {
                "replay_success": s,
                "held_decisions": 0,
                "untracked_frames": 0,
                "object": "cube",
                "scene": {"kind": "cube"},
                "source_file": f"ep{i}.jsonl",
            },
            **m,
        )
        for i, (m, s) in enumerate(zip(metas, successes))
    ]

    def build(folder: Path) -> None:
        write_dataset(folder, "hand", episodes, metas, robot_type="barrett_hand")
        write_manifest(
            folder,
            {
                "fingerprint": f"handmade-{root.name}",
                "stage": "hand",
                "inputs": [],
                "episodes": len(episodes),
            },
        )

    return build_version(root, build)


def lift_dataset(root: Path, episodes: list[tuple[np.ndarray, np.ndarray]]) -> Path:
    """A lift-stage dataset: (actions (K, 6), agent_control (K,)) per episode."""
    made = [_episode(a, 36, 6, True, control=c) for a, c in episodes]
    metas = [
        {
            "replay_success": True,
            "held_decisions": 0,
            "untracked_frames": 0,
            "object": "cylinder",
            "task": "top",
            "scene": {"task": "top", "radius": 0.03, "half_length": 0.06},
            "source_file": f"ep{i}.jsonl",
        }
        for i in range(len(made))
    ]

    def build(folder: Path) -> None:
        write_dataset(folder, "lift", made, metas, robot_type="barrett_wam_hand")
        write_manifest(
            folder,
            {"fingerprint": f"handmade-{root.name}", "stage": "lift", "inputs": [], "episodes": len(made)},
        )

    return build_version(root, build)

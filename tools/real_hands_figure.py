"""docs/img/real_hands_features.png: real hands' poses seen from the side, and what each retargeting method makes of them.

MUJOCO_GL=egl .venv/bin/python tools/real_hands_figure.py
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from vrdemo.ingest.demonstration import hand_theta
from vrdemo.ingest.retarget import METHODS, ROBOT_JOINTS, ROBOT_RANGES, RetargetConfig, hand_frame
from vrdemo.readers import read_log
from vrdemo.readers.jsonl import openxr_hand
from vrdemo.readers.skeletons import FINGERS, canonical_positions

CORPUS = Path("tests/data/real_hands")
POSES = [
    ("handyjs_right_poses", "flat", "flat hand"),
    ("handyjs_right_poses", "asl s", "fist"),
    ("handyjs_right_poses", "crook only index", "hook (index)"),
    ("handyjs_right_poses", "pinch", "pinch"),
    ("handywork_right_poses", "relax", "relaxed (another person)"),
]
JOINTS = ("f1_prox", "f2_prox", "f3_prox", "f1_spread")


def main() -> None:
    fig, axes = plt.subplots(2, len(POSES), figsize=(3.2 * len(POSES), 6.2))
    for col, (stem, pose, title) in enumerate(POSES):
        log = read_log(CORPUS / f"{stem}.jsonl")
        i = log.header.extra["poses"].index(pose)
        positions, _ = openxr_hand(log)
        joints = canonical_positions(positions[i : i + 1], log.header.skeleton, "openxr")
        frame = hand_frame(joints, log.header.hand)
        ax = axes[0, col]
        for chain in [("thumb", ("metacarpal", "proximal", "distal", "tip"))] + [
            (f, ("proximal", "intermediate", "distal", "tip")) for f in FINGERS
        ]:
            pts = np.stack([joints["wrist"][0]] + [joints[f"{chain[0]}_{j}"][0] for j in chain[1]])
            local = (pts - joints["wrist"][0]) @ frame[0]
            ax.plot(
                local[:, 0] * 1000,
                local[:, 1] * 1000,
                "-o",
                ms=2,
                color="tab:orange" if chain[0] == "thumb" else "tab:blue",
            )
        ax.set_title(title, fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlabel("forward (mm)", fontsize=7)
        ax.set_ylabel("back of the hand (mm)", fontsize=7)
        ax.tick_params(labelsize=6)
        bars = axes[1, col]
        width = 0.26
        for m, method in enumerate(METHODS):
            theta, _ = hand_theta(log, RetargetConfig(method=method))
            share = [theta[i, ROBOT_JOINTS.index(j)] / ROBOT_RANGES[j][1] for j in JOINTS]
            bars.bar(np.arange(len(JOINTS)) + (m - 1) * width, share, width, label=method)
        bars.set_xticks(range(len(JOINTS)), [j.replace("_", " ") for j in JOINTS], fontsize=7)
        bars.set_ylim(0, 1.05)
        bars.tick_params(labelsize=6)
        if col == 0:
            bars.set_ylabel("share of the robot joint's range", fontsize=7)
            bars.legend(fontsize=6)
    fig.suptitle(
        "Real hands (Quest, tests/data/real_hands): side view in the hand frame (thumb orange), and the BarrettHand joints each method makes of them",
        fontsize=9,
    )
    fig.tight_layout()
    out = Path("docs/img/real_hands_features.png")
    fig.savefig(out, dpi=110)
    print(out)


if __name__ == "__main__":
    main()

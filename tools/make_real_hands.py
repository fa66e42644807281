"""Build the corpus of real human hands (tests/data/real_hands/, not committed) from public captures.

    .venv/bin/python tools/make_real_hands.py --leap DIR --handy DIR --handy-work DIR [--out tests/data/real_hands]

DIR are checkouts of leapmotion/leapjs-playback (plus leapmotion/leapjs-plugins for
finger-tap), stewdio/handy.js and AdaRoseCannon/handy-work (docs/real-hands-sources.md
names their commits and licences; docs/ingest.md the steps). Reading `.json.lz` recordings
needs `pip install lzstring`. A copy of docs/real-hands-sources.md goes beside the logs as
SOURCES.md.

What it writes, all vrdemo raw logs (docs/raw-log-format.md), right-handed OpenXR
axes, metres:

- pose sets (`*_poses.jsonl`, webxr25): every captured pose of a pose library, one
  frame each, one second apart (the captures are single frames; their times are
  not recorded, so the frame times are ours); the header's `poses` names each frame.
- grasp motions (`leap_*.jsonl`, openxr26): the segment of a Leap recording from
  0.25 s before Leap's own grab or pinch strength passes 0.1 to 0.5 s after it
  reaches 0.9 (closed and held), or to the release if that comes sooner (the last
  frame before it falls back below 0.9), at most 1.9 s, every second frame
  (55-57 Hz), in a hand-stage scene with an object that suits the grasp (a cylinder or
  cube for a grab, a cube for a pinch: the env's first draw of that kind). Ingest holds a log's last frame to the episode's end, as
  an operator holds the grasp.

Nothing is smoothed, interpolated or noised; what a capture lacks (orientations,
Leap's wrist in older recordings) is filled in and listed in the header's `filled`.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

from vrdemo.envs.geometry import mat_to_quat
from vrdemo.envs.hand.config import HandEnvConfig
from vrdemo.envs.hand.sim import HandBatch
from vrdemo.ingest.human_hand import joint_orientations
from vrdemo.readers import write_jsonl
from vrdemo.readers.hand_captures import handy_poses, handy_work_pose, leap_frames, leap_track
from vrdemo.readers.skeletons import OPENXR26, WEBXR25

POSE_SCENE = {
    "kind": "cube",
    "position": [0.0, 0.0, 0.0],
    "quat": [1.0, 0.0, 0.0, 0.0],
    "size": [0.03, 0.0, 0.0],
    "mass": 0.1,
    "friction": 1.0,
    "seed": None,
}
# Leap recording -> (event, Leap strength that marks the grasp, object kind, which rise of the strength) for each
# grasping motion in it. The object suits the grasp: a whole-hand grab wraps a cylinder or a cube; a two-finger
# pinch needs parallel faces for its two fingertips, a cube. Each is the env's first draw of that kind (seed 0).
LEAP_MOTIONS = {
    "grab": [("grab1", "grab", "cylinder", 0), ("grab2", "grab", "cube", 1)],
    "pinch": [("pinch", "pinch", "cube", 0)],
    "pinch-57fps": [("pinch", "pinch", "cube", 0)],
    "brian": [("pinch1", "pinch", "cube", 0), ("pinch2", "pinch", "cube", 1)],
}
SEGMENT_LEAD, SEGMENT_SECONDS, RELEASE, HOLD = 0.25, 1.9, 0.9, 0.5
SOURCES = Path(__file__).resolve().parents[1] / "docs" / "real-hands-sources.md"


def _quats_xyzw(rotations: np.ndarray) -> np.ndarray:
    q = mat_to_quat(rotations)  # w, x, y, z
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def _frames(t: np.ndarray, positions: np.ndarray, quats: np.ndarray) -> list[dict]:
    joints = np.concatenate([np.round(positions, 5), np.round(quats, 5)], axis=-1)
    return [{"t": round(float(ti), 6), "joints": j.tolist(), "tracked": True} for ti, j in zip(t, joints)]


def _back_of_hand(positions: np.ndarray, hand: str, names: tuple[str, ...]) -> np.ndarray:
    at = {n: positions[:, i] for i, n in enumerate(names)}
    index, little = at["index_proximal"] - at["wrist"], at["little_proximal"] - at["wrist"]
    back = np.cross(little, index) if hand == "right" else np.cross(index, little)
    return back / np.linalg.norm(back, axis=-1, keepdims=True)


def header(operator: str, hand: str, skeleton: str, episode: str, device: str, scene: dict, **extra) -> dict:
    return {
        "stage": "hand",
        "input": "hand_tracking",
        "device": device,
        "operator": operator,
        "hand": hand,
        "skeleton": skeleton,
        "coordinates": "openxr",
        "episode": episode,
        "scene": scene,
        **extra,
    }


def pose_set(out: Path, poses, operator: str, device: str, source: dict, name: str) -> Path:
    positions = np.stack([p.positions for p in poses])
    hand = poses[0].hand
    if all(p.rotations is not None for p in poses):
        quats = _quats_xyzw(np.stack([p.rotations for p in poses]))
        filled = []
    else:
        quats = joint_orientations(positions, _back_of_hand(positions, hand, WEBXR25))
        filled = ["joint orientations from the positions (the capture has none)"]
    h = header(
        operator,
        hand,
        "webxr25",
        name,
        device,
        POSE_SCENE,
        poses=[p.names[0] for p in poses],
        pose_names=[p.names for p in poses],
        source=source,
        filled=filled,
    )
    return write_jsonl(
        out / f"{name}.jsonl", h, _frames(np.arange(len(poses), dtype=float), positions, quats)
    )


def leap_motion(out: Path, recording: Path, source: dict, batch: HandBatch) -> list[Path]:
    meta, frames = leap_frames(recording)
    track = leap_track(frames, "right")
    stem = recording.name.split(".")[0]
    written = []
    for event, signal, kind, which in LEAP_MOTIONS[stem]:
        strength = track.grab if signal == "grab" else track.pinch
        rising = np.flatnonzero((strength[1:] > 0.1) & (strength[:-1] <= 0.1)) + 1
        if strength[0] > 0.1:
            rising = np.concatenate([[0], rising])
        rise = rising[which]
        falling = np.flatnonzero(strength[rise:] < RELEASE) + rise
        falling = falling[falling > rise + np.argmax(strength[rise:] >= RELEASE)]
        closed_t = track.t[rise + np.argmax(strength[rise:] >= RELEASE)]
        end_t = min(track.t[falling[0] - 1] if len(falling) else track.t[-1], closed_t + HOLD)
        start_t = track.t[rise] - SEGMENT_LEAD
        pick = np.flatnonzero((track.t >= start_t) & (track.t <= min(end_t, start_t + SEGMENT_SECONDS)))[::2]
        names = tuple(OPENXR26)
        canonical = {**track.joints, "palm": track.palm}
        positions = np.stack([canonical[n][pick] for n in names], axis=1)
        quats = joint_orientations(positions, _back_of_hand(positions, "right", names))
        scene = batch.sample_scene(np.random.default_rng(0), seed=0, kind=kind).to_dict()
        name = f"leap_{stem.replace('-', '_')}_{event}"
        h = header(
            "leap_" + stem.split("-")[0],
            "right",
            "openxr26",
            name,
            "Leap Motion controller (LeapJS Playback recording)",
            scene,
            source=dict(source, file=recording.name, metadata=meta),
            grasp=signal,
            segment={
                "from_s": round(float(track.t[pick[0]] - track.t[0]), 3),
                "to_s": round(float(track.t[pick[-1]] - track.t[0]), 3),
                "rule": f"from {SEGMENT_LEAD} s before Leap's {signal}Strength passes 0.1 to {HOLD} s after it reaches {RELEASE} "
                f"(or the release, when it falls back below {RELEASE}, if sooner), "
                f"at most {SEGMENT_SECONDS} s, every second frame",
            },
            filled=track.filled
            + ["joint orientations from the positions (not recorded)", "PALM: Leap's palmPosition"],
        )
        written.append(
            write_jsonl(out / f"{name}.jsonl", h, _frames(track.t[pick] - track.t[pick[0]], positions, quats))
        )
    return written


def copy_sources(out: Path) -> Path:
    """docs/real-hands-sources.md beside the logs as SOURCES.md (written aside, then renamed), so the corpus says where it comes from."""
    fd, tmp = tempfile.mkstemp(dir=out, prefix=".SOURCES.md.", suffix=".part")
    os.close(fd)
    shutil.copyfile(SOURCES, tmp)
    os.chmod(tmp, 0o644)
    os.replace(tmp, out / "SOURCES.md")
    return out / "SOURCES.md"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--leap", type=Path, required=True, help="folder of LeapJS Playback recordings (*.json.lz or *.json)"
    )
    parser.add_argument(
        "--handy", type=Path, required=True, help="folder with Handy-poses-left.js and Handy-poses-right.js"
    )
    parser.add_argument(
        "--handy-work", type=Path, required=True, help="folder of handy-work *.handpose files"
    )
    parser.add_argument("--out", type=Path, default=Path("tests/data/real_hands"))
    parser.add_argument(
        "--commits", nargs=3, default=["?", "?", "?"], metavar=("LEAP", "HANDY", "HANDY_WORK")
    )
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    leap_src = {
        "repository": "leapmotion/leapjs-playback",
        "commit": args.commits[0],
        "licence": "Apache-2.0",
    }
    handy_src = {"repository": "stewdio/handy.js", "commit": args.commits[1], "licence": "MIT"}
    work_src = {"repository": "AdaRoseCannon/handy-work", "commit": args.commits[2], "licence": "MIT"}
    written = []
    for side in ("right", "left"):
        poses = handy_poses(args.handy / f"Handy-poses-{side}.js")
        written.append(
            pose_set(
                args.out,
                poses,
                "stewdio",
                "Oculus Quest (WebXR hand input, via Handy.js)",
                dict(handy_src, file=f"src/Handy-poses-{side}.js"),
                f"handyjs_{side}_poses",
            )
        )
    work = [handy_work_pose(p, [p.stem]) for p in sorted(args.handy_work.glob("*.handpose"))]
    for k, side in enumerate(("left", "right")):
        written.append(
            pose_set(
                args.out,
                [w[k] for w in work],
                "adarosecannon",
                "Oculus Quest (WebXR hand input, via handy-work)",
                dict(work_src, file="poses/*.handpose"),
                f"handywork_{side}_poses",
            )
        )
    batch = HandBatch(HandEnvConfig(), num_envs=1)
    try:
        for stem in LEAP_MOTIONS:
            found = [p for p in (args.leap / f"{stem}.json.lz", args.leap / f"{stem}.json") if p.exists()]
            if not found:
                print(f"{args.leap}: no recording {stem}.json(.lz)", file=sys.stderr)
                return 2
            written += leap_motion(args.out, found[0], leap_src, batch)
    finally:
        batch.close()
    written.append(copy_sources(args.out))
    for path in written:
        print(f"{path}  {path.stat().st_size / 1024:.0f} KiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""A hand policy on an object as its file places it, and on a copy whose origin (and so the palm) is moved to
the object's centre of mass: where the two differ, the grasp fails by turning about the palm, not by slipping.

docs/envs.md ("Where the palm meets a shape") reads it for the novel hammer:

    .venv/bin/python tools/grasp_at_centre_of_mass.py --policy POLICY [--object envs/objects/hammer.xml]
        [--episodes 150] [--seed 1241] [--friction 0.6]

The copy shifts every geom of the object's body by minus its centre of mass (MuJoCo's, from the file's own
densities), so its shape, mass and inertia are the same; only where it sits under the palm changes. It is written
to a temporary folder and never replaces the file.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import mujoco
import numpy as np

from vrdemo.evaluation.protocol import run_eval


def centred_copy(source: Path, folder: Path) -> tuple[Path, np.ndarray]:
    """The object file with its body's geoms moved so its centre of mass is the body's origin; and that offset."""
    spec = mujoco.MjSpec.from_file(str(source))
    model = spec.compile()
    body = model.body("object").id
    com = model.body_ipos[body].copy()
    for geom in spec.body("object").geoms:
        geom.pos = np.asarray(geom.pos) - com
    out = folder / source.name
    out.write_text(spec.to_xml())
    return out, com


def success(policy: str, object_file: Path, episodes: int, seed: int, friction: float) -> float:
    report = run_eval("hand", policy, episodes, [seed], objects=[str(object_file)], friction=friction)
    return float(report.overall[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", required=True, help="A hand policy (policies/hand/vN or its hand.pt).")
    parser.add_argument("--object", type=Path, default=Path("envs/objects/hammer.xml"))
    parser.add_argument("--episodes", type=int, default=150)
    parser.add_argument("--seed", type=int, default=1241)
    parser.add_argument("--friction", type=float, default=0.6)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        centred, com = centred_copy(args.object, Path(tmp))
        as_placed = success(args.policy, args.object, args.episodes, args.seed, args.friction)
        at_com = success(args.policy, centred, args.episodes, args.seed, args.friction)
    n = args.episodes
    print(f"{args.object}: centre of mass {np.round(com * 100, 1).tolist()} cm from its origin")
    print(f"  as its file places it: {round(as_placed * n)} of {n} held ({as_placed:.1%})")
    print(f"  origin at its centre of mass: {round(at_com * n)} of {n} held ({at_com:.1%})")


if __name__ == "__main__":
    main()

"""Which way a novel object lies decides whether the hand holds it: success by the yaw of the object's awkward
part (a hammer's handle, a bottle's neck), for a hand policy and for the scripted expert, with straight distal
joints and with them curled as a person's are.

docs/results.md reads it for the hammer lying flat:

    .venv/bin/python tools/grasp_by_yaw.py [--policy POLICY] [--object envs/objects/hammer.xml]
        [--episodes 150] [--seed 1241] [--friction 0.6] [--curl 0.38]

The hand never moves in the hand stage, so the yaw is taken in the world, in which the palm is fixed (0 deg:
world +x). The expert closes its fingers with their distal joints all but straight; `--curl R` runs it again
with every distal target at R x its finger's proximal target, about what policies trained on human
demonstrations hold at the end of a grasp (0.38: a distal joint at its 0.84 rad limit when the proximal is at
2.2 rad).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from vrdemo.envs import stages
from vrdemo.envs.geometry import quat_to_mat
from vrdemo.envs.hand.expert import HandExpert, run_expert
from vrdemo.envs.objects import load_custom_object
from vrdemo.evaluation.protocol import policy_file
from vrdemo.policies.checkpoint import load_policy
from vrdemo.policies.episodes import evaluate

OCTANT = 45.0


def part_yaw(scene: dict, axis: np.ndarray) -> float:
    """The yaw (deg, [0, 360)) of the object's part `axis` (its own frame) as the scene places it."""
    direction = quat_to_mat(np.asarray(scene["quat"], float)) @ axis
    return float(np.degrees(np.arctan2(direction[1], direction[0])) % 360.0)


def by_octant(yaws: list[float], held: list[bool]) -> list[tuple[float, int, float]]:
    """(octant's lower yaw, episodes in it, share held) for each 45-deg octant; NaN where it has none."""
    yaw, ok = np.asarray(yaws) % 360.0, np.asarray(held, bool)
    rows = []
    for lo in np.arange(0.0, 360.0, OCTANT):
        inside = (yaw >= lo) & (yaw < lo + OCTANT)
        rows.append(
            (float(lo), int(inside.sum()), float(ok[inside].mean()) if inside.any() else float("nan"))
        )
    return rows


def curled_expert(ratio: float) -> type[HandExpert]:
    """The scripted expert with each distal target at `ratio` x its finger's proximal target."""

    class CurledExpert(HandExpert):
        def desired(self, obs, slots=None):
            theta = super().desired(obs, slots)
            theta[:, 5:8] = np.clip(theta[:, 2:5] * ratio, self.lo[5:8], self.hi[5:8])
            return theta

    return CurledExpert


def outcomes_of(args, env, expert_class=None) -> list[dict]:
    if expert_class is not None:
        return run_expert(env, args.episodes, seed=args.seed, expert_class=expert_class)
    net, _ = load_policy(policy_file(args.policy, "hand"), stage="hand")
    return evaluate(net, "hand", args.episodes, args.seed, env_config=env)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--policy", help="A hand policy (policies/hand/vN or its hand.pt); without it, the expert only."
    )
    parser.add_argument("--object", type=Path, default=Path("envs/objects/hammer.xml"))
    parser.add_argument("--episodes", type=int, default=150)
    parser.add_argument("--seed", type=int, default=1241)
    parser.add_argument("--friction", type=float, default=0.6)
    parser.add_argument("--curl", type=float, default=0.38, help="The curled expert's distal/proximal ratio.")
    args = parser.parse_args()
    _, kind = load_custom_object(args.object)
    if kind.awkward_axis is None:
        parser.error(f"{args.object}: names no vrdemo_awkward_axis, so it has no part to take the yaw of")
    env = stages.get("hand").sim_config()
    env.objects, env.friction = [str(args.object)], args.friction
    env.validate()
    runs: dict = {"expert": HandExpert, f"expert, distal curled x {args.curl}": curled_expert(args.curl)}
    if args.policy:
        runs = {"policy": None, **runs}
    print(f"{args.object}, friction {args.friction}: share held by the yaw of its awkward part (deg, world)")
    print(
        f"{'':34s}"
        + "".join(f"{f'{lo:.0f}-{lo + OCTANT:.0f}':>9s}" for lo in np.arange(0, 360, OCTANT))
        + "    all"
    )
    for name, expert_class in runs.items():
        outcomes = outcomes_of(args, env, expert_class)
        yaws = [part_yaw(o["scene"], kind.awkward_axis) for o in outcomes]
        held = [o["success"] for o in outcomes]
        cells = "".join(f"{rate:>9.0%}" for _, _, rate in by_octant(yaws, held))
        print(f"{name:34s}{cells}{np.mean(held):>7.1%}")


if __name__ == "__main__":
    main()

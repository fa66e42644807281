"""A human-like scripted operator for the hand stage: an anatomical hand moved with human timing.

The scripted operator of hand.py makes each pose by inverting the retargeting,
so ingest only ever meets hands that agree with its mapping. This one does not
look at the mapping at all. It has a hand of its own (`HandAnatomy`: size,
ranges, a relaxed hand's fan and curl, DIP following PIP at about two thirds, a
thumb that opposes by turning at its base) and a grasp plan (`GraspPlan`) with
human timing: a reaction delay, a preshape that opens the relaxed curl only
partly, a minimum-jerk closing movement that may hesitate half-way, overshoot and
settle, and now and then a re-grasp. A sphere is taken as a tripod or grabbed with
the whole hand, the index closing less than the others. It sees
the scene as a person does (which object, how it lies: the expert's choice of
grasp type), not the robot's joint targets. Ingest then has to retarget a hand
that was never made for its mapping; the episodes whose replay holds the object
are kept, as the paper kept its demonstrations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vrdemo.ingest.human_hand import BONES, KNUCKLES, THUMB_BASE, THUMB_BONES
from vrdemo.readers.skeletons import FINGERS

ABDUCTION_SHARE = {"index": -0.5, "middle": 0.0, "ring": 0.25, "little": 0.5}  # of the fan
CLOSING_LEAD = {"index": 0.05, "middle": 0.0, "ring": -0.04, "little": -0.08}  # index closes a little first
# A relaxed hand's knuckle flexion per finger, of the middle finger's: the curl cascades towards the
# little finger (real relaxed hands read so: the middle and ring curled, the index straighter).
RELAXED_CURL_SHARE = {"index": 0.55, "middle": 1.0, "ring": 1.15, "little": 1.3}
# The thumb metacarpal's direction in the hand frame (x forward, y back of the hand, z towards
# the little finger on a right hand): open, it points forward and out to the thumb's side;
# opposed, it has turned at its base to point palmwards and across, towards the fingers.
THUMB_OPEN = np.array([0.62, -0.2, -0.76])
THUMB_OPPOSED = np.array([0.55, -0.7, 0.45])


@dataclass
class HandAnatomy:
    """One person's hand."""

    scale: float = 1.0  # bone lengths relative to an adult hand (human_hand.BONES)
    rest_fan: float = 0.25  # rad between index and little finger, relaxed
    max_fan: float = 0.85  # rad, spread as wide as it goes
    mcp_max: float = 1.45  # rad, knuckle flexion in a fist
    pip_max: float = 1.75  # rad
    dip_ratio: float = 0.67  # DIP flexion per PIP flexion (the tendons couple them)
    rest_curl: float = 0.12  # rad of PIP flexion of a relaxed, open hand
    thumb_open: float = 0.15  # opposition (0..1) of a relaxed thumb
    relaxed_mcp: float = 0.0  # rad of the middle finger's knuckle flexion while the hand hangs relaxed
    relaxed_pip: float = 0.0  # rad of its PIP flexion beyond rest_curl, likewise

    @classmethod
    def draw(cls, rng: np.random.Generator) -> "HandAnatomy":
        return cls(
            scale=float(rng.uniform(0.88, 1.12)),
            rest_fan=float(rng.uniform(0.12, 0.35)),
            max_fan=float(rng.uniform(0.7, 0.95)),
            mcp_max=float(rng.uniform(1.3, 1.6)),
            pip_max=float(rng.uniform(1.6, 1.9)),
            dip_ratio=float(rng.uniform(0.6, 0.75)),
            rest_curl=float(rng.uniform(0.05, 0.25)),
            thumb_open=float(rng.uniform(0.05, 0.25)),
            relaxed_mcp=float(rng.uniform(0.15, 0.65)),
            relaxed_pip=float(rng.uniform(0.15, 0.55)),
        )


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def hand_joints(
    anatomy: HandAnatomy,
    grip: np.ndarray,
    fan: np.ndarray,
    opposition: np.ndarray,
    hand: str = "right",
    relaxed: np.ndarray | None = None,
    index_reach: float = 1.0,
    converging: float = 0.5,
) -> dict[str, np.ndarray]:
    """{canonical joint: (T, 3)} in the hand frame for (T,) grip 0..1, fan 0..1 and thumb opposition 0..1.

    `relaxed` (T,) 0..1: how much of the anatomy's relaxed curl the open hand still holds (none if not given);
    `index_reach`: the index finger's share of the grip; `converging`: how much the fan narrows as the hand closes."""
    a = anatomy
    t = len(grip)
    joints: dict[str, np.ndarray] = {"wrist": np.zeros((t, 3))}
    converge = 1.0 - converging * np.clip(grip, 0, 1)  # fingers come together as they close
    spread = (a.rest_fan + np.clip(fan, 0, 1) * (a.max_fan - a.rest_fan)) * converge
    held = np.zeros(t) if relaxed is None else np.clip(relaxed, 0.0, 1.0)
    for finger in FINGERS:
        reach = index_reach if finger == "index" else 1.0
        g = np.clip(grip * reach * (1 + CLOSING_LEAD[finger]), 0.0, 1.1)
        curl_mcp = held * a.relaxed_mcp * RELAXED_CURL_SHARE[finger]
        curl_pip = a.rest_curl + held * a.relaxed_pip * RELAXED_CURL_SHARE[finger]
        mcp = curl_mcp + g * (a.mcp_max - curl_mcp)
        pip = curl_pip + g * (a.pip_max - curl_pip)
        bends = (mcp, pip, a.dip_ratio * pip)
        abduction = ABDUCTION_SHARE[finger] * spread
        point = np.tile(np.asarray(KNUCKLES[finger]) * a.scale, (t, 1))
        joints[f"{finger}_proximal"] = point.copy()
        phi: np.ndarray = np.zeros(t)
        for name, length, bend in zip(("intermediate", "distal", "tip"), BONES[finger], bends):
            phi = phi + bend
            direction = np.stack(
                [np.cos(phi) * np.cos(abduction), -np.sin(phi), np.cos(phi) * np.sin(abduction)], axis=1
            )
            point = point + length * a.scale * direction
            joints[f"{finger}_{name}"] = point.copy()
    o = np.clip(opposition, 0, 1)[:, None]
    base_dir = _unit((1 - o) * _unit(THUMB_OPEN) + o * _unit(THUMB_OPPOSED))
    # the thumb's joints bend towards the palm's middle, about an axis across the thumb
    towards_palm = _unit(
        np.array([0.2, -1.0, 0.6])
        - np.sum(np.array([0.2, -1.0, 0.6]) * base_dir, axis=1, keepdims=True) * base_dir
    )
    flex = np.clip(grip, 0, 1.1) * 0.6 * o[:, 0] + 0.1
    angles = (np.zeros(t), flex, 2.0 * flex)
    point = np.tile(THUMB_BASE * a.scale, (t, 1))
    joints["thumb_metacarpal"] = point.copy()
    for name, length, angle in zip(("proximal", "distal", "tip"), THUMB_BONES, angles):
        direction = np.cos(angle)[:, None] * base_dir + np.sin(angle)[:, None] * towards_palm
        point = point + length * a.scale * direction
        joints[f"thumb_{name}"] = point.copy()
    if hand == "left":
        joints = {k: v * np.array([1.0, 1.0, -1.0]) for k, v in joints.items()}
    return joints


def minimum_jerk(s: np.ndarray) -> np.ndarray:
    """0..1 -> 0..1 with zero speed and acceleration at both ends (a reaching movement's profile)."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)


@dataclass
class GraspPlan:
    """When the operator does what, relative to the first frame (s)."""

    fan: float  # the fan the operator shapes for this object (0 fingers as relaxed, 1 wide)
    reaction: float  # before anything moves
    preshape: float  # how long the fan and the thumb take to shape
    close_start: float
    close_time: float  # the closing movement's duration, hesitation aside
    overshoot: float  # grip beyond the hold, then settled back
    hold: float  # the grip held
    hesitation: tuple[float, float] | None  # (at which share of the closing, how long) a pause
    regrasp: tuple[float, float] | None  # (when after closing, how far it opens) a second try
    opening: float = 1.0  # the share of the relaxed curl the preshape takes out (people rarely open fully)
    whole_hand: bool = False  # a sphere grabbed with the whole hand, fingers around it, not a tripod
    index_reach: float = 1.0  # the index finger's share of the grip (a whole-hand grab's index stops short)

    @classmethod
    def draw(cls, rng: np.random.Generator, wanted_spread: float, kind: str | None = None) -> "GraspPlan":
        """A plan for a grasp whose robot spread the operator sees it needs (0 cylinder, pi/3 tripod, pi/2 opposed),
        of an object of `kind` (a sphere may be grabbed with the whole hand)."""
        reaction = float(np.clip(rng.normal(0.24, 0.06), 0.12, 0.45))
        fan = float(np.clip(wanted_spread / (np.pi / 2) * rng.uniform(0.85, 1.15), 0.0, 1.0))
        opening = float(rng.uniform(0.2, 1.0))
        whole_hand = kind == "sphere" and bool(rng.uniform() < 0.5)
        if whole_hand:
            fan = float(rng.uniform(0.55, 1.0))
        return cls(
            fan=fan,
            reaction=reaction,
            preshape=float(rng.uniform(0.2, 0.35)),
            close_start=reaction + float(rng.uniform(0.05, 0.2)),
            close_time=float(rng.uniform(0.45, 0.8)),
            overshoot=float(rng.uniform(0.0, 0.08)),
            hold=float(rng.uniform(0.9, 1.0)),
            hesitation=(float(rng.uniform(0.3, 0.6)), float(rng.uniform(0.08, 0.2)))
            if rng.uniform() < 0.35
            else None,
            regrasp=(float(rng.uniform(0.05, 0.15)), float(rng.uniform(0.4, 0.6)))
            if rng.uniform() < 0.12
            else None,
            opening=opening,
            whole_hand=whole_hand,
            index_reach=float(rng.uniform(0.75, 0.9)) if whole_hand else 1.0,
        )

    def grip(self, t: np.ndarray) -> np.ndarray:
        """(T,) grip at times t (s from the first frame)."""
        local = t - self.close_start
        if self.hesitation is not None:
            at, pause = self.hesitation
            stop = at * self.close_time
            local = np.where(local > stop, np.maximum(stop, local - pause), local)
        peak = self.hold + self.overshoot
        g = peak * minimum_jerk(local / self.close_time)
        settle = np.clip((local - self.close_time) / 0.15, 0.0, 1.0)
        g = np.where(local > self.close_time, peak - (peak - self.hold) * minimum_jerk(settle), g)
        if self.regrasp is not None:
            after, depth = self.regrasp
            begin = self.close_time + 0.15 + after
            opening = minimum_jerk((local - begin) / 0.15)
            closing = minimum_jerk((local - begin - 0.15) / 0.25)
            g = g - (self.hold - depth) * (opening - closing)
        return g

    def fan_at(self, t: np.ndarray) -> np.ndarray:
        return self.fan * minimum_jerk((t - self.reaction) / self.preshape)

    def relaxed_at(self, t: np.ndarray) -> np.ndarray:
        """(T,) the share of the relaxed curl held: all of it while the operator watches, less after the preshape."""
        return 1.0 - self.opening * minimum_jerk((t - self.reaction) / self.preshape)

    def joints(self, anatomy: HandAnatomy, t: np.ndarray, hand: str = "right") -> dict[str, np.ndarray]:
        """The hand this plan makes at times t (s from the first frame)."""
        return hand_joints(
            anatomy,
            self.grip(t),
            self.fan_at(t),
            self.opposition(t, anatomy),
            hand,
            relaxed=self.relaxed_at(t),
            index_reach=self.index_reach,
            converging=0.2 if self.whole_hand else 0.5,  # fingers stay apart around a ball
        )

    def opposition(self, t: np.ndarray, anatomy: HandAnatomy) -> np.ndarray:
        """The thumb turns towards the fingers with the preshape, then all the way with the grip."""
        shaped = anatomy.thumb_open + (0.45 - anatomy.thumb_open) * minimum_jerk(
            (t - self.reaction) / self.preshape
        )
        return shaped + (1.0 - shaped) * np.clip(self.grip(t) / max(self.hold, 1e-6), 0.0, 1.0)

"""The BarrettHand BH8-282 as a `RobotHand`: the hand both stages drive, described once."""

from __future__ import annotations

from vrdemo.envs.robot_hand import RobotHand

BARRETT_HAND = RobotHand(
    name="barrett_hand",
    mjcf="barrett_hand.xml",
    joints=("f1_spread", "f2_spread", "f1_prox", "f2_prox", "f3_prox", "f1_dist", "f2_dist", "f3_dist"),
    fingers=("f1", "f2", "f3"),
    touch_sensors=("f1_bumper", "f2_bumper", "f3_bumper"),
    coupled=(
        (5, 2),
        (6, 3),
        (7, 4),
    ),  # each distal joint follows its finger's proximal one (the real hand's ~1/3)
)
HAND_JOINTS = BARRETT_HAND.joints
BUMPERS = BARRETT_HAND.touch_sensors

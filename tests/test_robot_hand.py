"""The robot-hand description: the BarrettHand written once, and a two-finger gripper swapped in.

The toy stage below is built from nothing but a `RobotHand` (its MJCF, joints and touch sensors):
its observation is named from the description and read back by name, its actions are the
description's joints, its targets move by eq. (1) within the MJCF's ranges, and it trains and is
evaluated through the library's own entry points.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
import pytest

from vrdemo.config import from_dict
from vrdemo.envs import stages
from vrdemo.envs.actions import apply_actions, hand_targets_step
from vrdemo.envs.hand.model import BARRETT_HAND, HAND_JOINTS
from vrdemo.envs.hand.sim import OBS_NAMES
from vrdemo.envs.observation import group
from vrdemo.envs.robot_hand import RobotHand
from vrdemo.evaluation.protocol import run_eval
from vrdemo.policies.config import TrainConfig
from vrdemo.policies.run import train_stage

GRIPPER_XML = """<mujoco model="toy gripper">
  <compiler angle="radian"/>
  <worldbody>
    <body name="palm">
      <body name="left"><joint name="left_close" type="hinge" axis="0 1 0" range="0 1.2"/>
        <geom size="0.01 0.04" type="capsule"/><site name="left_tip" size="0.01"/></body>
      <body name="right" pos="0.06 0 0"><joint name="right_close" type="hinge" axis="0 -1 0" range="0 0.9"/>
        <geom size="0.01 0.04" type="capsule"/><site name="right_tip" size="0.01"/></body>
    </body>
  </worldbody>
  <sensor><touch name="left_touch" site="left_tip"/><touch name="right_touch" site="right_tip"/></sensor>
</mujoco>
"""
STEP = 0.15  # rad a decision moves a target
TOLERANCE = 0.12  # success: every joint this close to the width it is asked for


def test_the_barrett_hand_is_described_once():
    assert BARRETT_HAND.joints == HAND_JOINTS and BARRETT_HAND.num_joints == 8
    assert list(BARRETT_HAND.observation_names) == OBS_NAMES[:19]  # contacts, joints, forces lead the 38
    assert len(OBS_NAMES) == 38 and stages.HAND.robot_type == BARRETT_HAND.name
    lo, hi = BARRETT_HAND.limits()
    assert lo.shape == hi.shape == (8,) and (hi > lo).all()
    # the coupling: each distal target follows its proximal one, as the slices 5:8 <- 2:5 did
    tau = np.tile(np.linspace(0.1, 1.5, 8), (3, 1))
    coupled = BARRETT_HAND.couple(tau.copy(), 0.35, lo, hi)
    assert np.array_equal(coupled[:, 5:8], np.clip(tau[:, 2:5] * 0.35, lo[5:8], hi[5:8]))
    assert np.array_equal(coupled[:, :5], tau[:, :5])
    assert np.array_equal(BARRETT_HAND.couple(tau.copy(), 0.0, lo, hi), tau)


def test_a_bad_description_is_refused():
    with pytest.raises(ValueError, match="2 fingers for 1 touch sensors"):
        RobotHand("g", "g.xml", ("a", "b"), ("l", "r"), ("l_touch",))
    with pytest.raises(ValueError, match="not joint indices"):
        RobotHand("g", "g.xml", ("a", "b"), ("l",), ("l_touch",), coupled=((2, 0),))


@dataclass
class PinchSpawn:
    width: tuple[float, float] = (0.3, 0.85)


@dataclass
class PinchConfig:
    steps: int = 8
    spawn: PinchSpawn = field(default_factory=PinchSpawn)

    def validate(self) -> None:
        pass


@dataclass
class PinchScene:
    width: float

    def to_dict(self) -> dict:
        return {"width": self.width}

    @classmethod
    def from_dict(cls, data: dict) -> PinchScene:
        return cls(float(data["width"]))


def pinch_stage(gripper: RobotHand) -> stages.StageSpec:
    """A stage made from a hand description: close every finger to the width the scene asks for."""
    names = (*gripper.observation_names, "target.width")
    joints, contacts, target = group(names, "joint"), group(names, "contact"), group(names, "target")
    lo, hi = gripper.limits()

    class PinchBatch:
        state_fields = ("tau", "width", "step_count")

        def __init__(self, config: PinchConfig, num_envs: int, nthread: int | None = None):
            self.config, self.num_envs = config, num_envs
            self.tau = np.zeros((num_envs, gripper.num_joints))
            self.width = np.zeros(num_envs)
            self.step_count = np.zeros(num_envs, np.int64)
            self.scenes: list[PinchScene | None] = [None] * num_envs

        def sample_scene(self, rng: np.random.Generator) -> PinchScene:
            return PinchScene(float(rng.uniform(*self.config.spawn.width)))

        def reset(self, i: int, scene: PinchScene) -> None:
            self.scenes[i] = scene
            self.tau[i], self.width[i], self.step_count[i] = lo, scene.width, 0

        def error(self) -> np.ndarray:
            return np.abs(np.minimum(self.width[:, None], hi) - self.tau).max(axis=1)

        def observe(self) -> np.ndarray:
            obs = np.zeros((self.num_envs, len(names)), np.float32)
            obs[:, joints] = self.tau
            obs[:, contacts] = self.tau >= np.minimum(self.width[:, None], hi) - TOLERANCE
            obs[:, target] = self.width[:, None]
            return obs

        def step(self, actions: np.ndarray) -> SimpleNamespace:
            before = self.error()
            self.tau = hand_targets_step(self.tau, actions, STEP, lo, hi, gripper)
            self.step_count += 1
            after = self.error()
            terminated = self.step_count >= self.config.steps
            success = terminated & (after < TOLERANCE)
            return SimpleNamespace(
                obs=self.observe(),
                reward=(before - after) + success,
                terminated=terminated,
                truncated=np.zeros_like(terminated),
                success=success,
            )

        def get_state(self) -> dict:
            return {
                "arrays": {k: getattr(self, k).copy() for k in self.state_fields},
                "scenes": [s.to_dict() for s in self.scenes],
            }

        def set_state(self, saved: dict) -> None:
            self.scenes = [PinchScene.from_dict(s) for s in saved["scenes"]]
            for k in self.state_fields:
                setattr(self, k, saved["arrays"][k].copy())

        def close(self) -> None:
            pass

    return stages.StageSpec(
        name="pinch",
        sim=PinchBatch,
        scene=PinchScene,
        sim_config=PinchConfig,
        scene_config=PinchSpawn,
        obs_names=names,
        action_names=gripper.joints,
        branches=(3,) * gripper.num_joints,
        group_key="size",
        outcome=lambda sim, i: {"size": "wide" if sim.scenes[i].width > 0.6 else "narrow"},
        robot_type=gripper.name,
    )


def test_a_two_finger_gripper_description_makes_a_stage_that_trains(tmp_path):
    (tmp_path / "gripper.xml").write_text(GRIPPER_XML)
    gripper = RobotHand(
        "toy_gripper",
        str(tmp_path / "gripper.xml"),
        ("left_close", "right_close"),
        ("left", "right"),
        ("left_touch", "right_touch"),
    )
    assert gripper.joint_ranges() == {"left_close": (0.0, 1.2), "right_close": (0.0, 0.9)}
    assert gripper.observation_names == (
        "contact.left",
        "contact.right",
        "joint.left_close",
        "joint.right_close",
        "force.left_close",
        "force.right_close",
    )
    spec = pinch_stage(gripper)
    lo, hi = gripper.limits()
    assert np.array_equal(hand_targets_step(lo.copy(), np.array([1, 1]), 5.0, lo, hi, gripper), hi)
    assert np.array_equal(apply_actions(lo.copy(), np.array([1, 0]), STEP, lo, hi), [STEP, 0.0])

    sim, rng = spec.make_sim(2000), np.random.default_rng(0)
    for i in range(sim.num_envs):
        sim.reset(i, sim.sample_scene(rng))
    for _ in range(sim.config.steps):
        result = sim.step(rng.integers(0, 3, (sim.num_envs, 2)))
    chance = float(result.success.mean())
    assert chance < 0.2

    stages.register(spec)
    try:
        config = from_dict(
            TrainConfig,
            {
                "stage": "pinch",
                "algorithm": "ppo",
                "max_steps": 16384,
                "num_envs": 16,
                "checkpoint_every": 10**9,
                "eval_episodes": 64,
                "network": {"lstm": False, "hidden_units": 32},
                "pretrain": {"epochs": 0},
                "ppo": {"learning_rate": 3e-3, "buffer_size": 1024, "time_horizon": 16, "batch_size": 128},
            },
        )
        config.validate()
        run = train_stage(config, run_name="gripper")
        assert (run.version / "pinch.pt").is_file() and set(run.eval_by_group) == {"wide", "narrow"}
        report = run_eval("pinch", run.version, episodes=64, seeds=(3, 4))
        assert report.overall[0] > chance + 0.3, (chance, report.overall)
    finally:
        stages.unregister("pinch")

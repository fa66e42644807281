"""The stage registry: lookups, and a third stage added from outside the package.

The toy stage below is everything a new stage brings (a batched sim, its scene,
its config, one `StageSpec`); training and evaluation then run on it through
the library's own entry points (`train_stage`, `run_eval`), with no change to them.
"""

from __future__ import annotations

import copy
import dataclasses
import json
from dataclasses import asdict, dataclass, field
from types import SimpleNamespace

import numpy as np
import pytest

from vrdemo.config import ConfigError, from_dict
from vrdemo.envs import stages
from vrdemo.envs.pictures import stage_pictures
from vrdemo.envs.stage_commands import continuous_to_discrete
from vrdemo.envs.stages import StageSpec
from vrdemo.evaluation.protocol import run_eval
from vrdemo.policies.config import TrainConfig
from vrdemo.policies.run import train_stage

STEP = 0.25  # how far one action moves the point
TOLERANCE = 0.2  # success: the point ends this close to its target


@dataclass
class ReachSpawn:
    target: tuple[float, float] = (-1.0, 1.0)


@dataclass
class ReachConfig:
    steps: int = 8
    dt_fixed: float = 0.1  # seconds per decision (a recorded log is sampled at this rate)
    spawn: ReachSpawn = field(default_factory=ReachSpawn)

    def validate(self) -> None:
        if self.steps < 1:
            raise ConfigError("steps must be at least 1")


@dataclass
class ReachScene:
    target: float

    @property
    def side(self) -> str:
        return "left" if self.target < 0 else "right"

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "ReachScene":
        return cls(float(data["target"]))


class ReachBatch:
    """N points on a line, each to be moved onto its target: one branch (keep, +, -), `steps` decisions."""

    state_fields = ("x", "target", "step_count")

    def __init__(self, config: ReachConfig, num_envs: int, nthread: int | None = None):
        self.config, self.num_envs = config, num_envs
        self.x = np.zeros(num_envs)
        self.target = np.zeros(num_envs)
        self.step_count = np.zeros(num_envs, np.int64)
        self.scenes: list[ReachScene | None] = [None] * num_envs

    def sample_scene(self, rng: np.random.Generator) -> ReachScene:
        return ReachScene(float(rng.uniform(*self.config.spawn.target)))

    def reset(self, i: int, scene: ReachScene) -> None:
        self.scenes[i] = scene
        self.x[i], self.target[i], self.step_count[i] = 0.0, scene.target, 0

    def observe(self) -> np.ndarray:
        return np.column_stack([self.x, self.target - self.x]).astype(np.float32)

    def step(self, actions: np.ndarray) -> SimpleNamespace:
        before = np.abs(self.target - self.x)
        self.x = np.clip(self.x + np.array([0.0, STEP, -STEP])[actions[:, 0]], -1.5, 1.5)
        self.step_count += 1
        after = np.abs(self.target - self.x)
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
        self.scenes = [ReachScene.from_dict(s) for s in saved["scenes"]]
        for k in self.state_fields:
            setattr(self, k, copy.deepcopy(saved["arrays"][k]))

    def close(self) -> None:
        pass


REACH = StageSpec(
    name="reach1d",
    sim=ReachBatch,
    scene=ReachScene,
    sim_config=ReachConfig,
    scene_config=ReachSpawn,
    obs_names=("x", "target_offset"),
    action_names=("move",),
    branches=(3,),
    group_key="side",
    outcome=lambda sim, i: {"side": sim.scenes[i].side},
    rates=lambda outcomes: {"ended_right": float(np.mean([o["side"] == "right" for o in outcomes]))},
)


def reach_expert(config: ReachConfig, episodes: int, seed: int) -> list[dict]:
    """The toy stage's scripted expert: step toward the target while it is more than half a step away."""
    sim, rng = ReachBatch(config, episodes), np.random.default_rng(seed)
    for i in range(episodes):
        sim.reset(i, sim.sample_scene(rng))
    for _ in range(config.steps):
        offset = sim.observe()[:, 1]
        actions = np.where(offset > STEP / 2, 1, np.where(offset < -STEP / 2, 2, 0))[:, None]
        result = sim.step(actions)
    return [{"side": s.side, "success": bool(ok)} for s, ok in zip(sim.scenes, result.success)]


def random_policy_success(episodes: int = 2000) -> float:
    sim, rng = ReachBatch(ReachConfig(), episodes), np.random.default_rng(0)
    for i in range(episodes):
        sim.reset(i, sim.sample_scene(rng))
    for _ in range(sim.config.steps):
        result = sim.step(rng.integers(0, 3, (episodes, 1)))
    return float(result.success.mean())


@pytest.fixture
def reach_stage():
    stages.register(REACH)
    yield REACH
    stages.unregister(REACH.name)


def test_the_two_stages_and_a_clear_error_for_an_unknown_one():
    assert stages.names()[:2] == ("hand", "lift")
    assert stages.get("hand") is stages.HAND and stages.get("lift").skill_stage == stages.HAND.name
    assert (stages.HAND.obs_size, stages.LIFT.obs_size) == (38, 36)
    assert stages.HAND.train_config.name == "hand.yaml" and stages.HAND.train_config.is_file()
    with pytest.raises(ConfigError, match=r"unknown stage 'grasp'; known stages: hand, lift"):
        stages.get("grasp")
    with pytest.raises(ValueError, match="already registered"):
        stages.register(stages.HAND)


def test_train_config_refuses_an_unregistered_stage():
    with pytest.raises(ConfigError, match="reach1d"):
        from_dict(TrainConfig, {"stage": "reach1d"}).validate()


def test_a_registered_toy_stage_trains_and_evaluates_through_the_library(reach_stage, tmp_path):
    assert "reach1d" in stages.names()
    config = from_dict(
        TrainConfig,
        {
            "stage": "reach1d",
            "algorithm": "ppo",
            "max_steps": 12288,
            "num_envs": 16,
            "checkpoint_every": 10**9,
            "eval_episodes": 64,
            "network": {"lstm": False, "hidden_units": 32},
            "pretrain": {"epochs": 0},
            "ppo": {"learning_rate": 3e-3, "buffer_size": 1024, "time_horizon": 16, "batch_size": 128},
        },
    )
    config.validate()
    run = train_stage(config, run_name="toy")
    assert run.version.parent.name == "reach1d" and (run.version / "reach1d.pt").is_file()
    assert set(run.eval_by_group) == {"left", "right"}
    chance = random_policy_success()
    assert chance < 0.35 and run.eval_success > chance + 0.3, (chance, run.eval_success)

    report = run_eval("reach1d", run.version, episodes=64, seeds=(3, 4))
    assert report.stage == "reach1d" and len(report.per_seed) == 2
    assert set(report.groups) == {"left", "right"}
    assert report.overall[0] > chance + 0.3
    assert list(report.extra) == ["ended_right"] and 0 < report.extra["ended_right"][0] < 1
    assert "columns per side" in report.markdown()
    # The same run evaluated again gives the same numbers (scenes and sampling are seeded).
    assert run_eval("reach1d", run.version, episodes=64, seeds=(3, 4)).per_seed == report.per_seed

    # The stage's own parts: no scripted expert, command rule or pictures until its spec gives them.
    with pytest.raises(ConfigError, match="the reach1d stage has no scripted expert"):
        run_eval("reach1d", run.version, episodes=8, seeds=(3,), expert=True)
    with pytest.raises(ValueError, match="stage 'reach1d' has no continuous command rule"):
        continuous_to_discrete("reach1d", np.zeros((1, 1)), np.zeros((1, 1)))
    with pytest.raises(ConfigError, match="no pictures for the reach1d stage"):
        stage_pictures("reach1d", tmp_path)
    stages.unregister(REACH.name)
    stages.register(dataclasses.replace(REACH, expert=reach_expert))
    beside = run_eval("reach1d", run.version, episodes=64, seeds=(3, 4), expert=True)
    assert set(beside.expert) == {"all", "left", "right"} and beside.expert["all"][0] == 1.0
    assert beside.per_seed == report.per_seed


def test_the_hand_facts_have_one_source():
    """Joint ranges come from the MJCF, initial targets from HandEnvConfig, and the report's tau is the sim's own eq. (1)."""
    from vrdemo.dataset.hand import hand_tau
    from vrdemo.envs.hand.config import HandEnvConfig
    from vrdemo.envs.hand.model import HAND_JOINTS, hand_joint_ranges
    from vrdemo.envs.hand.sim import HandBatch
    from vrdemo.envs.lift.config import LiftEnvConfig
    from vrdemo.ingest.retarget import ROBOT_JOINTS, ROBOT_RANGES

    config = HandEnvConfig(fingertip_coupling=0.35)
    sim = HandBatch(config, num_envs=1, nthread=1)
    try:
        assert ROBOT_JOINTS == HAND_JOINTS and ROBOT_RANGES == hand_joint_ranges()
        assert np.array_equal(np.array(list(ROBOT_RANGES.values())), np.column_stack([sim.lo, sim.hi]))
        assert LiftEnvConfig().hand_initial_targets == HandEnvConfig().initial_targets
        sim.reset(0, sim.sample_scene(np.random.default_rng(0)))
        actions = np.random.default_rng(1).integers(0, 3, (60, 8))
        # close the proximal joints into their limits, so the coupling and the clipping both act
        actions[:40, 2:5] = 1
        expected = []
        for a in actions:
            expected.append(sim.targets[0].copy())
            sim.apply_actions(a[None])
    finally:
        sim.close()
    dataset = SimpleNamespace(env_parameters={"hand_env": {"fingertip_coupling": 0.35}})
    tau = hand_tau(dataset, actions)
    assert np.array_equal(tau, np.array(expected))
    assert tau[:, 5:8].max() > 0 and np.allclose(tau[1:, 5:8], np.minimum(tau[1:, 2:5] * 0.35, 0.84))


def test_the_per_stage_pieces_of_the_layers_above_cover_the_recorded_stages():
    """Ingest, augment, the dataset tools and live recording take each stage's part from their own registries."""
    from vrdemo.augment import stages as augment_stages
    from vrdemo.dataset import stages as dataset_stages
    from vrdemo.ingest import stages as ingest_stages
    from vrdemo.policies.stage_env import StageEnv
    from vrdemo.readers.raw_log import DEFAULT_INPUTS, INPUT_KINDS
    from vrdemo.record import stages as record_stages

    recorded = {stages.HAND.name, stages.LIFT.name}
    for pieces in (
        augment_stages.names(),
        dataset_stages.names(),
        ingest_stages.names(),
        record_stages.names(),
    ):
        assert set(pieces) == recorded
    assert dataset_stages.get(stages.LIFT.name).position_command == 3
    assert dataset_stages.get("no such stage").episode_plots is None  # the generic plots
    # The log format's own vocabulary (readers cannot import envs) agrees with the registry.
    assert all(stages.get(s).operator_input == kind for s, kind in DEFAULT_INPUTS.items())
    assert {stages.get(s).operator_input for s in stages.names()} <= set(INPUT_KINDS)
    with pytest.raises(ConfigError, match="known stages: hand, lift"):
        StageEnv("arm", 1, 0)


# The toy stage's part of ingest: a controller log whose x moves the point, one STEP per decision.
def reach_demonstration(log, config):
    """Decision k's command is the controller's x in the latest frame at or before t_0 + k dt (sample and hold)."""
    from vrdemo.ingest.demonstration import Demonstration

    stream, env = log.stream, config.env_config(REACH_RECORDED.name)
    at = np.searchsorted(stream.t, stream.t[0] + np.arange(env.steps) * env.dt_fixed + 1e-9, side="right") - 1
    x = stream.position[np.clip(at, 0, len(stream.t) - 1), 0]
    return Demonstration(log, REACH_RECORDED.name, env.steps, controller=np.column_stack([x, x, x]))


def _move(command: float, x: float) -> int:
    """The toy's discretization: one STEP towards the command, or keep."""
    move = command - x
    return 1 if move > STEP / 2 else 2 if move < -STEP / 2 else 0


def _reach_episode(scene: ReachScene, moves: np.ndarray, continuous: np.ndarray, demo=None):
    """The toy env stepped through `moves` from `scene`: an episode as ingest and augment write them."""
    from vrdemo.ingest.replay import Episode

    sim = ReachBatch(ReachConfig(), 1)
    sim.reset(0, scene)
    obs, rewards, dones = [], [], []
    for action in moves:
        obs.append(sim.observe()[0])
        result = sim.step(np.array([[action]]))
        rewards.append(result.reward[0])
        dones.append(result.terminated[0])
    success = bool(result.success[0])
    info = {"side": scene.side} | ({} if success else {"failure": "missed the target"})
    return Episode(
        demo,
        scene.to_dict(),
        np.array(obs, np.float32),
        np.asarray(moves, np.int64).reshape(-1, 1),
        continuous.astype(np.float32),
        np.array(rewards, np.float32),
        np.array(dones, bool),
        np.ones(len(moves), bool),
        success,
        info,
    )


def reach_replay(demos, config):
    episodes = []
    for demo in demos:
        scene, x = ReachScene.from_dict(demo.log.header.scene), 0.0
        moves = []
        for k in range(demo.decisions):  # the controller's x, discretized against where the point is
            moves.append(_move(demo.controller[k, 0], x))
            x = float(np.clip(x + (0.0, STEP, -STEP)[moves[-1]], -1.5, 1.5))
        episodes.append(_reach_episode(scene, np.array(moves), demo.controller[:, :1], demo))
    return episodes


def reach_follow(episode, log, ready: int) -> int:
    """The toy's part of live recording: step the decisions the frames so far make final."""
    from vrdemo.record.live import Outcome

    demo, sim, stepped = reach_demonstration(log, episode.config), episode.batch, 0
    for k in range(episode.decided, min(ready, demo.decisions)):
        actions = episode.drive(k, np.array([[_move(demo.controller[k, 0], sim.x[0])]]))
        result = sim.step(actions)
        episode.actions.append(actions[0])
        stepped += 1
        if result.terminated[0]:
            episode.outcome = Outcome(bool(result.success[0]), k + 1, {"side": sim.scenes[0].side})
            break
    return stepped


def reach_augment(sources, usable, wanted, env, config, progress):
    """The toy stage's augmenter: a source's moves replayed towards new targets, kept where they still reach."""
    from vrdemo.augment.sources import SourceReport, generate_rounds, generated_meta
    from vrdemo.dataset.loading import stage_frames

    reports, recorded = [], []
    for pos, want in zip(usable, wanted):
        episode = sources.indices[pos]
        reports.append(SourceReport(episode, ReachScene.from_dict(sources.scene(pos)).side, want))
        frames = sources.ds.episode_frames(episode)
        _, discrete, continuous = stage_frames(sources.ds, frames).complete(sources.ds.root)
        recorded.append((discrete.reshape(-1), continuous))

    def draw(s, rng):
        return (s, ReachScene(float(rng.uniform(0.4, 1.1)))), None

    def replay(candidates):
        return [_reach_episode(scene, *recorded[s]) for s, scene in candidates]

    def describe(s, candidate, ep, index):
        return generated_meta(
            ep, reports[s].episode, sources.meta(usable[s]), index, {"target": candidate[1].target}
        )

    generated, replayed = generate_rounds(reports, config, draw, replay, describe, progress)
    return reports, generated, replayed


REACH_RECORDED = dataclasses.replace(
    REACH,
    name="reach1d-rec",
    operator_input="controller",
    continuous_names=("controller.x",),
    environment_names=("target_offset",),
    robot_type="point",
)


def _reach_log(path, target: float, moves: list[float]):
    from vrdemo.readers.jsonl import write_jsonl

    header = {
        "stage": REACH_RECORDED.name,
        "input": "controller",
        "device": "quest3",
        "operator": "toy",
        "hand": "right",
        "controller_frame": "tracking_origin",
        "scene": {"target": target},
    }
    x, frames = 0.0, []
    for k, move in enumerate([0.0, *moves]):
        x += move
        for j in range(5):  # 50 Hz, a decision every 0.1 s
            t = 0.1 * k + 0.02 * j
            frames.append(
                {"t": round(t, 4), "pose": [x, 1.0, -0.3, 0, 0, 0, 1], "tracked": True, "buttons": {}}
            )
    return write_jsonl(path, header, frames)


def test_a_registered_toy_stage_is_ingested_scored_and_augmented_through_the_library(tmp_path):
    """With its env spec and its parts of ingest and augment registered, the toy stage's controller logs
    become a versioned LeRobot dataset through `ingest`; `vrdemo quality` scores it with the generic
    scores and `augment` multiplies it, with no change to the library."""
    from vrdemo.augment import AugmentConfig, augment
    from vrdemo.augment import stages as augment_stages
    from vrdemo.dataset.loading import open_dataset
    from vrdemo.dataset.quality import assess
    from vrdemo.ingest import stages as ingest_stages
    from vrdemo.ingest.pipeline import IngestConfig, ingest

    name = REACH_RECORDED.name
    stages.register(REACH_RECORDED)
    ingest_stages.register(name, ingest_stages.IngestStage(reach_demonstration, reach_replay))
    augment_stages.register(name, augment_stages.AugmentStage(reach_augment, env_field="reach_env"))
    try:
        logs = tmp_path / "logs"
        logs.mkdir()
        _reach_log(logs / "right.jsonl", 0.75, [STEP, STEP, STEP] + [0.0] * 5)  # reaches its target
        _reach_log(logs / "left.jsonl", -1.0, [STEP] * 8)  # walks away from it
        report = ingest([logs], out=tmp_path / "store")
        assert report.stage == name and (report.episodes, report.successes) == (2, 1)
        assert IngestConfig().env_config(name) == ReachConfig()
        ds = open_dataset(report.version)
        assert ds.stage == name and ds.num_episodes == 2
        assert ds.features["action.discrete"]["names"] == ["move"]
        assert ds.info["robot_type"] == "point"
        left = ds.episode_frames(int(ds.episodes["episode_index"][0]))
        assert left["action.discrete"].reshape(-1).tolist() == [0] + [1] * 7  # decision 0 holds the start
        assert [m["replay_success"] for m in ds.vrdemo_episodes] == [False, True]
        assert ingest([logs], out=tmp_path / "store").reused  # the same logs find the same version

        scores = {row["episode"]: row for row in assess(ds)["ranking"]}
        assert scores[0]["replay_success"] is False and "replay failed" in " ".join(scores[0]["reasons"])
        assert scores[1]["path_length"] == pytest.approx(3 * STEP)  # the commanded x: three steps out

        more = augment(
            report.version, AugmentConfig(total=6, seed=0, skip_failed=True), out=tmp_path / "store"
        )
        grown = open_dataset(more.version)
        assert more.stage == name and more.generated == 6 and grown.num_episodes == 7
        generated = [m for m in grown.vrdemo_episodes if m["augmented"]]
        assert all(m["replay_success"] and m["source_episode"] == 1 for m in generated)
        assert all(0.4 <= m["transform"]["target"] <= 1.1 for m in generated)
        assert grown.manifest["env_parameters"]["reach_env"] == {
            "steps": 8,
            "dt_fixed": 0.1,
            "spawn": {"target": [-1.0, 1.0]},
        }
    finally:
        augment_stages.unregister(name)
        ingest_stages.unregister(name)
        stages.unregister(name)


def test_a_registered_toy_stage_is_recorded_live_headless(tmp_path):
    """With its part of live recording registered, the toy stage's controller frames are followed
    decision by decision as they arrive, and ingest of the log written reproduces every action."""
    from vrdemo.dataset.loading import open_dataset
    from vrdemo.ingest import stages as ingest_stages
    from vrdemo.ingest.pipeline import IngestConfig, ingest
    from vrdemo.readers.jsonl import controller_stream, parse_controller_frame
    from vrdemo.record import stages as record_stages
    from vrdemo.record.live import LiveEpisode, new_batch

    def frame(record, path, line):
        value = parse_controller_frame(record, path, line)
        return value["t"], value, value["tracked"]

    name = REACH_RECORDED.name
    stages.register(REACH_RECORDED)
    ingest_stages.register(name, ingest_stages.IngestStage(reach_demonstration, reach_replay))
    record_stages.register(
        name,
        record_stages.LiveStage(
            frame,
            lambda times, values, tracked, lines: controller_stream(values, lines),
            lambda config: config.env_config(name).steps,
            reach_follow,
            lambda batch: "reaching",
            header=lambda session: {"controller_frame": "tracking_origin"},
            anchor=lambda session: [0.0, 0.0, 0.0],
        ),
    )
    try:
        config = IngestConfig()
        log = _reach_log(tmp_path / "given.jsonl", 0.75, [STEP, STEP, STEP] + [0.0] * 5)
        frames = [json.loads(line) for line in log.read_text().splitlines()[1:]]
        fields = {
            "input": "controller",
            "device": "quest3",
            "operator": "toy",
            "hand": "right",
            "controller_frame": "tracking_origin",
            "episode": "live-1",
        }
        episode = LiveEpisode(name, new_batch(name, config), {"target": 0.75}, fields, config)
        stepped = [episode.add_frame(f) for f in frames]
        assert sum(stepped) == 8 and max(stepped) == 1  # each decision stepped as its frame arrived
        assert episode.outcome is not None and episode.outcome.success and episode.status == "success"
        written = episode.write(tmp_path / "raw")
        report = ingest([written.parent], out=tmp_path / "store")
        assert (report.episodes, report.successes, report.warnings) == (1, 1, [])
        ds = open_dataset(report.version)
        replayed = ds.episode_frames(0)["action.discrete"].reshape(-1)
        assert replayed.tolist() == [int(a[0]) for a in episode.actions] == [0, 1, 1, 1, 0, 0, 0, 0]
    finally:
        record_stages.unregister(name)
        ingest_stages.unregister(name)
        stages.unregister(name)

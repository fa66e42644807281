"""`vrdemo bench env`: decision steps per second, single and batched, against raw MuJoCo.

The raw rate is a plain single-thread `mj_step` loop replaying the physics of
whole expert episodes on the same model (fingers closing on the object, then
the force test), divided by the physics steps per decision (substeps, plus the
force test's share). The target compares the batched env with that rate times the cores
it uses: every cost the env adds (rollout calls, control tiling, observation,
force test, resets) shows up as a ratio below 1.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import mujoco
import numpy as np

from vrdemo.envs.batch import STATE_SPEC
from vrdemo.envs.hand.config import HandEnvConfig
from vrdemo.envs.hand.expert import HandExpert
from vrdemo.envs.hand.sim import CONTROL_SPEC, HandBatch
from vrdemo.envs.stages import HAND


@dataclass
class EnvBenchResult:
    stage: str
    raw_steps_per_s: float  # single-thread mj_step per second
    substeps: float  # physics steps per decision, force test included
    single_env_decisions_per_s: float
    batched_envs: int
    threads: int
    batched_decisions_per_s: float
    sync_vector_envs: int = 0
    sync_vector_decisions_per_s: float = 0.0  # gymnasium SyncVectorEnv of 1-slot envs, for the choice

    @property
    def raw_decisions_per_s(self) -> float:
        return self.raw_steps_per_s / self.substeps

    @property
    def ratio(self) -> float:
        return self.batched_decisions_per_s / (self.raw_decisions_per_s * self.threads)


def raw_mujoco_rate(config: HandEnvConfig, episodes: int = 32, seed: int = 1) -> tuple[float, float]:
    """Plain single-thread mj_step loop over the physics of whole expert episodes.

    The scenes are the first `episodes` that env_rate draws (same seed), so both
    measure the same object mix. The same controls (grasp, then the force test's support removal and forces)
    are recorded from a batch run, then replayed with `mj_step` on a plain
    MjData: the cost of the same physics with no env around it. Returns
    (physics steps per second, physics steps per decision).
    """
    batch = HandBatch(config, num_envs=episodes, nthread=1)
    rng = np.random.default_rng(seed)
    for i in range(episodes):
        batch.reset(i, batch.sample_scene(rng))
    initial = batch.state.copy()
    initial_control = batch.control.copy()
    expert = HandExpert.for_batch(batch)
    obs = batch.observe()
    controls = []
    for _ in range(config.n_grasp):
        batch.apply_actions(expert.act(batch, obs))
        controls.append(np.repeat(batch.control[:, None], config.substeps, axis=1))
        obs = batch.step(np.zeros((episodes, 8), np.int64)).obs  # targets already applied
    # The force-test controls, rebuilt as HandBatch.force_test builds them.
    recorder = {}
    original = batch._run

    def capture(idx, control, state_out, sensor_out):
        recorder["control"] = control.copy()
        original(idx, control, state_out, sensor_out)

    batch.state[:] = initial
    batch.control[:] = initial_control
    batch._run = capture  # type: ignore[method-assign]  # this one batch, to record its controls
    batch.step_count[:] = config.n_grasp - 1
    batch.step(np.zeros((episodes, 8), np.int64))
    controls.append(recorder["control"])
    batch._run = original  # type: ignore[method-assign]  # restored
    steps, elapsed = 0, 0.0
    for i in range(episodes):
        model = batch.models[i]
        data = mujoco.MjData(model)
        mujoco.mj_setState(model, data, initial[i], STATE_SPEC)
        sequence = np.concatenate([c[i] for c in controls])
        start = time.perf_counter()
        for u in sequence:
            mujoco.mj_setState(model, data, u, CONTROL_SPEC)
            mujoco.mj_step(model, data)
        elapsed += time.perf_counter() - start
        steps += len(sequence)
    batch.close()
    return steps / elapsed, steps / (episodes * config.n_grasp)


def env_rate(
    config: HandEnvConfig, num_envs: int, nthread: int, seconds: float = 3.0, progress=None
) -> float:
    """Decisions per second of HandBatch driven by the expert, timing only the env."""
    batch = HandBatch(config, num_envs=num_envs, nthread=nthread)
    rng = np.random.default_rng(1)
    expert = HandExpert.for_batch(batch)
    for i in range(num_envs):
        batch.reset(i, batch.sample_scene(rng))
    obs = batch.observe()
    decisions, env_time = 0, 0.0
    wall = time.perf_counter()
    while time.perf_counter() - wall < seconds:
        actions = expert.act(batch, obs)
        t0 = time.perf_counter()
        result = batch.step(actions)
        done = np.flatnonzero(result.terminated)
        for i in done:
            batch.reset(i, batch.sample_scene(rng))
        obs = batch.observe() if len(done) else result.obs
        env_time += time.perf_counter() - t0
        if len(done):
            expert.reset(batch.num_envs, done)
        decisions += num_envs
        if progress is not None:
            progress(num_envs)
    batch.close()
    return decisions / env_time


def sync_vector_rate(config: HandEnvConfig, num_envs: int, seconds: float = 3.0, progress=None) -> float:
    """The alternative to batching: gymnasium's SyncVectorEnv over single envs."""
    import gymnasium as gym

    from vrdemo.envs.hand.env import ProximityGraspEnv

    env = gym.vector.SyncVectorEnv([lambda: ProximityGraspEnv(config) for _ in range(num_envs)])
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    decisions, env_time = 0, 0.0
    wall = time.perf_counter()
    while time.perf_counter() - wall < seconds:
        actions = rng.integers(0, 3, size=(num_envs, 8))
        t0 = time.perf_counter()
        env.step(actions)
        env_time += time.perf_counter() - t0
        decisions += num_envs
        if progress is not None:
            progress(num_envs)
    env.close()
    return decisions / env_time


def bench_hand_env(
    num_envs: int = 64, threads: int | None = None, seconds: float = 3.0, progress=None
) -> EnvBenchResult:
    config = HandEnvConfig()
    threads = threads or os.cpu_count() or 1
    raw, steps_per_decision = raw_mujoco_rate(config)
    single = env_rate(config, 1, 1, seconds, progress)
    batched = env_rate(config, num_envs, threads, seconds, progress)
    sync_n = min(num_envs, 16)
    sync = sync_vector_rate(config, sync_n, seconds, progress)
    return EnvBenchResult(
        HAND.name, raw, steps_per_decision, single, num_envs, threads, batched, sync_n, sync
    )

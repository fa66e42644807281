"""`vrdemo bench env --stage lift`: the lift env against raw MuJoCo on the same model.

As for the hand stage (env_bench.py): the raw rate replays, with a plain
single-thread `mj_step` loop, the physics of whole expert episodes (reach,
skill grasp, lift, force test) recorded from a batch run; the batched env's
rate is timed around `LiftBatch.step` alone, which includes the CCD IK, the
skill's observations and actions, the phases and the observation.
"""

from __future__ import annotations

import os
import time

import mujoco
import numpy as np

from vrdemo.bench.env_bench import EnvBenchResult
from vrdemo.envs.batch import STATE_SPEC
from vrdemo.envs.lift.config import LiftEnvConfig
from vrdemo.envs.lift.expert import LiftExpert
from vrdemo.envs.lift.sim import CONTROL_SPEC, LiftBatch
from vrdemo.envs.stages import LIFT


def raw_mujoco_rate(config: LiftEnvConfig, episodes: int = 16, seed: int = 1) -> tuple[float, float]:
    """(physics steps per second, physics steps per decision) of a plain mj_step replay."""
    batch = LiftBatch(config, num_envs=episodes, nthread=1)
    rng = np.random.default_rng(seed)
    for i in range(episodes):
        batch.reset(i, batch.sample_scene(rng))
    initial = batch.state.copy()
    expert = LiftExpert(episodes)
    step_controls, step_running = [], []
    over = np.zeros(episodes, bool)
    while not over.all():
        actions = expert.act(batch)
        original = batch._simulate_decision
        recorded = {}

        def capture():
            recorded["control"] = batch.control.copy()
            original()

        batch._simulate_decision = capture  # type: ignore[method-assign]  # this one batch, to record its controls
        result = batch.step(actions)
        batch._simulate_decision = original  # type: ignore[method-assign]  # restored
        step_controls.append(recorded["control"])
        step_running.append(~over)
        over |= result.terminated | result.truncated
    batch.close()
    # (episodes, T, ncontrol), (episodes, T)
    controls, running = np.stack(step_controls, 1), np.stack(step_running, 1)
    steps, elapsed = 0, 0.0
    for i in range(episodes):
        model = batch.models[i]
        data = mujoco.MjData(model)
        mujoco.mj_setState(model, data, initial[i], STATE_SPEC)
        sequence = controls[i, running[i]]
        start = time.perf_counter()
        for u in sequence:
            mujoco.mj_setState(model, data, u, CONTROL_SPEC)
            for _ in range(config.substeps):
                mujoco.mj_step(model, data)
        elapsed += time.perf_counter() - start
        steps += len(sequence) * config.substeps
    return steps / elapsed, float(config.substeps)


def env_rate(
    config: LiftEnvConfig, num_envs: int, nthread: int, seconds: float = 3.0, progress=None, skill=None
) -> float:
    """Decisions per second of LiftBatch driven by the expert, timing only the env; `skill` in its slot
    (default: the scripted grasp)."""
    batch = LiftBatch(config, num_envs=num_envs, nthread=nthread, skill=skill)
    rng = np.random.default_rng(1)
    for i in range(num_envs):
        batch.reset(i, batch.sample_scene(rng))
    expert = LiftExpert(num_envs)
    decisions, env_time = 0, 0.0
    wall = time.perf_counter()
    while time.perf_counter() - wall < seconds:
        actions = expert.act(batch)
        t0 = time.perf_counter()
        result = batch.step(actions)
        done = np.flatnonzero(result.terminated | result.truncated)
        for i in done:
            batch.reset(i, batch.sample_scene(rng))
        if len(done):
            batch.observe()
        env_time += time.perf_counter() - t0
        expert.reset(done)
        decisions += num_envs
        if progress is not None:
            progress(num_envs)
    batch.close()
    return decisions / env_time


def bench_lift_env(
    num_envs: int = 64, threads: int | None = None, seconds: float = 3.0, progress=None
) -> EnvBenchResult:
    config = LiftEnvConfig()
    threads = threads or os.cpu_count() or 1
    raw, steps_per_decision = raw_mujoco_rate(config)
    single = env_rate(config, 1, 1, seconds, progress)
    batched = env_rate(config, num_envs, threads, seconds, progress)
    return EnvBenchResult(LIFT.name, raw, steps_per_decision, single, num_envs, threads, batched)


def ik_bench(num_envs: int = 128, episodes_seed: int = 2, repeats: int = 50) -> dict:
    """The arm IK as the env uses it: accuracy per decision on expert episodes, and cost per call.

    Accuracy: in every decision of 64 expert episodes (both tasks), the distance
    between the IK target and the palm position of the solved joint angles
    (forward kinematics of the commanded pose, not the servo's lagging one),
    and the angle between the wanted and solved palm normals. Cost: one
    `solve_arm` call for `num_envs` arms with the env's sweeps.
    """
    from vrdemo.envs.lift.geometry import hand_rotation, palm_pose, solve_arm

    config = LiftEnvConfig()
    batch = LiftBatch(config, num_envs=64, nthread=1)
    rng = np.random.default_rng(episodes_seed)
    for i in range(64):
        batch.reset(i, batch.sample_scene(rng, task=("top", "side")[i % 2]))
    expert = LiftExpert(64)
    errors, angles = [], []
    over = np.zeros(64, bool)
    while not over.all():
        result = batch.step(expert.act(batch))
        pos, rot = palm_pose(batch.q_cmd)
        live = ~over
        errors.append(np.linalg.norm(pos - batch.target, axis=1)[live])
        wanted = hand_rotation(batch.pitch, batch.yaw)[:, :, 2]
        angles.append(np.arccos(np.clip(np.sum(rot[:, :, 2] * wanted, axis=1), -1, 1))[live])
        over |= result.terminated | result.truncated
    batch.close()
    errors, angles = np.concatenate(errors), np.concatenate(angles)
    q = np.tile(batch.q_home, (num_envs, 1))
    target = palm_pose(q)[0] + rng.normal(scale=0.003, size=(num_envs, 3))
    pitch, yaw = np.zeros(num_envs), np.zeros(num_envs)
    start = time.perf_counter()
    for _ in range(repeats):
        solve_arm(q, target, pitch, yaw, config.ik_sweeps, config.ik_elbow_weight)
    per_call = (time.perf_counter() - start) / repeats
    return {
        "decisions": int(len(errors)),
        "error_median_mm": float(np.median(errors) * 1000),
        "error_p99_mm": float(np.percentile(errors, 99) * 1000),
        "within_2mm": float(np.mean(errors < 0.002)),
        "normal_error_p99_deg": float(np.degrees(np.percentile(angles, 99))),
        "arms_per_call": num_envs,
        "sweeps": config.ik_sweeps,
        "ms_per_call": per_call * 1000,
    }

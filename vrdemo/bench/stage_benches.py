"""`vrdemo bench env` by stage name: each stage's measurement and the ratio it must reach (docs/benchmarks.md)."""

from __future__ import annotations

from vrdemo.bench.env_bench import EnvBenchResult, bench_hand_env
from vrdemo.bench.lift_bench import bench_lift_env, ik_bench
from vrdemo.config import ConfigError
from vrdemo.envs import stages

ENV_BENCHES = {stages.HAND.name: bench_hand_env, stages.LIFT.name: bench_lift_env}
ENV_TARGETS = {stages.HAND.name: 0.70, stages.LIFT.name: 0.60}  # batched / (raw x threads)


def bench_stage_env(
    stage: str, num_envs: int, threads: int | None, seconds: float, progress=None
) -> tuple[EnvBenchResult, dict | None]:
    """The stage's env measurement and, for the lift stage, its IK's cost and accuracy (None elsewhere)."""
    if stage not in ENV_BENCHES:
        raise ConfigError(f"bench env: unknown stage {stage!r} (available: {', '.join(ENV_BENCHES)})")
    result = ENV_BENCHES[stage](num_envs=num_envs, threads=threads, seconds=seconds, progress=progress)
    ik = ik_bench(num_envs=num_envs) if stage == stages.LIFT.name else None
    return result, ik

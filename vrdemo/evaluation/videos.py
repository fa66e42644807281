"""MP4s of a policy in given scenes (successes and failures of an evaluation)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from vrdemo.envs.render import SlotRenderer, encode_mp4, label_frame
from vrdemo.policies.networks import sample_actions


@dataclass
class RenderedEpisode:
    path: Path
    success: bool
    wanted: bool | None  # the outcome asked for (None: any)
    attempts: int  # rollouts it took to show it


@torch.no_grad()
def render_episodes(
    net,
    stage: str,
    scenes: list[dict],
    out: Path,
    seed: int = 0,
    env_config=None,
    skill=None,
    wanted: Sequence[bool | None] | None = None,
    attempts: int = 5,
) -> list[RenderedEpisode]:
    """One MP4 per scene: the policy acting in it (sampled actions, seeded), outcome in the last frame.

    The evaluation's own episode cannot be replayed frame for frame (its actions were sampled
    from one generator across the whole batch), so where `wanted` asks for an outcome (an
    evaluation's failure, say), the scene is rolled out again, up to `attempts` times, until
    it shows that outcome; the file is named by what it shows, never by what was asked.
    """
    out.mkdir(parents=True, exist_ok=True)
    wanted = wanted or [None] * len(scenes)
    generator = torch.Generator().manual_seed(seed)
    rendered = []
    for k, (scene, want) in enumerate(zip(scenes, wanted)):
        for attempt in range(1, attempts + 1):
            frames, success = _rollout(net, stage, scene, generator, env_config, skill)
            if want is None or success == want:
                break
        path = out / f"{stage}_{k:02d}_{'success' if success else 'failure'}.mp4"
        path.write_bytes(encode_mp4(frames, 50))
        rendered.append(RenderedEpisode(path, success, want, attempt))
    return rendered


def _rollout(
    net, stage: str, scene: dict, generator: torch.Generator, env_config, skill
) -> tuple[list[np.ndarray], bool]:
    from vrdemo.envs import stages
    from vrdemo.envs.batch import SceneRecord

    spec = stages.get(stage)
    scene_type: type[SceneRecord] = spec.scene
    sim = spec.make_sim(1, env_config, nthread=1, skill=skill)
    sim.reset(0, scene_type.from_dict(scene))
    renderer = SlotRenderer(sim, 400, 300, camera="side")
    state = net.initial_state(1)
    frames, obs, success = [], sim.observe(), False
    try:
        for step in range(2000):
            logits, _, state = net(torch.from_numpy(obs)[:, None], state)
            action = sample_actions(net, logits[:, 0], generator).numpy()
            if spec.control is not None and not spec.control(sim)[0]:
                # not the policy's decision (the lift's skill, lift and force test run themselves)
                action[:] = 0
            frames.append(
                label_frame(
                    renderer.render(0), f"{stage} step {step}  action {' '.join(map(str, action[0]))}"
                )
            )
            result = sim.step(action)
            obs = result.obs
            if result.terminated[0] or result.truncated[0]:
                success = bool(result.success[0])
                break
        frames.append(label_frame(renderer.render(0), "success" if success else "failure"))
    finally:
        renderer.close()
        sim.close()
    return frames, success


def report_videos(report, count: int, out: Path, skill: str | Path | None = None) -> list[RenderedEpisode]:
    """`count` MP4s of an evaluation (`vrdemo eval --video`): its failed scenes first (half, rounded up), then the
    first scenes its first test drew; a stage that runs a skill runs `skill` (default: the one the policy was trained with)."""
    from vrdemo.envs import stages
    from vrdemo.policies.checkpoint import load_policy

    net, meta = load_policy(report.policy, stage=report.stage)
    failed = [f["scene"] for f in report.failures][: (count + 1) // 2]
    chosen = failed + first_scenes(report)[: count - len(failed)]
    stage_skill = None
    if stages.get(report.stage).uses_skill:
        from vrdemo.policies.skill import PolicySkill

        stage_skill = PolicySkill(skill or meta["skill"], 1, seed=0)
    wanted = [False] * len(failed) + [True] * (len(chosen) - len(failed))
    return render_episodes(net, report.stage, chosen, out, skill=stage_skill, wanted=wanted)


def first_scenes(report) -> list[dict]:
    """The first scenes the first seed's test drew (most of them successes; each video names its outcome)."""
    from vrdemo.policies.stage_env import StageEnv

    env = StageEnv(report.stage, 8, report.seeds[0])
    try:
        return [s.to_dict() for s in env.sim.scenes]
    finally:
        env.close()

"""MP4s of a policy in given scenes (successes and failures of an evaluation)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from vrdemo.dataset.report import _encode_mp4, _overlay
from vrdemo.policies.networks import sample_actions


@torch.no_grad()
def render_episodes(net, stage: str, scenes: list[dict], out: Path, seed: int = 0, env_config=None, skill=None) -> list[Path]:
    """One MP4 per scene: the policy acting in it (sampled actions, seeded), outcome in the last frame."""
    from vrdemo.envs.render import SlotRenderer

    out.mkdir(parents=True, exist_ok=True)
    paths = []
    generator = torch.Generator().manual_seed(seed)
    for k, scene in enumerate(scenes):
        if stage == "hand":
            from vrdemo.envs.hand_sim import HandBatch, HandScene

            sim = HandBatch(env_config, num_envs=1, nthread=1)
            sim.reset(0, HandScene.from_dict(scene))
        else:
            from vrdemo.envs.lift_sim import REACH, LiftBatch, LiftScene

            sim = LiftBatch(env_config, num_envs=1, nthread=1, skill=skill)
            sim.reset(0, LiftScene.from_dict(scene))
        renderer = SlotRenderer(sim, 400, 300, camera="side")
        state = net.initial_state(1)
        frames, obs, success = [], sim.observe(), False
        try:
            for step in range(2000):
                logits, _, state = net(torch.from_numpy(obs)[:, None], state)
                action = sample_actions(net, logits[:, 0], generator).numpy()
                if stage == "lift" and sim.phase[0] != REACH:
                    action[:] = 0
                frames.append(_overlay(renderer.render(0), f"{stage} step {step}  action {' '.join(map(str, action[0]))}"))
                result = sim.step(action)
                obs = result.obs
                ended = result.terminated[0] or (getattr(result, "truncated", np.zeros(1, bool))[0])
                if ended:
                    success = bool(result.success[0])
                    break
            frames.append(_overlay(renderer.render(0), "success" if success else "failure"))
        finally:
            renderer.close()
            sim.close()
        path = out / f"{stage}_{k:02d}_{'success' if success else 'failure'}.mp4"
        path.write_bytes(_encode_mp4(frames, 50))
        paths.append(path)
    return paths

"""A policy's test episodes: the paper's protocol runs them (vrdemo eval), and so does a training run's own check.

One outcome per episode, with the scene it was drawn from, so a failure can be replayed exactly.
"""

from __future__ import annotations

import numpy as np
import torch

from vrdemo.policies.networks import PolicyNet, sample_actions
from vrdemo.policies.stage_env import StageEnv


@torch.no_grad()
def evaluate(
    net: PolicyNet,
    stage: str,
    episodes: int,
    seed: int,
    num_envs: int = 50,
    env_config=None,
    skill=None,
    greedy: bool = False,
    nthread: int | None = None,
) -> list[dict]:
    """Run `episodes` episodes with the policy; one outcome per episode (the scene's seed included)."""
    num_envs = max(1, min(num_envs, episodes))
    env = StageEnv(stage, num_envs, seed, env_config, skill, nthread)
    generator = torch.Generator().manual_seed(seed)
    state = net.initial_state(num_envs)
    outcomes: list[dict] = []
    scenes = [s.to_dict() for s in env.sim.scenes]
    try:
        while len(outcomes) < episodes:
            logits, _, state = net(torch.from_numpy(env.obs)[:, None], state)
            actions = sample_actions(net, logits[:, 0], generator, greedy).numpy()
            control = env.control()
            actions[~control] = 0
            info = _episode_info(env)
            out = env.step(actions)
            for i in np.flatnonzero(out.done):
                if len(outcomes) < episodes:
                    outcomes.append(dict(info[i], success=bool(out.success[i]), scene=scenes[i]))
                scenes[i] = env.sim.scenes[i].to_dict()
            if state is not None and out.done.any():
                mask = torch.from_numpy(~out.done).float()[None, :, None]
                state = (state[0] * mask, state[1] * mask)
    finally:
        env.close()
    return outcomes


def _episode_info(env: StageEnv) -> list[dict]:
    return [env.spec.outcome(env.sim, i) for i in range(env.num_envs)]

"""`vrdemo bench train`: environment steps per second of the whole training loop.

Measured in one run, on the same hand-stage env and the paper's PPO settings:
- vrdemo's loop (rollout + PPO + GAIL + BC updates; BC pretraining excluded),
  with the time split into rollout (env + policy) and update;
- the batched env alone, driven by the scripted expert (the loop's ceiling);
- Stable-Baselines3's RecurrentPPO (sb3-contrib, MlpLstmPolicy, net 2 x 128, LSTM
  64, n_steps x 2 envs = the buffer, batch 128, 3 epochs, lr 1e-4, ent 0.01,
  gamma 0.995, lambda 0.95, clip 0.2) on 2 `ProximityGraspEnv` in subprocesses:
  what a user would pick instead.
"""

from __future__ import annotations

import time

from vrdemo.config import to_dict
from vrdemo.envs.stages import HAND


def vrdemo_loop_rate(num_envs: int, updates: int, demos_path, progress=None, base=None) -> dict:
    """`base`: the training config to time (default: TrainConfig's defaults), on the hand stage;
    its envs, steps and checkpoints are the bench's, and BC pretraining is skipped."""
    import dataclasses

    from vrdemo.policies.config import TrainConfig
    from vrdemo.policies.demos import load_demos
    from vrdemo.policies.trainer import Trainer

    base = base or TrainConfig(stage=HAND.name)
    cfg = dataclasses.replace(
        base,
        num_envs=num_envs,
        max_steps=10**9,
        checkpoint_every=10**12,
        pretrain=dataclasses.replace(base.pretrain, epochs=0),
    )
    cfg.validate()
    trainer = Trainer(cfg, load_demos(demos_path, HAND.name))
    timings = {"rollout": 0.0, "update": 0.0}
    original_rollout = trainer._rollout

    def timed_rollout():
        t0 = time.perf_counter()
        out = original_rollout()
        timings["rollout"] += time.perf_counter() - t0
        return out

    trainer._rollout = timed_rollout
    trainer.update()  # warm-up
    timings = {"rollout": 0.0, "update": 0.0}
    start_steps = trainer.state.steps
    start = time.perf_counter()
    for _ in range(updates):
        trainer.update()
        if progress is not None:
            progress(1)
    total = time.perf_counter() - start
    steps = trainer.state.steps - start_steps
    trainer.close()
    return {
        "steps_per_s": steps / total,
        "steps": steps,
        "seconds": total,
        "rollout_s": timings["rollout"],
        "update_s": total - timings["rollout"],
        "config": to_dict(cfg.ppo),
        "algorithm": cfg.algorithm,
        "lstm": cfg.network.lstm,
        "critic": cfg.network.critic,
        "update_threads": trainer.update_threads,
    }


def sb3_recurrent_rate(total_steps: int = 16000) -> dict:
    try:
        from sb3_contrib import RecurrentPPO
        from stable_baselines3.common.vec_env import SubprocVecEnv
    except ImportError:
        return {"error": "sb3-contrib is not installed (pip install -e '.[bench]')"}
    from vrdemo.envs.hand_env import ProximityGraspEnv

    env = SubprocVecEnv([lambda: ProximityGraspEnv() for _ in range(2)])
    model = RecurrentPPO(
        "MlpLstmPolicy",
        env,
        n_steps=8000,
        batch_size=128,
        n_epochs=3,
        learning_rate=1e-4,
        ent_coef=0.01,
        gamma=0.995,
        gae_lambda=0.95,
        clip_range=0.2,
        policy_kwargs={"net_arch": [128, 128], "lstm_hidden_size": 64},
        device="cpu",
        verbose=0,
        seed=0,
    )
    start = time.perf_counter()
    model.learn(total_timesteps=total_steps)
    seconds = time.perf_counter() - start
    env.close()
    return {
        "steps_per_s": model.num_timesteps / seconds,
        "steps": int(model.num_timesteps),
        "seconds": seconds,
    }

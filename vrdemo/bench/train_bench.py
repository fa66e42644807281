"""`vrdemo bench train`: environment steps per second of the whole training loop, and where its time goes.

Measured in one run, on a stage's env and its training config:
- vrdemo's loop (rollout + PPO + GAIL + BC updates; BC pretraining excluded), its time split into
  the rollout (physics, the lift's IK, the skill's forward passes, the rest of the env: phases,
  observations, resets; the policy's forward passes and sampling) and the update (PPO, or the
  actor and critic, the discriminator, BC, each summed over the threads it ran on);
- the batched env alone, driven by the scripted expert (the loop's ceiling; the lift's with the
  same skill in its slot as the loop, and with the scripted grasp);
- hand stage: Stable-Baselines3's RecurrentPPO (sb3-contrib, MlpLstmPolicy, net 2 x 128, LSTM
  64, n_steps x 2 envs = the buffer, batch 128, 3 epochs, lr 1e-4, ent 0.01, gamma 0.995,
  lambda 0.95, clip 0.2) on 2 `ProximityGraspEnv` in subprocesses: what a user would pick instead.
"""

from __future__ import annotations

import collections
import time

from vrdemo.config import to_dict
from vrdemo.envs.stages import HAND

UPDATE_CHAINS = ("ppo", "actor", "critic", "discriminator", "bc")


class Stopwatch:
    """Seconds spent in wrapped callables, by name (a callable may run on several threads: their sum)."""

    def __init__(self) -> None:
        self.seconds: collections.defaultdict[str, float] = collections.defaultdict(float)
        self._undo: list = []

    def wrap(self, owner, attribute: str, name: str) -> None:
        original = getattr(owner, attribute)

        def timed(*args, **kwargs):
            started = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                self.seconds[name] += time.perf_counter() - started

        setattr(owner, attribute, timed)
        self._undo.append((owner, attribute, original))

    def reset(self) -> None:
        self.seconds.clear()

    def restore(self) -> None:
        for owner, attribute, original in reversed(self._undo):
            setattr(owner, attribute, original)
        self._undo.clear()


def _watch_trainer(watch: Stopwatch, trainer) -> None:
    """Every part of one update that the breakdown names, wrapped on this trainer, its env and its skill."""
    import vrdemo.envs.lift.sim as lift_sim

    watch.wrap(trainer, "_rollout", "rollout")
    watch.wrap(trainer.env, "step", "env")
    sim = trainer.env.sim
    watch.wrap(sim, "_simulate_decision", "physics")
    if hasattr(sim, "skill"):
        watch.wrap(sim.skill, "act", "skill")
        watch.wrap(lift_sim, "solve_arm", "ik")  # the lift's CCD IK, looked up in its module at each step
    for attribute, name in (
        ("_ppo_step", "ppo"),
        ("_actor_step", "actor"),
        ("_critic_step", "critic"),
        ("_gail_step", "discriminator"),
        ("_bc_step", "bc"),
    ):
        watch.wrap(trainer, attribute, name)


def breakdown(seconds: dict, total: float) -> dict:
    """The wrapped seconds as the two halves of an update: rollout parts, update parts (thread sums)."""
    rollout, env = seconds.get("rollout", 0.0), seconds.get("env", 0.0)
    inside_env = sum(seconds.get(k, 0.0) for k in ("physics", "ik", "skill"))
    parts = {
        "physics": seconds.get("physics", 0.0),
        "ik": seconds.get("ik", 0.0),
        "skill": seconds.get("skill", 0.0),
        "env other": max(env - inside_env, 0.0),
        "policy": max(rollout - env, 0.0),
    }
    update = total - rollout
    chains = {k: seconds.get(k, 0.0) for k in UPDATE_CHAINS}
    # The chains overlap on threads; what is left of the update's wall time beyond its longest sequence
    # (GAE, minibatch plans, the normaliser) is "other".
    sequential = (
        max(chains["ppo"] + chains["actor"], chains["critic"], chains["discriminator"]) + chains["bc"]
    )
    chains["other"] = max(update - sequential, 0.0)
    return {"rollout_parts": parts, "update_parts": chains}


def vrdemo_loop_rate(
    num_envs: int,
    updates: int,
    demos_path,
    progress=None,
    base=None,
    stage: str = HAND.name,
    skill=None,
) -> dict:
    """`base`: the training config to time (default: TrainConfig's defaults) of `stage`; its envs, steps and
    checkpoints are the bench's, and BC pretraining is skipped. `skill`: the lift's skill object."""
    import dataclasses

    from vrdemo.policies.config import TrainConfig
    from vrdemo.policies.demos import load_demos
    from vrdemo.policies.trainer import Trainer

    base = base or TrainConfig(stage=stage)
    cfg = dataclasses.replace(
        base,
        num_envs=num_envs,
        max_steps=10**9,
        checkpoint_every=10**12,
        pretrain=dataclasses.replace(base.pretrain, epochs=0),
    )
    cfg.validate()
    trainer = Trainer(cfg, load_demos(demos_path, stage), skill=skill)
    watch = Stopwatch()
    _watch_trainer(watch, trainer)
    try:
        trainer.update()  # warm-up
        watch.reset()
        start_steps = trainer.state.steps
        start = time.perf_counter()
        for _ in range(updates):
            trainer.update()
            if progress is not None:
                progress(1)
        total = time.perf_counter() - start
    finally:
        watch.restore()
        trainer.close()
    seconds = dict(watch.seconds)
    steps = trainer.state.steps - start_steps
    return {
        "stage": stage,
        "steps_per_s": steps / total,
        "steps": steps,
        "seconds": total,
        "rollout_s": seconds.get("rollout", 0.0),
        "update_s": total - seconds.get("rollout", 0.0),
        **breakdown(seconds, total),
        "config": to_dict(cfg.ppo),
        "algorithm": cfg.algorithm,
        "lstm": cfg.network.lstm,
        "hidden_units": cfg.network.hidden_units,
        "critic": cfg.network.critic,
        "update_threads": trainer.update_threads,
    }


def sb3_recurrent_rate(total_steps: int = 16000) -> dict:
    try:
        # the optional [bench] extra: its types are checked only where it is installed
        from sb3_contrib import RecurrentPPO
        from stable_baselines3.common.vec_env import SubprocVecEnv
    except ImportError:
        return {"error": "sb3-contrib is not installed (pip install -e '.[bench]')"}
    from vrdemo.envs.hand.env import ProximityGraspEnv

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

"""The training loop: BC pretraining, then PPO with GAIL and annealed BC (ML-Agents' recipe).

Read top to bottom, one update:

1. rollouts: `time_horizon` steps of all N slots, actions sampled from the
   policy (LSTM state carried per slot, zeroed at episode starts);
2. rewards per signal: the env's (force test) and, with GAIL, strength *
   -log(1 - D(s)); GAE per signal with its own gamma, advantages averaged;
   repeat until `buffer_size` experiences, normalise the advantages;
3. PPO: `num_epoch` passes of minibatches of `batch_size` experiences
   (batch_size / sequence_length sequences for the LSTM); the GAIL
   discriminator takes a step on each minibatch against as many expert frames;
4. BC (ML-Agents' semantics): a separate Adam step set at learning_rate x
   strength, strength annealed linearly to 0, `num_epoch` passes over the demos
   (or over `samples_per_update` experiences of them);
5. schedules: learning rate, epsilon and beta decay linearly (to ML-Agents'
   floors 1e-10, 0.1 and 1e-5) over max_steps (or ppo.schedule_steps).

Where ML-Agents' source does otherwise (docs/training.md, "ML-Agents vs vrdemo"),
the config has an option for its behaviour; the defaults are ours. Each update's
row also holds read-only diagnostics (vrdemo/policies/diagnostics.py: KL, clip
fraction, explained variance...), which change nothing that is trained.

Everything random draws from generators whose states the checkpoint keeps, so
`--resume` continues a killed run exactly as if it had not stopped.
"""

from __future__ import annotations

import collections
import concurrent.futures
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from vrdemo.config import ConfigError, to_dict
from vrdemo.policies.algorithms import (
    actor_loss,
    bc_epochs,
    bc_loss,
    critic_loss,
    gail_reward,
    gail_update,
    ppo_loss,
)
from vrdemo.policies.buffer import Rollout, Sequences, concat, gae, to_sequences
from vrdemo.policies.checkpoint import load_training_state, save_training_state
from vrdemo.policies.config import TrainConfig
from vrdemo.policies.demos import Demos
from vrdemo.policies.diagnostics import buffer_stats, policy_step, value_step
from vrdemo.policies.networks import (
    Discriminator,
    PolicyNet,
    branch_log_probs_entropy,
    sample_actions,
)
from vrdemo.policies.stage_env import StageEnv

FLOORS = {"learning_rate": 1e-10, "epsilon": 0.1, "beta": 1e-5}


def adam(params, lr: float) -> torch.optim.Adam:
    """Adam as one fused kernel per step: the updates are bound by small ops, and on 2 cores the
    multi-tensor (foreach) step cost 1.5 ms against 0.5 ms (docs/benchmarks.md); equal to it up to rounding."""
    return torch.optim.Adam(params, lr=lr, fused=True)


@dataclass
class TrainState:
    steps: int = 0
    updates: int = 0
    episodes: int = 0
    recent: collections.deque = field(
        default_factory=lambda: collections.deque(maxlen=200)
    )  # recent episode successes
    history: list = field(default_factory=list)  # one row per update: steps, success, losses, wall time
    wall: float = 0.0


def decayed(initial: float, floor: float, steps: int, max_steps: int, schedule: str) -> float:
    """'linear': initial (1 - t/T) held at the floor; 'linear_to_floor': ML-Agents' polynomial_decay (power 1)."""
    if schedule == "constant":
        return initial
    if schedule == "linear_to_floor":
        return (initial - floor) * (1.0 - min(steps, max_steps) / max_steps) + floor
    return max(floor, initial * (1.0 - steps / max_steps))


class Trainer:
    def __init__(
        self,
        config: TrainConfig,
        demos: Demos | None,
        env_config=None,
        skill=None,
        log_dir: Path | None = None,
        env=None,
        nthread: int | None = None,
        diagnostics: bool = True,
        update_threads: int | None = None,
    ):
        if (
            (config.uses_gail or config.uses_bc or config.pretrain.epochs > 0)
            and demos is None
            and config.algorithm != "ppo"
        ):
            raise ValueError(f"algorithm {config.algorithm} needs demonstrations")
        self.config = config
        self.demos = demos
        self.diagnostics = diagnostics  # per-update KL, clip fraction, explained variance...: read-only, training is the same without
        # The networks are small: one torch thread is fastest and leaves the cores
        # to MuJoCo's rollout threads (measured: 2 torch threads made updates slower).
        torch.set_num_threads(1)
        # An update's chains of steps that share no parameter (the discriminator's, a separate critic's, the
        # actor's) run side by side on threads when the trainer has two CPUs or more: the same results bit for
        # bit, in about half the time (docs/benchmarks.md). The rollout's MuJoCo threads are idle meanwhile.
        self.update_threads = update_threads or (2 if (nthread or os.cpu_count() or 1) >= 2 else 1)
        self._pool: concurrent.futures.ThreadPoolExecutor | None = None
        torch.manual_seed(config.seed)
        self.generator = torch.Generator().manual_seed(config.seed)
        self.rng = np.random.default_rng([config.seed, 99])
        # `env`: anything with StageEnv's interface (the tests pass a tiny one).
        # `nthread`: MuJoCo's rollout threads (default: all cores; an experiment's trial uses the CPUs it was given).
        self.env = (
            env
            if env is not None
            else StageEnv(
                config.stage, config.num_envs, config.seed, env_config or config.env_config(), skill, nthread
            )
        )
        self.signals = 2 if config.uses_gail else 1
        self.gammas = [config.ppo.gamma] + ([config.gail.gamma] if config.uses_gail else [])
        self.net = PolicyNet(self.env.obs_dim, self.env.branches, config.network, self.signals)
        self.per_branch = config.ppo.ratio_clip == "per_branch"
        self.bootstraps_ends = config.ppo.bootstrap_truncated or (
            config.uses_gail and not config.gail.terminal_at_end
        )
        self.optimizer = adam(self.net.parameters(), config.ppo.learning_rate)
        # With threads, a separate critic's actor and critic step on threads of their own, each through an Adam
        # over its half that keeps its moments in `self.optimizer`'s state (one Adam, as checkpoints hold it).
        # A gradient-norm clip joins the halves, so with one, they step together.
        self._part_optimizers: tuple[torch.optim.Adam, ...] = ()
        if self.update_threads > 1 and self.net.critic_body is not None and config.ppo.max_grad_norm == 0:
            self._part_optimizers = tuple(
                adam(part, config.ppo.learning_rate) for part in self.net.halves_parameters()
            )
        self.disc: Discriminator | None = None
        self.disc_optimizer: torch.optim.Adam | None = None
        if config.uses_gail:
            assert demos is not None, "GAIL trains its discriminator on the demonstrations"
            self.disc = Discriminator(
                self.env.obs_dim,
                self.env.branches,
                config.gail.hidden_units,
                config.gail.use_actions,
                config.network.init,
                config.gail.use_vail,
            )
            self.disc_optimizer = adam(self.disc.parameters(), config.gail.learning_rate)
            self.expert_obs, self.expert_actions = demos.frames()
        self.bc_demos = self._bc_view(demos) if demos is not None else None
        self.bc_optimizer = (
            adam(self.net.parameters(), config.ppo.learning_rate * config.bc.strength)
            if config.uses_bc
            else None
        )
        self.state = TrainState()
        self.lstm_state = self.net.initial_state(config.num_envs)
        self.pretrain_report: dict = {}
        self.writer = None
        if log_dir is not None:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(str(log_dir))

    # ----------------------------------------------------------- pretraining
    def pretrain(self) -> dict:
        """BC on the demonstrations before PPO; accuracy on held-out episodes."""
        cfg = self.config.pretrain
        if self.demos is None or cfg.epochs <= 0:
            return {}
        started = time.perf_counter()
        order = self.rng.permutation(self.demos.episodes)
        n_val = int(round(self.demos.episodes * cfg.val_fraction)) if self.demos.episodes > 2 else 0
        val, train = sorted(order[:n_val].tolist()), sorted(order[n_val:].tolist())
        train_demos = self._bc_view(self.demos.subset(train))
        optimizer = adam(self.net.parameters(), cfg.learning_rate)
        per_batch = self._episodes_per_batch(self.config.ppo.batch_size)
        first_loss = None
        for epoch in range(cfg.epochs):
            loss = bc_epochs(self.net, optimizer, train_demos, 1, per_batch, self.generator)
            first_loss = loss if first_loss is None else first_loss
        with torch.no_grad():
            train_loss, train_acc = bc_loss(self.net, train_demos.obs, train_demos.actions, train_demos.mask)
            report = {
                "pretrain/first_loss": first_loss,
                "pretrain/train_loss": train_loss.item(),
                "pretrain/train_accuracy": train_acc.item(),
                "pretrain/episodes": len(train),
                "pretrain/val_episodes": len(val),
                "pretrain/seconds": time.perf_counter() - started,
            }
            if val:
                v = self.demos.subset(val)
                val_loss, val_acc = bc_loss(self.net, v.obs, v.actions, v.mask)
                report.update({"pretrain/val_loss": val_loss.item(), "pretrain/val_accuracy": val_acc.item()})
        self.pretrain_report = report
        self._log(report, 0)
        return report

    # --------------------------------------------------------------- rollouts
    @torch.no_grad()
    def _rollout(self) -> Rollout:
        T, N = self.config.ppo.time_horizon, self.config.num_envs
        env, net = self.env, self.net
        D, B, S = env.obs_dim, len(env.branches), self.signals
        obs = np.zeros((T, N, D), np.float32)
        actions = np.zeros((T, N, B), np.int64)
        logp = np.zeros((T, N), np.float32)
        logp_branches = np.zeros((T, N, B), np.float32) if self.per_branch else None
        values = np.zeros((T, N, S), np.float32)
        rewards = np.zeros((T, N, S), np.float32)
        dones = np.zeros((T, N), bool)
        control = np.zeros((T, N), bool)
        end_values = np.zeros((T, N, S), np.float32) if self.bootstraps_ends else None
        start = (
            None
            if self.lstm_state is None
            else (self.lstm_state[0][0].numpy().copy(), self.lstm_state[1][0].numpy().copy())
        )
        control_now = env.control()
        for t in range(T):
            obs[t] = env.obs
            control[t] = control_now
            x = torch.from_numpy(obs[t])[:, None]
            logits, v, self.lstm_state = net(x, self.lstm_state)
            a = sample_actions(net, logits[:, 0], self.generator)
            per_branch, _ = branch_log_probs_entropy(net, logits[:, 0], a)
            actions[t], logp[t], values[t] = a.numpy(), per_branch.sum(-1).numpy(), v[:, 0].numpy()
            if logp_branches is not None:
                logp_branches[t] = per_branch.numpy()
            out = env.step(actions[t])
            rewards[t, :, 0] = out.reward
            dones[t] = out.done
            control_now = out.control
            if out.done.any():
                self._episodes_finished(out.success[out.done])
                if end_values is not None:
                    end_values[t] = self._end_values(out)
                if self.lstm_state is not None:
                    mask = torch.from_numpy(~out.done).float()[None, :, None]
                    self.lstm_state = (self.lstm_state[0] * mask, self.lstm_state[1] * mask)
        _, next_v, _ = net(torch.from_numpy(env.obs)[:, None], self.lstm_state)
        if self.config.uses_gail:
            assert self.disc is not None
            rewards[:, :, 1] = (
                gail_reward(
                    self.disc, torch.from_numpy(obs), torch.from_numpy(actions), self.config.gail.strength
                ).numpy()
                * control
            )
        self.state.steps += T * N
        start_h, start_c = start if start is not None else (None, None)
        return Rollout(
            obs,
            actions,
            logp,
            values,
            rewards,
            dones,
            control,
            next_v[:, 0].numpy(),
            start_h,
            start_c,
            logp_branches,
            end_values,
        )

    @torch.no_grad()
    def _end_values(self, out) -> np.ndarray:
        """(N, S) the value of each ended episode's last observation for the signals that bootstrap there, else 0:
        every signal at a time limit (ppo.bootstrap_truncated), GAIL at every end (gail.terminal_at_end false)."""
        _, v, _ = self.net(torch.from_numpy(np.asarray(out.final_obs, np.float32))[:, None], self.lstm_state)
        bootstrap = np.zeros((self.env.num_envs, self.signals), bool)
        if self.config.ppo.bootstrap_truncated:
            bootstrap |= (out.done & ~out.terminated)[:, None]
        if self.config.uses_gail and not self.config.gail.terminal_at_end:
            bootstrap[:, 1] |= out.done
        return np.where(bootstrap, v[:, 0].numpy(), 0.0)

    def _episodes_finished(self, successes: np.ndarray) -> None:
        self.state.episodes += len(successes)
        self.state.recent.extend(bool(s) for s in successes)

    # ----------------------------------------------------------------- update
    def _collect(self) -> Sequences:
        parts, gathered = [], 0
        rewards_gail, rewards_env = [], []
        while gathered < self.config.ppo.buffer_size:
            rollout = self._rollout()
            returns, advantages = gae(rollout, self.gammas, self.config.ppo.lambd)
            parts.append(to_sequences(rollout, returns, advantages))
            gathered += rollout.dones.size
            rewards_env.append(rollout.rewards[:, :, 0].sum() / max(rollout.dones.sum(), 1))
            if self.config.uses_gail:
                rewards_gail.append(rollout.rewards[:, :, 1].mean())
        batch = concat(parts)
        valid = batch.policy_mask
        if valid.any():  # a buffer all inside the lift's macro steps holds no decision to normalise over
            mean, std = batch.advantages[valid].mean(), batch.advantages[valid].std()
            batch.advantages = ((batch.advantages - mean) / (std + 1e-10)).astype(np.float32)
        self._gail_reward_mean = float(np.mean(rewards_gail)) if rewards_gail else 0.0
        self._env_reward_per_episode = float(np.mean(rewards_env))
        if not self.net.recurrent:
            batch = _flatten(batch)
        return batch

    def _minibatches(self, batch: Sequences) -> list[np.ndarray]:
        """Shuffled groups of sequences holding about batch_size experiences each
        (ML-Agents counts a batch in experiences; sequences cut at episode ends are short)."""
        P = batch.value_mask.shape[0]
        order = self.rng.permutation(P)
        lengths = batch.value_mask.sum(1)[order]
        groups, current, count = [], [], 0
        for index, length in zip(order, lengths):
            current.append(index)
            count += int(length)
            if count >= self.config.ppo.batch_size:
                groups.append(np.array(current))
                current, count = [], 0
        if current:
            groups.append(np.array(current))
        return groups

    def update(self) -> dict:
        cfg = self.config
        batch = self._collect()
        steps, horizon = self.state.steps, cfg.ppo.schedule_steps or cfg.max_steps
        lr = decayed(cfg.ppo.learning_rate, FLOORS["learning_rate"], steps, horizon, cfg.ppo.schedule)
        epsilon = decayed(cfg.ppo.epsilon, FLOORS["epsilon"], steps, horizon, cfg.ppo.schedule)
        beta = decayed(cfg.ppo.beta, FLOORS["beta"], steps, horizon, cfg.ppo.schedule)
        for optimizer in (self.optimizer, *self._part_optimizers):
            for group in optimizer.param_groups:
                group["lr"] = lr
        self._bind_part_optimizers()
        self.net.norm.update(torch.from_numpy(batch.obs[batch.value_mask]))
        logs = self._run(self._chains(batch, epsilon, beta))
        strength = self.bc_strength()
        bc_lr = self.bc_learning_rate(lr)
        self._bc_step(bc_lr, logs)
        self.state.updates += 1
        row = {k: float(np.mean(v)) for k, v in logs.items()}
        row.update(
            {
                "schedule/learning_rate": lr,
                "schedule/epsilon": epsilon,
                "schedule/beta": beta,
                "schedule/bc_strength": strength,
                "env/success_recent": self.success_rate(),
                "env/episodes": self.state.episodes,
            }
        )
        if self.diagnostics:
            row.update(buffer_stats(batch))
            if self.bc_optimizer is not None:
                row["schedule/bc_learning_rate"] = bc_lr
        row["reward/extrinsic_per_episode"] = self._env_reward_per_episode
        if self.disc is not None:
            row["reward/gail"] = self._gail_reward_mean
        return row

    def _bind_part_optimizers(self) -> None:
        """The actor's and the critic's Adam keep their moments in the one optimizer's state: bound afresh each
        update (loading a checkpoint replaces that state), its entries made in parameter order first, as one Adam
        would make them, not in the order the threads reach them."""
        if not self._part_optimizers:
            return
        for part in self._part_optimizers:
            part.state = self.optimizer.state
        for param in self.optimizer.param_groups[0]["params"]:
            self.optimizer.state.setdefault(param, {})

    def _chains(self, batch: Sequences, epsilon: float, beta: float) -> list[Callable[[dict], None]]:
        """The update's epochs of minibatch steps as chains that share no parameter, each writing its own logs:
        the policy's (or, split, the actor's and the separate critic's) and the discriminator's."""
        plan = self._plan(batch)
        minibatches = [index for index, _ in plan]

        def ppo(logs: dict) -> None:
            for index in minibatches:
                self._ppo_step(batch, index, epsilon, beta, logs)

        def actor(logs: dict) -> None:
            for index in minibatches:
                self._actor_step(batch, index, epsilon, beta, logs)

        def critic(logs: dict) -> None:
            for index in minibatches:
                self._critic_step(batch, index, epsilon, logs)

        def discriminator(logs: dict) -> None:
            for index, pick in plan:
                if pick is not None:
                    self._gail_step(batch, index, pick, logs)

        chains = [actor, critic] if self._part_optimizers else [ppo]
        return chains + ([discriminator] if self.disc is not None else [])

    def _run(self, chains: list[Callable[[dict], None]]) -> collections.defaultdict:
        """Runs the chains, side by side on `update_threads` threads or one after the other: the same results
        bit for bit (each chain steps its own parameters on its own draws); their logs merged in chain order."""
        logs: list[collections.defaultdict] = [collections.defaultdict(list) for _ in chains]
        if self.update_threads > 1 and len(chains) > 1:
            if self._pool is None:
                self._pool = concurrent.futures.ThreadPoolExecutor(2, thread_name_prefix="update")
            futures = [self._pool.submit(chain, log) for chain, log in zip(chains[1:], logs[1:])]
            try:
                chains[0](logs[0])
            finally:
                errors = [future.exception() for future in futures]  # waits for every chain
            for error in errors:
                if error is not None:
                    raise error
        else:
            for chain, log in zip(chains, logs):
                chain(log)
        merged: collections.defaultdict = collections.defaultdict(list)
        for log in logs:
            merged.update(log)
        return merged

    def _ppo_step(self, batch: Sequences, index: np.ndarray, epsilon: float, beta: float, logs: dict) -> None:
        cfg = self.config.ppo
        loss, info, policy_terms, value_terms = ppo_loss(
            self.net, batch, index, epsilon, beta, cfg.ratio_clip
        )
        self.optimizer.zero_grad()
        loss.backward()
        if cfg.max_grad_norm > 0:
            torch.nn.utils.clip_grad_norm_(self.net.parameters(), cfg.max_grad_norm)
        self.optimizer.step()
        if self.diagnostics:
            info.update(policy_step(*policy_terms, epsilon, self.net.branches))
            info.update(value_step(*value_terms))
        _append(logs, info)

    def _actor_step(
        self, batch: Sequences, index: np.ndarray, epsilon: float, beta: float, logs: dict
    ) -> None:
        """`_ppo_step` for a separate critic's actor alone (its gradients are the same: no loss term joins them)."""
        loss, info, terms = actor_loss(self.net, batch, index, epsilon, beta, self.config.ppo.ratio_clip)
        optimizer = self._part_optimizers[0]
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        if self.diagnostics:
            info.update(policy_step(*terms, epsilon, self.net.branches))
        _append(logs, info)

    def _critic_step(self, batch: Sequences, index: np.ndarray, epsilon: float, logs: dict) -> None:
        loss, info, terms = critic_loss(self.net, batch, index, epsilon)
        optimizer = self._part_optimizers[1]
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        if self.diagnostics:
            info.update(value_step(*terms))
        _append(logs, info)

    def _plan(self, batch: Sequences) -> list[tuple[np.ndarray, torch.Tensor | None]]:
        """Every minibatch of the update's epochs with the expert frames its discriminator step draws (None: no
        step, no decision in it), drawn from `self.rng` in the order the steps take them one after the other,
        so that the discriminator's steps can run beside the policy's and train exactly the same."""
        plan = []
        for _ in range(self.config.ppo.num_epoch):
            for index in self._minibatches(batch):
                pick = None
                decisions = int(batch.policy_mask[index].sum())
                if self.disc is not None and decisions:
                    pick = torch.from_numpy(self.rng.integers(0, len(self.expert_obs), decisions))
                plan.append((index, pick))
        return plan

    def _gail_step(self, batch: Sequences, index: np.ndarray, pick: torch.Tensor, logs: dict) -> None:
        """One discriminator step on the minibatch's decisions against as many expert frames (`pick`)."""
        cfg = self.config.gail
        mask = batch.policy_mask[index]
        policy_obs = torch.from_numpy(batch.obs[index][mask])
        policy_actions = torch.from_numpy(batch.actions[index][mask])
        assert self.disc is not None and self.disc_optimizer is not None
        info = gail_update(
            self.disc,
            self.disc_optimizer,
            policy_obs,
            policy_actions,
            self.expert_obs[pick],
            self.expert_actions[pick],
            cfg.gradient_penalty,
            self.generator,
            cfg.penalty_on,
            cfg.penalty_interpolation,
        )
        _append(logs, info)

    def _bc_step(self, bc_lr: float, logs: dict) -> None:
        """BC's passes over the demonstrations at `bc_lr`."""
        cfg = self.config.bc
        # ML-Agents stops BC once its rate is down to the floor; ours once the strength is 0.
        if self.bc_optimizer is None or bc_lr <= (
            FLOORS["learning_rate"] if cfg.learning_rate_schedule == "mlagents" else 0.0
        ):
            return
        assert self.bc_demos is not None  # BC is on only with demonstrations
        for group in self.bc_optimizer.param_groups:
            group["lr"] = bc_lr
        per = self._episodes_per_batch(cfg.batch_size)
        per_pass = self._episodes_per_batch(cfg.samples_per_update) if cfg.samples_per_update else 0
        logs["loss/bc"].append(
            bc_epochs(
                self.net,
                self.bc_optimizer,
                self.bc_demos,
                cfg.num_epoch,
                per,
                self.generator,
                per_pass,
                cfg.max_grad_norm,
                cfg.loss_reduction,
            )
        )

    def _bc_view(self, demos: Demos) -> Demos:
        """What BC trains on: whole episodes for a recurrent policy, single decisions otherwise."""
        return demos if self.net.recurrent else demos.decisions()

    def _episodes_per_batch(self, batch_size: int) -> int:
        """BC episodes holding about batch_size decisions (ML-Agents counts BC in experiences)."""
        assert self.bc_demos is not None
        per_episode = float(self.bc_demos.mask.sum()) / max(self.bc_demos.episodes, 1)
        return max(1, int(batch_size // max(per_episode, 1.0)))

    def bc_strength(self) -> float:
        cfg = self.config
        if not cfg.uses_bc:
            return 0.0
        horizon = cfg.bc.steps or cfg.max_steps
        return cfg.bc.strength * max(0.0, 1.0 - self.state.steps / horizon)

    def bc_learning_rate(self, ppo_lr: float) -> float:
        """'decayed_ppo': this update's PPO rate x the annealed strength; 'mlagents': PPO's initial rate x strength,
        decayed linearly to 1e-10 over bc.steps as ML-Agents' BCModule (bc.steps 0: over max_steps, where ML-Agents
        would keep it constant, so that BC anneals over the run as the paper's did)."""
        cfg = self.config
        if not cfg.uses_bc:
            return 0.0
        if cfg.bc.learning_rate_schedule == "decayed_ppo":
            return ppo_lr * self.bc_strength()
        initial = cfg.ppo.learning_rate * cfg.bc.strength
        horizon = cfg.bc.steps or cfg.max_steps
        return decayed(initial, FLOORS["learning_rate"], self.state.steps, horizon, "linear_to_floor")

    def success_rate(self) -> float:
        return float(np.mean(self.state.recent)) if self.state.recent else 0.0

    # ------------------------------------------------------------------- loop
    def train(
        self, checkpoint: Path | None = None, progress=None, stop_after_updates: int | None = None
    ) -> TrainState:
        cfg = self.config
        next_checkpoint = (self.state.steps // cfg.checkpoint_every + 1) * cfg.checkpoint_every
        done_updates = 0
        while self.state.steps < cfg.max_steps:
            started = time.perf_counter()
            before = self.state.steps
            row = self.update()
            self.state.wall += time.perf_counter() - started
            row.update({"steps": self.state.steps, "wall_s": self.state.wall})
            self.state.history.append(row)
            self._log(row, self.state.steps)
            if progress is not None:
                progress(self.state.steps - before, row)
            if checkpoint is not None and self.state.steps >= next_checkpoint:
                self.save(checkpoint)
                next_checkpoint += cfg.checkpoint_every
            done_updates += 1
            if stop_after_updates is not None and done_updates >= stop_after_updates:
                break
        if self.writer is not None:
            self.writer.flush()
        return self.state

    def _log(self, row: dict, step: int) -> None:
        if self.writer is None:
            return
        for k, v in row.items():
            if isinstance(v, (int, float)) and k not in ("steps",):
                self.writer.add_scalar(k, v, step)

    # ----------------------------------------------------------------- resume
    def save(self, path: Path) -> None:
        state = {
            "config": to_dict(self.config),
            "net": self.net.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "disc": self.disc.state_dict() if self.disc is not None else {},
            "disc_optimizer": self.disc_optimizer.state_dict() if self.disc_optimizer is not None else {},
            "bc_optimizer": self.bc_optimizer.state_dict() if self.bc_optimizer is not None else {},
            "generator": self.generator.get_state(),
            "rng": self.rng.bit_generator.state,
            "torch_rng": torch.get_rng_state(),
            "lstm": list(self.lstm_state) if self.lstm_state is not None else [],
            "env": self.env.get_state(),
            "train": {
                "steps": self.state.steps,
                "updates": self.state.updates,
                "episodes": self.state.episodes,
                "recent": [bool(x) for x in self.state.recent],
                "history": self.state.history,
                "wall": self.state.wall,
            },
            "pretrain": self.pretrain_report,
        }
        save_training_state(path, state)

    def load(self, path: Path) -> None:
        state = load_training_state(path)
        try:
            self._restore(state)
        except (KeyError, IndexError, TypeError, ValueError, RuntimeError) as exc:
            # The keys are checked (checkpoint.TRAINING_SCHEMA); what they hold must fit this run's nets and env.
            detail = " ".join(str(exc).split())[:200]
            raise ConfigError(
                f"{path}: malformed training state: it does not fit this run ({type(exc).__name__}: {detail})"
            ) from None

    def _restore(self, state: dict) -> None:
        self.net.load_state_dict(state["net"])
        self.optimizer.load_state_dict(state["optimizer"])
        if self.disc is not None:
            assert self.disc_optimizer is not None
            self.disc.load_state_dict(state["disc"])
            self.disc_optimizer.load_state_dict(state["disc_optimizer"])
        if self.bc_optimizer is not None:
            self.bc_optimizer.load_state_dict(state["bc_optimizer"])
        self.generator.set_state(state["generator"])
        self.rng.bit_generator.state = state["rng"]
        torch.set_rng_state(state["torch_rng"])
        self.lstm_state = tuple(state["lstm"]) if state["lstm"] else None
        self.env.set_state(state["env"])
        t = state["train"]
        self.state = TrainState(
            t["steps"],
            t["updates"],
            t["episodes"],
            collections.deque(t["recent"], maxlen=200),
            list(t["history"]),
            t["wall"],
        )
        self.pretrain_report = state.get("pretrain", {})

    def close(self) -> None:
        self.env.close()
        if self._pool is not None:
            self._pool.shutdown()
        if self.writer is not None:
            self.writer.close()


def _append(logs: dict, info: dict) -> None:
    for k, v in info.items():
        logs[k].append(v)


def _flatten(batch: Sequences) -> Sequences:
    """Sequences of length 1 for the MLP policy (every valid step its own sample)."""
    keep = batch.value_mask

    def pick(a: np.ndarray) -> np.ndarray:
        return a[keep][:, None]

    return Sequences(
        pick(batch.obs),
        pick(batch.actions),
        pick(batch.logp),
        pick(batch.values),
        pick(batch.returns),
        pick(batch.advantages),
        pick(batch.policy_mask),
        pick(batch.value_mask),
        None,
        None,
        None if batch.logp_branches is None else pick(batch.logp_branches),
    )

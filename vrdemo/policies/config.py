"""Training configuration: one dataclass per part, every default documented here.

Values follow the paper (section III-D.5: batch 128, buffer 16000, lr 1e-4,
beta 0.01, gamma 0.995, GAIL strength 0.01, BC strength 0.1 annealed) and, where
the paper is silent, ML-Agents' defaults (its Training-Configuration-File page),
so a run here is the paper's run. `policies/hand.yaml` and `policies/lift.yaml`
are the stage configs; `vrdemo train --config` loads any such YAML.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from vrdemo.config import ConfigError, field, from_dict
from vrdemo.envs import stages
from vrdemo.envs.hand.config import HandEnvConfig
from vrdemo.envs.lift.config import LiftEnvConfig

ALGORITHMS = ("ppo", "ppo+bc", "ppo+gail", "ppo+gail+bc")


@dataclass
class NetworkConfig:
    hidden_units: int = field(
        128, doc="Units per fully connected layer (ML-Agents hidden_units; the paper: 128 hand, 512 lift)."
    )
    num_layers: int = field(2, doc="Fully connected layers (the paper: 2 hand, 3 lift).")
    lstm: bool = field(
        True,
        doc="An LSTM after the fully connected layers (the paper: yes for the hand, no for the lift, where it failed to learn).",
    )
    memory_size: int = field(
        128,
        doc="ML-Agents memory_size: LSTM hidden + cell state, so the LSTM's hidden size is memory_size / 2 = 64.",
    )
    sequence_length: int = field(
        64, doc="Steps per training sequence of the LSTM (ML-Agents sequence_length)."
    )
    normalize: bool = field(
        False,
        doc="Running mean/std normalisation of the observation (ML-Agents normalize, default false; the observations are already scaled to [-1, 1]).",
    )
    critic: str = field(
        "separate",
        doc="'separate' (ML-Agents' PPO default, shared_critic false): the value heads on their own body and LSTM of the same shape, with their own memory; 'shared': on the policy's body and LSTM (vrdemo's former semantics).",
    )
    init: str = field(
        "mlagents",
        doc="Initial weights: 'mlagents' (ML-Agents' layers.py: Kaiming-normal body, Xavier LSTM with forget-gate bias +1, policy heads x 0.1, Xavier value heads; the discriminator likewise) or 'torch' (PyTorch's defaults, policy head orthogonal x 0.01; vrdemo's former semantics).",
    )

    def validate(self) -> None:
        if self.hidden_units < 1 or self.num_layers < 1:
            raise ConfigError("network: hidden_units and num_layers must be at least 1")
        if self.lstm and (self.memory_size < 2 or self.memory_size % 2):
            raise ConfigError("network: memory_size must be an even number >= 2")
        if self.sequence_length < 1:
            raise ConfigError("network: sequence_length must be at least 1")
        _one_of("network.init", self.init, ("torch", "mlagents"))
        _one_of("network.critic", self.critic, ("shared", "separate"))


@dataclass
class PPOConfig:
    batch_size: int = field(
        128,
        doc="Experiences per gradient step (the paper). With an LSTM, batch_size / sequence_length sequences.",
    )
    buffer_size: int = field(16000, doc="Experiences collected before each update (the paper).")
    learning_rate: float = field(1e-4, doc="Adam learning rate (the paper).")
    beta: float = field(0.01, doc="Entropy bonus weight (the paper).")
    epsilon: float = field(0.2, doc="PPO clip range (ML-Agents default).")
    lambd: float = field(0.95, doc="GAE lambda (ML-Agents default).")
    num_epoch: int = field(3, doc="Passes over the buffer per update (ML-Agents default).")
    time_horizon: int = field(
        64,
        doc="Steps after which a trajectory is cut and bootstrapped with the value estimate (ML-Agents default 64).",
    )
    gamma: float = field(0.995, doc="Discount of the extrinsic (force test) reward (the paper).")
    schedule: str = field(
        "linear_to_floor",
        doc="'linear_to_floor': ML-Agents' (initial - floor) x (1 - t/T) + floor for learning rate, epsilon and beta (floors 1e-10, 0.1, 1e-5); 'linear': initial x (1 - t/T), held at the floors (vrdemo's former semantics); 'constant' keeps them.",
    )
    schedule_steps: int = field(
        0,
        doc="T of the schedules in environment steps; 0 means max_steps (ML-Agents: max_steps; the paper's 10M schedule stopped at 7M is schedule_steps 10M, max_steps 7M).",
    )
    max_grad_norm: float = field(
        0.0,
        doc="Gradient-norm clipping of the PPO step; 0 turns it off (ML-Agents does not clip; vrdemo's former semantics: 0.5).",
    )
    bootstrap_truncated: bool = field(
        False,
        doc="An episode cut by a time limit (the lift's n_pos timeout) is bootstrapped for every signal with the value of its last observation, as ML-Agents treats an interrupted (MaxStep) episode; false: terminal, like every other end.",
    )
    ratio_clip: str = field(
        "per_branch",
        doc="'per_branch': ML-Agents' ratio per action branch, each clipped, the surrogate averaged over branches; 'joint': one probability ratio over all branches, clipped (vrdemo's former semantics).",
    )

    def validate(self) -> None:
        if self.batch_size < 1 or self.buffer_size < self.batch_size:
            raise ConfigError("ppo: need 1 <= batch_size <= buffer_size")
        _one_of("ppo.schedule", self.schedule, ("linear", "linear_to_floor", "constant"))
        _one_of("ppo.ratio_clip", self.ratio_clip, ("joint", "per_branch"))
        if self.schedule_steps < 0 or self.max_grad_norm < 0:
            raise ConfigError("ppo: schedule_steps and max_grad_norm must be 0 or positive")
        if not 0 < self.gamma <= 1 or not 0 <= self.lambd <= 1:
            raise ConfigError("ppo: gamma must lie in (0, 1], lambd in [0, 1]")


@dataclass
class GAILConfig:
    strength: float = field(0.01, doc="Weight of the GAIL reward -log(1 - D(s)) (the paper).")
    gamma: float = field(
        0.99, doc="Discount of the GAIL reward signal (ML-Agents' GAIL default; its own value head)."
    )
    hidden_units: int = field(128, doc="Discriminator width (2 layers).")
    learning_rate: float = field(3e-4, doc="Discriminator Adam learning rate (ML-Agents default).")
    use_actions: bool = field(
        False, doc="Also show the discriminator the actions (ML-Agents default: observations only)."
    )
    use_vail: bool = field(
        False,
        doc="A variational bottleneck in the discriminator (VAIL; ML-Agents' use_vail, its default off): a code of 128, its KL held near 0.5 nats by a dual weight (step 0.0005), so D cannot win by details a policy cannot copy.",
    )
    gradient_penalty: float = field(
        10.0, doc="Weight of the gradient penalty on interpolated samples (ML-Agents' value)."
    )
    terminal_at_end: bool = field(
        True,
        doc="GAIL's value is cut at an episode's end (ML-Agents since Release 15, so the paper's Release 20); false bootstraps it with the value of the episode's last observation (ML-Agents before Release 15, ignore_done).",
    )
    penalty_on: str = field(
        "sigmoid",
        doc="What the gradient penalty differentiates: as ML-Agents, the discriminator's 'sigmoid' output D, or its 'logit' (vrdemo's former semantics).",
    )
    penalty_interpolation: str = field(
        "per_element",
        doc="Interpolation of expert and policy inputs: as ML-Agents, one alpha 'per_element', or one 'per_sample' (vrdemo's former semantics).",
    )

    def validate(self) -> None:
        _one_of("gail.penalty_on", self.penalty_on, ("logit", "sigmoid"))
        _one_of("gail.penalty_interpolation", self.penalty_interpolation, ("per_sample", "per_element"))


@dataclass
class BCConfig:
    strength: float = field(
        0.1,
        doc="Weight of the BC update during PPO (the paper: 0.1; its ablation 0.2, 0.3): a separate Adam step at learning_rate x strength after each PPO update (ML-Agents).",
    )
    steps: int = field(
        0,
        doc="Environment steps over which BC anneals linearly (its strength, or with learning_rate_schedule mlagents its learning rate, to 1e-10); 0 means max_steps (ML-Agents' 0 keeps BC constant). The paper annealed over 10M and stopped at 7M.",
    )
    num_epoch: int = field(
        3, doc="Passes over the demonstrations per BC update (ML-Agents: PPO's num_epoch)."
    )
    batch_size: int = field(128, doc="Demonstration experiences per BC step (ML-Agents: PPO's batch_size).")
    samples_per_update: int = field(
        0,
        doc="At most this many demonstration experiences per pass (ML-Agents' samples_per_update); 0 means all. Caps BC's cost when the demonstrations are many.",
    )
    learning_rate_schedule: str = field(
        "mlagents",
        doc="'mlagents': PPO's initial rate x strength, decayed linearly to 1e-10 over bc.steps (ML-Agents' BCModule); 'decayed_ppo': PPO's decayed learning rate x the annealed strength (vrdemo's former semantics).",
    )
    loss_reduction: str = field(
        "mean",
        doc="Cross-entropy 'mean' (ML-Agents) or 'sum' (vrdemo's former semantics) over the action branches.",
    )
    max_grad_norm: float = field(
        0.0,
        doc="Gradient-norm clipping of the BC step; 0 turns it off (ML-Agents does not clip; vrdemo's former semantics: 0.5).",
    )

    def validate(self) -> None:
        if self.samples_per_update < 0 or self.max_grad_norm < 0:
            raise ConfigError("bc: samples_per_update and max_grad_norm must be 0 or positive")
        _one_of("bc.learning_rate_schedule", self.learning_rate_schedule, ("decayed_ppo", "mlagents"))
        _one_of("bc.loss_reduction", self.loss_reduction, ("sum", "mean"))


@dataclass
class PretrainConfig:
    epochs: int = field(
        200,
        doc="BC pretraining passes over the demonstrations before PPO (the issue's addition; 0 skips it).",
    )
    learning_rate: float = field(1e-3, doc="Adam learning rate of the pretraining.")
    val_fraction: float = field(
        0.2,
        doc="Demonstration episodes held out to report the pretraining's accuracy (they are still used during PPO's BC).",
    )


@dataclass
class CorrectionsConfig:
    weight: int = field(
        3,
        doc="Copies of each corrected episode's operator frames in the aggregate (train/finetune --corrections): BC batches and the GAIL expert pool draw from the demonstrations and these copies alike (HG-DAgger's aggregation; docs/training.md, 'Corrections'). 3 measured better than 1 on spheres (93.0% against 89.7%, 3 training seeds; docs/results.md).",
    )

    successful_only: bool = field(
        False,
        doc="Aggregate only the corrected episodes that succeeded (HG-DAgger takes every correction; a correction that failed teaches its failure, which is what the novel-object rounds show: docs/results.md, 'Corrections').",
    )

    def validate(self) -> None:
        if not 1 <= self.weight <= 100:
            raise ConfigError(f"corrections.weight must lie in 1..100, got {self.weight}")


@dataclass
class TrainConfig:
    """A whole training run (docs/training.md)."""

    stage: str = field(stages.HAND.name, doc="hand or lift.")
    algorithm: str = field(
        "ppo+gail+bc", doc="Which parts run: ppo, ppo+bc, ppo+gail, ppo+gail+bc (the paper's ablation)."
    )
    max_steps: int = field(
        2_000_000,
        doc="Environment steps of the run (the paper: 7M of a 10M schedule for the hand; 40-50M for the lift); 0: BC pretraining only (a BC baseline), no reinforcement learning.",
    )
    num_envs: int = field(64, doc="Scenes stepped together in the batched simulator.")
    seed: int = field(0, doc="Seed of the network, the scenes and the sampling.")
    checkpoint_every: int = field(
        200_000, doc="Environment steps between checkpoints (atomic; --resume starts from the last)."
    )
    eval_episodes: int = field(
        200, doc="Episodes of the evaluation run after training (the paper's test size)."
    )
    network: NetworkConfig = field(factory=NetworkConfig, doc="Policy network.")
    ppo: PPOConfig = field(factory=PPOConfig, doc="PPO.")
    gail: GAILConfig = field(factory=GAILConfig, doc="GAIL.")
    bc: BCConfig = field(factory=BCConfig, doc="BC during PPO.")
    pretrain: PretrainConfig = field(factory=PretrainConfig, doc="BC pretraining.")
    corrections: CorrectionsConfig = field(
        factory=CorrectionsConfig, doc="Operator corrections aggregated with the demonstrations."
    )
    hand_env: HandEnvConfig = field(
        factory=HandEnvConfig,
        doc="The training scenes of a hand-stage run (e.g. hand_env.objects with the procedural families: policies/hand-shapes.yaml); the evaluation after training keeps the stage's defaults, the paper's test.",
    )
    lift_env: LiftEnvConfig = field(factory=LiftEnvConfig, doc="The training scenes of a lift-stage run.")

    def env_config(self) -> HandEnvConfig | LiftEnvConfig | None:
        """The env config of this run's stage (its training scenes); None for a stage with no section here (its defaults)."""
        if self.stage == stages.HAND.name:
            return self.hand_env
        return self.lift_env if self.stage == stages.LIFT.name else None

    @property
    def uses_gail(self) -> bool:
        return "gail" in self.algorithm

    @property
    def uses_bc(self) -> bool:
        return self.algorithm.endswith("+bc")

    def validate(self) -> None:
        if self.stage not in stages.names():
            raise ConfigError(f"stage must be one of {', '.join(stages.names())}, got {self.stage!r}")
        if self.algorithm not in ALGORITHMS:
            raise ConfigError(f"algorithm must be one of {', '.join(ALGORITHMS)}, got {self.algorithm!r}")
        if self.max_steps < 0 or self.num_envs < 1:
            raise ConfigError("max_steps must be 0 or more and num_envs at least 1")
        if self.max_steps == 0 and not (self.uses_bc and self.pretrain.epochs > 0):
            raise ConfigError(
                "max_steps 0 trains BC pretraining only: it needs an algorithm with bc and pretrain.epochs > 0"
            )
        self.network.validate()
        self.ppo.validate()
        self.gail.validate()
        self.bc.validate()
        self.corrections.validate()


# vrdemo's own training semantics, before ML-Agents' became the defaults: what a
# policy file or run folder written before these keys existed means by leaving them out.
BEFORE_MLAGENTS_DEFAULTS: dict[str, dict[str, object]] = {
    "network": {"critic": "shared", "init": "torch"},
    "ppo": {"schedule": "linear", "max_grad_norm": 0.5, "ratio_clip": "joint"},
    "gail": {"penalty_on": "logit", "penalty_interpolation": "per_sample"},
    "bc": {"learning_rate_schedule": "decayed_ppo", "loss_reduction": "sum", "max_grad_norm": 0.5},
}


def saved_network_config(data: dict, where: str) -> NetworkConfig:
    """A network config read back from a file: keys it lacks take the values they had when it was written."""
    return from_dict(NetworkConfig, {**BEFORE_MLAGENTS_DEFAULTS["network"], **data}, where)


def saved_train_config(data: dict, where: str) -> TrainConfig:
    """A training config read back from a run folder, keys it lacks as in saved_network_config."""
    filled = dict(data)
    for section, old in BEFORE_MLAGENTS_DEFAULTS.items():
        filled[section] = {**old, **(data.get(section) or {})}
    return from_dict(TrainConfig, filled, where)


def _one_of(key: str, value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ConfigError(f"{key} must be one of {', '.join(allowed)}, got {value!r}")


def load_train_config(
    stage: str, path: str | Path | None = None, overrides: list[tuple] | tuple = ()
) -> TrainConfig:
    """The training config of `stage`: `path`, else the stage's own (policies/<stage>.yaml; else the defaults), with overrides applied in order."""
    from vrdemo.config import apply_overrides, load_yaml

    if path is not None and not Path(path).is_file():
        raise ConfigError(f"{path}: config file not found")
    path = Path(path) if path is not None else stages.get(stage).train_config
    cfg = load_yaml(TrainConfig, path) if path.is_file() else TrainConfig(stage=stage)
    if cfg.stage != stage:
        raise ConfigError(f"{path}: a config for the {cfg.stage} stage, not {stage}")
    return apply_overrides(cfg, overrides)

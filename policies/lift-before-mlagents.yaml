# The lift stage as policies/lift-many-demos.yaml trained it with vrdemo's former training semantics (shared
# critic, one joint ratio, PyTorch's initialisation, the BC step at PPO's decayed rate; docs/training.md). The
# lift figures of docs/results.md measured before the lift took ML-Agents' semantics were trained with these:
# their commands name this file (with --steps and --set pretrain.epochs=N where the figure's run differed).
stage: lift
algorithm: ppo+gail+bc
max_steps: 2500000
num_envs: 64
seed: 0
checkpoint_every: 200000
eval_episodes: 200
network: {hidden_units: 512, num_layers: 3, lstm: false, memory_size: 128, sequence_length: 64,
  normalize: false, critic: shared, init: torch}
ppo: {batch_size: 128, buffer_size: 16000, learning_rate: 0.0001, beta: 0.01, epsilon: 0.2,
  lambd: 0.95, num_epoch: 3, time_horizon: 64, gamma: 0.995, schedule: linear, max_grad_norm: 0.5,
  ratio_clip: joint}
gail: {strength: 0.01, gamma: 0.99, hidden_units: 128, learning_rate: 0.0003, use_actions: false,
  gradient_penalty: 10.0, penalty_on: logit, penalty_interpolation: per_sample}
bc: {strength: 0.1, steps: 0, num_epoch: 3, batch_size: 128,
  learning_rate_schedule: decayed_ppo, loss_reduction: sum, max_grad_norm: 0.5}
pretrain: {epochs: 20, learning_rate: 0.001, val_fraction: 0.2}

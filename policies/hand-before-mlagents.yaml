# The hand stage as policies/hand.yaml trained it with vrdemo's former semantics: ML-Agents' hyperparameters with vrdemo's own
# training semantics (shared critic, one joint ratio, ...; docs/training.md). Every figure of docs/results.md
# before the Table I over training seeds was measured with these; the PPO + GAIL ablation starts from it.
# Every key is documented in vrdemo/policies/config.py (and docs/training.md); `vrdemo train --stage hand` reads this.
stage: hand
algorithm: ppo+gail+bc
max_steps: 1000000
num_envs: 64
seed: 0
checkpoint_every: 100000
eval_episodes: 200
network: {hidden_units: 128, num_layers: 2, lstm: true, memory_size: 128, sequence_length: 64,
  normalize: false, critic: shared, init: torch}
ppo: {batch_size: 128, buffer_size: 16000, learning_rate: 0.0001, beta: 0.01, epsilon: 0.2,
  lambd: 0.95, num_epoch: 3, time_horizon: 64, gamma: 0.995, schedule: linear, max_grad_norm: 0.5,
  ratio_clip: joint}
gail: {strength: 0.01, gamma: 0.99, hidden_units: 128, learning_rate: 0.0003, use_actions: false,
  gradient_penalty: 10.0, penalty_on: logit, penalty_interpolation: per_sample}
bc: {strength: 0.1, steps: 0, num_epoch: 3, batch_size: 128,
  learning_rate_schedule: decayed_ppo, loss_reduction: sum, max_grad_norm: 0.5}
pretrain: {epochs: 200, learning_rate: 0.001, val_fraction: 0.2}

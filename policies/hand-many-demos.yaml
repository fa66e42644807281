# Hand stage from many demonstrations (about 600, e.g. augmented: docs/results.md): policies/hand.yaml with 10
# pretraining epochs instead of 200 (its cost grows with the demonstrations) and BC over at most 16,000 demonstration
# decisions per pass (as many as one PPO buffer), so BC during PPO costs no more than a PPO pass.
# Every key is documented in vrdemo/policies/config.py (and docs/training.md); `vrdemo train --stage hand` reads this.
# Training semantics: vrdemo's former ones (shared critic, joint ratio, ...; docs/training.md), with which
# this file's figures in docs/results.md were measured; ML-Agents' (the defaults now) are not measured here yet.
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
bc: {strength: 0.1, steps: 0, num_epoch: 3, batch_size: 128, samples_per_update: 16000,
  learning_rate_schedule: decayed_ppo, loss_reduction: sum, max_grad_norm: 0.5}
pretrain: {epochs: 10, learning_rate: 0.001, val_fraction: 0.2}

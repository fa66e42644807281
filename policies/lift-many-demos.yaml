# Lift stage from many demonstrations (about 1,000; docs/results.md): policies/lift.yaml with 20 pretraining
# epochs instead of 200 (its cost grows with the demonstrations; 20 already fit) and 2.5M steps.
# `vrdemo finetune --config policies/lift-many-demos.yaml --skill policies/hand/vN/hand.pt --dataset ...`
# ML-Agents' training semantics, as policies/lift.yaml; policies/lift-before-mlagents.yaml is this file with
# vrdemo's former ones.
stage: lift
algorithm: ppo+gail+bc
max_steps: 2500000
num_envs: 64
seed: 0
checkpoint_every: 200000
eval_episodes: 200
network: {hidden_units: 512, num_layers: 3, lstm: false, memory_size: 128, sequence_length: 64,
  normalize: false, critic: separate, init: mlagents}
ppo: {batch_size: 128, buffer_size: 16000, learning_rate: 0.0001, beta: 0.01, epsilon: 0.2,
  lambd: 0.95, num_epoch: 3, time_horizon: 64, gamma: 0.995, schedule: linear_to_floor,
  max_grad_norm: 0.0, ratio_clip: per_branch}
gail: {strength: 0.01, gamma: 0.99, hidden_units: 128, learning_rate: 0.0003, use_actions: false,
  gradient_penalty: 10.0, penalty_on: sigmoid, penalty_interpolation: per_element}
bc: {strength: 0.1, steps: 0, num_epoch: 3, batch_size: 128,
  learning_rate_schedule: mlagents, loss_reduction: mean, max_grad_norm: 0.0}
pretrain: {epochs: 20, learning_rate: 0.001, val_fraction: 0.2}

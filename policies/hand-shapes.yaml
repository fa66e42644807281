# Hand stage training over a distribution of shapes (#30; docs/results.md, "Training over a distribution
# of shapes"): policies/hand.yaml's training, its scenes drawn from the three primitives and the six
# procedural families (vrdemo/envs/shapes.py) at a friction drawn from [0.5, 1.0] (the paper's novel test
# is at 0.6). The demonstrations stay those of the primitives; RL meets the other shapes. The evaluation
# after training is the paper's test on the primitives, at 0.8.
# Every key is documented in vrdemo/policies/config.py (and docs/config.md); `vrdemo train --stage hand` reads this.
stage: hand
algorithm: ppo+gail+bc
max_steps: 1000000
num_envs: 64
seed: 0
checkpoint_every: 100000
eval_episodes: 200
network: {hidden_units: 128, num_layers: 2, lstm: true, memory_size: 128, sequence_length: 64,
  normalize: false, critic: separate, init: mlagents}
ppo: {batch_size: 128, buffer_size: 16000, learning_rate: 0.0001, beta: 0.01, epsilon: 0.2,
  lambd: 0.95, num_epoch: 3, time_horizon: 64, gamma: 0.995, schedule: linear_to_floor,
  max_grad_norm: 0.0, ratio_clip: per_branch}
gail: {strength: 0.01, gamma: 0.99, hidden_units: 128, learning_rate: 0.0003, use_actions: false,
  gradient_penalty: 10.0, penalty_on: sigmoid, penalty_interpolation: per_element}
bc: {strength: 0.1, steps: 0, num_epoch: 3, batch_size: 128, learning_rate_schedule: mlagents,
  loss_reduction: mean, max_grad_norm: 0.0}
pretrain: {epochs: 200, learning_rate: 0.001, val_fraction: 0.2}
hand_env:
  objects: [cube, cylinder, sphere, box, rod, capsule, ellipsoid, handled, ring]
  spawn: {friction: [0.5, 1.0]}

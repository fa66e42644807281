# Lift stage from about 1,000 demonstrations (the 30 samples + `vrdemo augment --per-demo 33`) in minutes:
# policies/lift-many-demos.yaml with 60 BC-pretraining epochs instead of 20 and 131,072 steps instead of 2.5M.
# With ~1,000 demonstrations the pretrained policy already lifts, so a short RL stage finishes it
# (docs/results.md, "The lift stage from the paper's 30 demonstrations, with augmentation": 3 training seeds).
# `vrdemo finetune --config policies/lift-fast.yaml --skill policies/hand/vN/hand.pt --dataset datasets/lift/vM`
stage: lift
algorithm: ppo+gail+bc
max_steps: 131072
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
pretrain: {epochs: 60, learning_rate: 0.001, val_fraction: 0.2}

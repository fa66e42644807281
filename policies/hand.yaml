# Hand stage (proximity grasp) training: the paper's section III-D.5 with ML-Agents' defaults,
# its semantics included (docs/training.md, "ML-Agents vs vrdemo"; #15). The schedules and BC's
# annealing run over max_steps (bc.steps 0; ML-Agents would keep BC constant there).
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

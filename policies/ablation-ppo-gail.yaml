# The semantics ablation (docs/results.md): PPO + GAIL on the hand stage from vrdemo's former semantics
# (policies/hand-before-mlagents.yaml: 0.2% and 0.0% with training seeds 0 and 1), one ML-Agents
# behaviour at a time, at half the hand stage's budget (500k steps, the schedules over them).
# `vrdemo experiment sweep policies/ablation-ppo-gail.yaml`
stage: hand
base: hand-before-mlagents.yaml
dataset: datasets/hand/v1   # relative to the store: the scripted operator's 15 (vrdemo ingest datasets/samples/hand-scripted into a fresh store)
train_seeds: 1
episodes: 200
grid:
  algorithm: [ppo+gail]
  pretrain.epochs: [0]
  max_steps: [500000]
variants:
  vrdemo's own semantics: {}
  ML-Agents' initialisation: {network.init: mlagents}
  separate critic: {network.critic: separate}
  ratio clipped per branch: {ppo.ratio_clip: per_branch}
  schedules to their floors: {ppo.schedule: linear_to_floor}
  no gradient clipping: {ppo.max_grad_norm: 0.0}
  GAIL penalty on D, per element: {gail.penalty_on: sigmoid, gail.penalty_interpolation: per_element}
  every ML-Agents behaviour: {network.init: mlagents, network.critic: separate, ppo.ratio_clip: per_branch,
    ppo.schedule: linear_to_floor, ppo.max_grad_norm: 0.0, gail.penalty_on: sigmoid,
    gail.penalty_interpolation: per_element}

# #15: PPO + GAIL on the hand stage with every ML-Agents behaviour, 3 training seeds (docs/results.md).
stage: hand
base: hand-mlagents.yaml
dataset: datasets/hand/v1   # relative to the store
train_seeds: 3
episodes: 200
grid:
  algorithm: [ppo+gail]
  pretrain.epochs: [0]

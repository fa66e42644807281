# PPO + GAIL from the human-like operator's 15 samples with a variational discriminator (VAIL,
# `gail.use_vail: true`, ML-Agents' option): does a bottleneck on what D reads of the states let
# PPO + GAIL learn from them with D on states alone (0.0% with the defaults; 65-70% with
# `gail.use_actions: true`; docs/results.md)?
# `vrdemo ingest datasets/samples/hand` (datasets/hand/v1 in a fresh store), then
# `vrdemo experiment sweep policies/ppo-gail-vail-human.yaml --threads-per-trial 2`
stage: hand
base: hand.yaml
dataset: datasets/hand/v1   # relative to the store: the human-like operator's 15 in a fresh store
train_seeds: 1   # measured with seed 0 (0.0%, docs/results.md)
episodes: 200
grid:
  algorithm: [ppo+gail]
  pretrain.epochs: [0]
variants:
  VAIL: {gail.use_vail: true}

# PPO + GAIL from the human-like operator's 15 samples (docs/results.md, "The hand stage from the
# human-like operator"): with the defaults it ends at 0.0% (3 training seeds); two single changes.
# `vrdemo ingest datasets/samples/hand` (datasets/hand/v1 in a fresh store), then
# `vrdemo experiment sweep policies/ppo-gail-human-samples.yaml`
stage: hand
base: hand.yaml
dataset: datasets/hand/v1   # relative to the store: the human-like operator's 15 in a fresh store
train_seeds: 1
episodes: 200
grid:
  algorithm: [ppo+gail]
  pretrain.epochs: [0]
variants:
  PyTorch initialisation: {network.init: torch}
  GAIL reads the actions: {gail.use_actions: true}

# PPO + GAIL with the discriminator reading the actions too (`gail.use_actions: true`), on the
# scripted operator's 15 samples: does the change that made PPO + GAIL learn from the
# human-like samples (docs/results.md) cost anything where the defaults already learn (87.6%)?
# `vrdemo ingest datasets/samples/hand-scripted` (datasets/hand/v1 in a fresh store), then
# `vrdemo experiment sweep policies/gail-actions-scripted.yaml --threads-per-trial 2`
stage: hand
base: hand.yaml
dataset: datasets/hand/v1   # relative to the store: the scripted operator's 15 in a fresh store
train_seeds: 3
episodes: 200
grid:
  algorithm: [ppo+gail]
  pretrain.epochs: [0]
variants:
  GAIL reads the actions: {gail.use_actions: true}

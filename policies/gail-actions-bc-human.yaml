# PPO + GAIL + BC 0.1 (the default algorithm) with the discriminator reading the actions too
# (`gail.use_actions: true`), on the human-like operator's 15 samples: what the change does
# where BC carries the hand stage (docs/results.md, "GAIL reading the actions").
# `vrdemo ingest datasets/samples/hand` (datasets/hand/v1 in a fresh store), then
# `vrdemo experiment sweep policies/gail-actions-bc-human.yaml --threads-per-trial 2`
stage: hand
base: hand.yaml
dataset: datasets/hand/v1   # relative to the store: the human-like operator's 15 in a fresh store
train_seeds: 3
episodes: 200
variants:
  GAIL reads the actions: {gail.use_actions: true}

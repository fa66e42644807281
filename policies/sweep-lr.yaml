# A sweep of the hand stage (docs/experiments.md): `vrdemo experiment sweep policies/sweep-lr.yaml`.
# 2 learning rates x 2 BC strengths at a quarter of the budget, 3 training seeds each: 12 trials.
stage: hand
base: hand.yaml
train_seeds: 3
episodes: 200
grid:
  ppo.learning_rate: [0.0001, 0.0003]
  bc.strength: [0.1, 0.2]
  max_steps: [262144]

"""The hand stage's env: the BarrettHand's model, its batched simulator (proximity grasp and the
force test), the gymnasium envs, the scripted expert and its pictures."""

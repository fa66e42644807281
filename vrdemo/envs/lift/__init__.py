"""The lift stage's env: the WAM arm and hand's model and kinematics, its batched simulator (reach,
the grasp skill, lift, force test), the grasp zones, the gymnasium envs, the scripted expert and
its pictures."""

"""MuJoCo environments of the two stages (they know nothing of the rest of vrdemo).

Importing this registers the gymnasium ids; no model is loaded until an env is made.
"""

import os

# Offscreen rendering by default: EGL works headless (Mesa without a GPU, or a GPU).
os.environ.setdefault("MUJOCO_GL", "egl")


def register() -> None:
    import gymnasium as gym

    if "vrdemo/ProximityGrasp-v0" not in gym.registry:
        gym.register(
            id="vrdemo/ProximityGrasp-v0",
            entry_point="vrdemo.envs.hand.env:ProximityGraspEnv",
            vector_entry_point="vrdemo.envs.hand.env:ProximityGraspVectorEnv",
        )
    if "vrdemo/GraspAndLift-v0" not in gym.registry:
        gym.register(
            id="vrdemo/GraspAndLift-v0",
            entry_point="vrdemo.envs.lift.env:GraspAndLiftEnv",
            vector_entry_point="vrdemo.envs.lift.env:GraspAndLiftVectorEnv",
        )


register()

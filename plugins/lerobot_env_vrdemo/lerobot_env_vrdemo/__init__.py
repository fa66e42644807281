"""LeRobot plugin: registers vrdemo's stages as env types `vrdemo_hand` and `vrdemo_lift`.

LeRobot's CLIs import every installed distribution named `lerobot_env_*` at start-up
(`lerobot.utils.import_utils.register_third_party_plugins`); this one only registers
the configs, which live in vrdemo (vrdemo/evaluation/lerobot_envs.py).
"""

from lerobot.envs.configs import EnvConfig

from vrdemo.evaluation.lerobot_envs import VrdemoHandEnv, VrdemoLiftEnv

EnvConfig.register_subclass("vrdemo_hand")(VrdemoHandEnv)
EnvConfig.register_subclass("vrdemo_lift")(VrdemoLiftEnv)

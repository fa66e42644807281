"""vrdemo: VR demonstrations to robot-hand skills (BarrettHand + WAM, MuJoCo, LeRobot)."""

__version__ = "0.1.0"

from vrdemo import envs as _envs  # noqa: E402,F401  (registers the gymnasium ids, cheaply)

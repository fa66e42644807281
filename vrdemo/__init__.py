"""vrdemo: VR demonstrations to robot-hand skills (BarrettHand + WAM, MuJoCo, LeRobot)."""

__version__ = "0.1.0"

from vrdemo import envs as _envs  # noqa: E402,F401  (registers the gymnasium ids, cheaply)


def code_revision() -> str:
    """The version, plus the git commit (and '+dirty') when running from a checkout.

    Training fingerprints use it, so a policy trained by other code is not reused.
    """
    import subprocess
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    if not (root / ".git").exists():
        return __version__
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "--short=12", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
        )
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no", "--", "vrdemo"],
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return __version__
    if head.returncode != 0:
        return __version__
    return f"{__version__}+g{head.stdout.strip()}" + ("+dirty" if dirty.stdout.strip() else "")

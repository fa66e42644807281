"""requirements.lock still satisfies pyproject.toml: a dependency edited without `make lock` fails here."""

import re
import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
# The lock is resolved for this platform only (Makefile, `make lock`).
LOCK_ENVIRONMENT = {
    "sys_platform": "linux",
    "platform_system": "Linux",
    "platform_machine": "x86_64",
    "python_version": "3.12",
    "python_full_version": "3.12.1",
    "implementation_name": "cpython",
    "platform_python_implementation": "CPython",
    "os_name": "posix",
}


def locked_pins() -> dict[str, tuple[str, int]]:
    """name -> (version, number of hashes) for every requirement in requirements.lock."""
    text = (ROOT / "requirements.lock").read_text()
    pins = {}
    for block in re.split(r"\n(?=[A-Za-z0-9])", text):
        match = re.match(r"([A-Za-z0-9][A-Za-z0-9._-]*)==(\S+)", block)
        if match:
            pins[canonicalize_name(match[1])] = (match[2], block.count("--hash=sha256:"))
    return pins


def locked_extras() -> list[str]:
    makefile = (ROOT / "Makefile").read_text()
    return re.search(r"^LOCK_EXTRAS := (.+)$", makefile, re.M)[1].split()


def test_the_lock_pins_every_dependency_of_pyproject_with_hashes():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = locked_extras()
    assert {"test", "ray"} <= set(extras), (
        "make test installs the test and ray extras: the lock must cover them"
    )
    requirements = list(project["dependencies"])
    for extra in extras:
        requirements += project["optional-dependencies"][extra]
    pins = locked_pins()
    assert len(pins) > 50
    problems = []
    for line in requirements:
        requirement = Requirement(line)
        if requirement.marker and not requirement.marker.evaluate(LOCK_ENVIRONMENT):
            continue
        name = canonicalize_name(requirement.name)
        if name not in pins:
            problems.append(f"{requirement} is not in requirements.lock")
        elif not requirement.specifier.contains(pins[name][0], prereleases=True):
            problems.append(f"{requirement} but requirements.lock pins {name}=={pins[name][0]}")
    assert not problems, "run `make lock` and commit requirements.lock:\n" + "\n".join(problems)
    unhashed = [name for name, (_, hashes) in pins.items() if hashes == 0]
    assert not unhashed, f"pins without hashes in requirements.lock: {unhashed}"

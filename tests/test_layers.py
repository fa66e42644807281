"""The package's layers: nothing imports upward, and packages of one layer know nothing of each other."""

import ast
from pathlib import Path

import vrdemo

# Bottom up (the developers' guide): readers and envs; stores; ingest and dataset tools;
# the scripted operator and policies; evaluation and record; benchmarks; the CLI.
LAYERS = {
    "config": 0,
    "paths": 0,
    "progress": 0,
    "webguard": 0,
    "jsonsafe": 0,
    "registry": 0,
    "readers": 1,
    "envs": 1,
    "store": 2,
    "ingest": 3,
    "dataset": 3,
    "synth": 4,
    "policies": 4,
    "augment": 4,
    "evaluation": 5,
    "record": 5,
    "bench": 6,
    "cli": 7,
}


def _imports(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("vrdemo."):
            found.add(node.module.split(".")[1])
        elif isinstance(node, ast.Import):
            found |= {a.name.split(".")[1] for a in node.names if a.name.startswith("vrdemo.")}
    return found


def test_nothing_imports_upward():
    root = Path(vrdemo.__file__).parent
    wrong = []
    for path in root.rglob("*.py"):
        parts = path.relative_to(root).parts
        package = parts[0] if len(parts) > 1 else path.stem
        if package == "__init__":
            continue
        assert package in LAYERS, f"{package} has no layer; add it to LAYERS"
        for used in _imports(path) - {package}:
            assert used in LAYERS, f"{path}: imports vrdemo.{used}, which has no layer"
            if LAYERS[used] >= LAYERS[package]:
                wrong.append(f"{path.relative_to(root)} imports vrdemo.{used}")
    assert not wrong, "upward or sideways imports:\n" + "\n".join(sorted(wrong))

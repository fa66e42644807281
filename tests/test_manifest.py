"""The typed manifest and `derive`: one way to write a version, and old manifests still read."""

import json

import pytest

from vrdemo.store.lineage import describe_version
from vrdemo.store.manifest import Manifest, ManifestError, derive, fingerprint_of, publish, read
from vrdemo.store.versions import MANIFEST, manifest_problems, versions

# What ingest and training wrote before manifests were typed (no manifest_version, no operation
# for ingest; a policy's parameters under `config`, its parents under `dataset` and `skill`).
OLD_INGEST = {
    "fingerprint": "a" * 64,
    "stage": "hand",
    "layout": 2,
    "created": "2026-12-16T10:00:00Z",
    "inputs": [{"file": "raw/hand_00.jsonl", "sha256": "b" * 64, "format": "jsonl"}],
    "parameters": {"hand_env": {"fingertip_coupling": 0.35}, "drop_failed": False},
    "episodes": 3,
    "replay_successes": 2,
    "counts": {"held": 1},
    "files": {"meta/info.json": "c" * 64},
}
OLD_POLICY = {
    "fingerprint": "d" * 64,
    "algorithm": "ppo+gail+bc",
    "steps": 4096,
    "dataset": "datasets/lift/v1",
    "skill": "policies/hand/v1/hand.pt",
    "config": {"stage": "lift", "seed": 3},
    "created": "2026-12-12T09:00:00Z",
    "summary": "ppo+gail+bc, 4,096 steps",
}


def test_old_manifests_read_as_typed():
    ingest = Manifest.from_dict(OLD_INGEST)
    assert ingest.operation == "ingest" and ingest.manifest_version == 0 and ingest.kind == "dataset"
    assert ingest.episodes == 3 and ingest.replay_successes == 2 and ingest.details == {"counts": {"held": 1}}
    assert ingest.env_parameters["hand_env"] == {"fingertip_coupling": 0.35}
    policy = Manifest.from_dict(OLD_POLICY, "checkpoint")
    assert policy.operation == "train" and policy.kind == "checkpoint" and policy.stage == "lift"
    assert policy.parameters == {"stage": "lift", "seed": 3} and "config" not in policy.details
    assert policy.parents == ["datasets/lift/v1", "policies/hand/v1/hand.pt"]
    assert policy.details["steps"] == 4096


def test_a_manifest_round_trips_and_augment_records_its_envs():
    m = Manifest(
        operation="augment",
        fingerprint="e" * 64,
        stage="lift",
        parameters={"per_demo": 2},
        parents=["datasets/lift/v1"],
        parent_fingerprints=["a" * 64],
        layout=2,
        episodes=5,
        details={"generated": 4, "env_parameters": {"lift_env": {"n_pos": 40}}},
    )
    back = Manifest.from_dict(json.loads(json.dumps(m.to_dict())))
    assert back == m
    assert back.env_parameters == {"lift_env": {"n_pos": 40}}  # not the augment's own parameters
    assert back.get("generated") == 4 and back.get("parents") == ["datasets/lift/v1"]


def test_bad_manifests_are_refused():
    with pytest.raises(ManifestError, match="unknown operation"):
        Manifest(operation="shuffle", fingerprint="f", stage=None, parameters={})
    with pytest.raises(ManifestError, match="own fields"):
        Manifest(operation="merge", fingerprint="f", stage=None, parameters={}, details={"parents": []})
    with pytest.raises(ManifestError, match="no fingerprint"):
        Manifest.from_dict({"stage": "hand"})


def _dataset_files(folder):
    (folder / "meta").mkdir(parents=True)
    (folder / "meta" / "info.json").write_text("{}")


def _manifest(digest, operation="filter"):
    return Manifest(operation=operation, fingerprint=digest, stage="hand", parameters={"seed": 1})


def test_derive_finds_the_version_it_made_and_never_prepares_it_twice(tmp_path):
    root = tmp_path / "store"
    digest = fingerprint_of({"operation": "filter", "seed": 1})
    calls = []

    def prepare():
        calls.append(1)
        return _manifest(digest), _dataset_files

    first, reused = derive(root, digest, prepare)
    assert (first.name, reused) == ("v1", False)
    again, reused = derive(root, digest, prepare)
    assert (again, reused) == (first, True) and len(calls) == 1
    assert manifest_problems(first) == []  # the manifest vouches for every file written
    assert read(first) == Manifest.from_dict(json.loads((first / "meta" / MANIFEST).read_text()))
    other = fingerprint_of({"operation": "filter", "seed": 2})
    second, reused = derive(root, other, lambda: (_manifest(other), _dataset_files))
    assert (second.name, reused) == ("v2", False)


def test_a_failed_derivation_leaves_no_version(tmp_path):
    root = tmp_path / "store"

    def broken(folder):
        _dataset_files(folder)
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        derive(root, "1" * 64, lambda: (_manifest("1" * 64), broken))
    assert versions(root) == [] and [p.name for p in root.iterdir()] == [".lock"]
    with pytest.raises(ManifestError, match="fingerprint"):
        derive(root, "2" * 64, lambda: (_manifest("3" * 64), _dataset_files))
    assert versions(root) == []


def test_a_policy_is_published_with_its_manifest_at_its_root(tmp_path):
    def files(folder):
        folder.mkdir()
        (folder / "hand.pt").write_bytes(b"weights")

    m = Manifest(
        operation="train",
        fingerprint="9" * 64,
        stage="hand",
        parameters={"seed": 0},
        parents=["datasets/hand/v1"],
        summary="bc, 0 steps",
        details={"algorithm": "bc", "steps": 0},
    )
    version = publish(tmp_path / "policies", m, files)
    written = json.loads((version / MANIFEST).read_text())
    assert written["operation"] == "train" and written["files"]["hand.pt"]
    info = describe_version("checkpoint", version)
    assert info.parents == ["datasets/hand/v1"] and info.summary == "bc, 0 steps"


def test_old_versions_still_describe_themselves(tmp_path):
    dataset, policy = tmp_path / "v1", tmp_path / "v2"
    (dataset / "meta").mkdir(parents=True)
    (dataset / "meta" / MANIFEST).write_text(json.dumps(OLD_INGEST))
    policy.mkdir()
    (policy / MANIFEST).write_text(json.dumps(OLD_POLICY))
    ingested = describe_version("dataset", dataset)
    assert ingested.parents == ["1 raw logs in raw"] and ingested.summary.startswith("ingest: 3 episodes")
    trained = describe_version("checkpoint", policy)
    assert trained.parents == ["datasets/lift/v1", "policies/hand/v1/hand.pt"]
    (policy / MANIFEST).write_text("{")
    assert describe_version("checkpoint", policy).summary == "manifest unreadable"

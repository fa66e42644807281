import pytest

from vrdemo.config import ConfigError, describe, from_dict, load_yaml, to_dict
from vrdemo.envs.hand.config import HandEnvConfig
from vrdemo.envs.lift.config import LiftEnvConfig


@pytest.mark.parametrize("cls", [HandEnvConfig, LiftEnvConfig])
def test_roundtrip(cls):
    cfg = cls()
    again = from_dict(cls, to_dict(cfg))
    assert again == cfg


def test_unknown_key_is_named(tmp_path):
    path = tmp_path / "hand.yaml"
    path.write_text("joint_sped: 2.0\n")
    with pytest.raises(ConfigError, match=r"hand.yaml.*joint_sped"):
        load_yaml(HandEnvConfig, path)


@pytest.mark.parametrize(
    "data, message",
    [
        ({"spawn": {"mass": [-0.1, 0.2]}}, "mass"),
        ({"objects": ["pyramid"]}, "unknown object type 'pyramid'"),
        ({"dt_fixed": 0.025, "physics_dt": 0.002}, "whole multiple"),
        ({"joint_speed": "fast"}, "expected a number"),
        ({"friction": 0}, "friction"),
        ({"initial_targets": [0.0]}, "8 values"),
    ],
)
def test_bad_values(data, message):
    with pytest.raises(ConfigError, match=message):
        from_dict(HandEnvConfig, data, "cfg")


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_yaml(HandEnvConfig, tmp_path / "absent.yaml")


@pytest.mark.parametrize("cls", [HandEnvConfig, LiftEnvConfig])
def test_every_field_documented(cls):
    for key, _default, doc in describe(cls):
        assert doc, f"{key} has no documentation"


@pytest.mark.parametrize(
    "data, message",
    [
        ({"tasks": ["middle"]}, "tasks"),
        ({"force_test_seconds": 0.13}, "whole multiple"),
        ({"workspace_low": [0.9, -0.45, 0.16]}, "below"),
        ({"spawn": {"radius": [0.04, 0.03]}}, "radius"),
        ({"n_pos": 0}, "n_pos"),
    ],
)
def test_bad_lift_values(data, message):
    with pytest.raises(ConfigError, match=message):
        from_dict(LiftEnvConfig, data, "cfg").validate()


@pytest.mark.parametrize(
    "cls, doc",
    [
        (HandEnvConfig, "docs/envs.md"),
        (LiftEnvConfig, "docs/envs.md"),
        ("vrdemo.policies.config:TrainConfig", "docs/training.md"),
        ("vrdemo.record.config:RecordConfig", "docs/record.md"),
        ("vrdemo.augment:AugmentConfig", "docs/augment.md"),
    ],
)
def test_docs_list_every_default(cls, doc):
    """The config tables in the docs say what the code's defaults are."""
    import importlib

    from vrdemo.paths import PROJECT_ROOT

    if isinstance(cls, str):
        module, name = cls.split(":")
        cls = getattr(importlib.import_module(module), name)
    text = (PROJECT_ROOT / doc).read_text()
    envs = (PROJECT_ROOT / "docs/envs.md").read_text()

    def listed(key: str, default: str) -> bool:
        section, _, rest = key.partition(".")
        if section in (
            "hand_env",
            "lift_env",
        ):  # a training config's env sections are the env configs of envs.md
            return f"| `{rest}` | `{default}` |" in envs
        return f"| `{key}` | `{default}` |" in text

    missing = [key for key, default, _ in describe(cls) if not listed(key, default)]
    assert not missing, f"{doc} is out of date for {missing}"


@pytest.mark.parametrize(
    "name",
    [
        "hand.yaml",
        "hand-shapes.yaml",
        "lift.yaml",
        "lift-many-demos.yaml",
        "lift-fast.yaml",
        "lift-before-mlagents.yaml",
    ],
)
def test_shipped_training_configs_load_and_validate(name):
    from pathlib import Path

    from vrdemo.policies.config import TrainConfig

    config = load_yaml(TrainConfig, Path(__file__).parents[1] / "policies" / name)
    config.validate()
    assert config.stage == name.split(".")[0].split("-")[0]


def test_the_lift_configs_train_on_mlagents_semantics_and_one_keeps_the_former():
    """Every lift config but lift-before-mlagents.yaml has ML-Agents' semantics (the defaults); that one is
    lift-many-demos.yaml with vrdemo's former semantics and nothing else changed."""
    from pathlib import Path

    from vrdemo.config import to_dict
    from vrdemo.policies.config import BEFORE_MLAGENTS_DEFAULTS, TrainConfig

    folder = Path(__file__).parents[1] / "policies"
    defaults = to_dict(TrainConfig(stage="lift"))
    for name in ("lift.yaml", "lift-many-demos.yaml", "lift-fast.yaml"):
        config = to_dict(load_yaml(TrainConfig, folder / name))
        for section, old in BEFORE_MLAGENTS_DEFAULTS.items():
            for key in old:
                assert config[section][key] == defaults[section][key], (name, section, key)
    former = to_dict(load_yaml(TrainConfig, folder / "lift-before-mlagents.yaml"))
    many = to_dict(load_yaml(TrainConfig, folder / "lift-many-demos.yaml"))
    for section, old in BEFORE_MLAGENTS_DEFAULTS.items():
        assert all(former[section][k] == v != many[section][k] for k, v in old.items()), section
        many[section].update(old)
    assert former == many


def test_the_fast_lift_config_is_the_many_demos_one_with_its_two_changes():
    """lift-fast.yaml says it is lift-many-demos.yaml with 60 pretraining epochs and 131,072 steps: nothing else."""
    from pathlib import Path

    from vrdemo.config import to_dict
    from vrdemo.policies.config import TrainConfig

    folder = Path(__file__).parents[1] / "policies"
    fast, many = (
        to_dict(load_yaml(TrainConfig, folder / n)) for n in ("lift-fast.yaml", "lift-many-demos.yaml")
    )
    assert (fast["max_steps"], fast["pretrain"]["epochs"]) == (131_072, 60)
    many["max_steps"], many["pretrain"]["epochs"] = 131_072, 60
    assert fast == many


@pytest.mark.parametrize("stage", ["hand", "lift"])
@pytest.mark.parametrize("key", ["force_test_seconds", "hold_max_displacement", "hold_max_rotation"])
def test_both_stages_refuse_a_force_test_that_cannot_hold(stage, key):
    """One force test, one set of checks: each stage's env config gives it the same parameters."""
    from vrdemo.envs import stages

    spec = stages.get(stage)
    with pytest.raises(ConfigError, match=f"{key} must be positive"):
        from_dict(spec.sim_config, {key: 0.0}).validate()
    assert spec.sim_config().force_test.max_rotation == 0.6


@pytest.mark.parametrize("stage", ["hand", "lift"])
@pytest.mark.parametrize(
    "timing, message",
    [
        ({"dt_fixed": 0.025}, r"dt_fixed \(0.025\) must be a whole multiple of physics_dt \(0.002\)"),
        ({"physics_dt": 0.0}, "dt_fixed and physics_dt must be positive"),
        ({"dt_fixed": 0.001}, "whole multiple"),  # less than one physics step a decision
    ],
)
def test_both_stages_refuse_a_decision_that_is_not_whole_physics_steps(stage, timing, message):
    """One decision timing, one set of checks (envs/timing.py) for every stage's env config."""
    from vrdemo.envs import stages

    spec = stages.get(stage)
    with pytest.raises(ConfigError, match=message):
        from_dict(spec.sim_config, timing).validate()
    assert spec.sim_config().substeps == 10

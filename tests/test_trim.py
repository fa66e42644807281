"""`vrdemo edit trim` on hand-made lift episodes with known idle lead-in and tail."""

import numpy as np
import pytest
from typer.testing import CliRunner

from handmade import hand_dataset, lift_dataset, steady_hand_actions
from vrdemo.cli import app
from vrdemo.dataset.edit import trim_dataset
from vrdemo.dataset.loading import DatasetError, open_dataset
from vrdemo.dataset.validate import validate
from vrdemo.store.versions import file_hashes

runner = CliRunner()


def _hesitant_lift(lead: int, moves: int, hesitation: int, skill: int):
    """Idle `lead` decisions, `moves` moving ones, idle `hesitation`, the activation, then the skill's frames."""
    k = lead + moves + hesitation + 1 + skill
    actions = np.zeros((k, 6), np.int64)
    actions[lead : lead + moves, 0] = 1
    actions[lead + moves + hesitation, 5] = 1
    control = np.arange(k) <= lead + moves + hesitation
    return actions, control


def test_trim_cuts_the_idle_decisions(tmp_path, temporary_store):
    source = lift_dataset(tmp_path / "lift", [_hesitant_lift(5, 10, 6, 8), _hesitant_lift(0, 12, 0, 8)])
    before = file_hashes(source)
    result = runner.invoke(app, ["edit", "trim", str(source), "--idle-lead", "--idle-tail"])
    assert result.exit_code == 0, result.stdout
    trimmed = open_dataset(temporary_store / "datasets" / "lift" / "v1")
    assert list(trimmed.episodes["length"]) == [30 - 11, 21]
    first = trimmed.episode_frames(0)
    original = open_dataset(source).episode_frames(0)
    kept = np.r_[5:15, 21:30]  # the moves, then the activation and the skill
    for key in ("action.discrete", "action"):
        assert np.array_equal(first[key], original[key][kept])
    for key in ("observation.state", "observation.environment_state"):
        assert np.allclose(first[key], original[key][kept])
    assert list(first["frame_index"]) == list(range(19)) and np.allclose(
        first["timestamp"], np.arange(19) / 50
    )
    assert validate(trimmed.root) == []  # indices, timestamps and stats agree with the data
    assert (
        trimmed.vrdemo_episodes[0]["trimmed"] == {"lead": 5, "tail": 6}
        and trimmed.vrdemo_episodes[0]["frames"] == 19
    )
    assert trimmed.manifest["operation"] == "trim" and trimmed.manifest["parents"] == [str(source)]
    assert file_hashes(source) == before
    only_lead, _ = trim_dataset(source, lead=True, tail=False, episodes=[0])
    assert list(open_dataset(only_lead).episodes["length"]) == [25, 21]
    assert len(open_dataset(only_lead).vrdemo_episodes) == 2 and validate(only_lead) == []
    assert trim_dataset(source, True, True) == (trimmed.root, True)  # the same trim finds its version


def test_trim_refuses_what_it_cannot_do(tmp_path):
    hand = hand_dataset(tmp_path / "hand", [steady_hand_actions()])
    with pytest.raises(DatasetError, match="fixed number of decisions"):
        trim_dataset(hand)
    still = np.zeros((12, 6), np.int64), np.ones(12, bool)  # never moves, never activates
    lift = lift_dataset(tmp_path / "lift", [_hesitant_lift(2, 3, 1, 4), still])
    before = file_hashes(lift)
    result = runner.invoke(app, ["edit", "trim", str(lift), "--idle-lead"])
    assert (
        result.exit_code == 2
        and "episode 1 is idle throughout" in result.stdout
        and "leave it empty" in result.stdout
    )
    assert file_hashes(lift) == before and not (tmp_path / "lift" / "v2").exists()
    assert runner.invoke(app, ["edit", "trim", str(lift)]).exit_code == 2
    assert (
        "no episode 9"
        in runner.invoke(app, ["edit", "trim", str(lift), "--idle-lead", "--episodes", "9"]).stdout
    )

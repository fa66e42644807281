"""Where the tests find the corpus of real human hands (docs/real-hands-sources.md).

The corpus is converted from public captures by tools/make_real_hands.py and is
not committed. It is looked for, in order:

1. $VRDEMO_REAL_HANDS, when set: there only, so a run can be pointed at a folder
   without it (an empty one) to see what absence does;
2. ../shared/real_hands beside the checkout: the steering repo's shared folder,
   where CI finds it;
3. tests/data/real_hands: where the tool writes it by default.

Tests that read it are marked `corpus`: deselected by default (`make test`),
run by `make test-corpus` (`pytest -m corpus`), and failed, never skipped, when
the corpus is not found. `python tests/corpus.py` says where it is, or exits 1
saying where it looked and how to build it.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

ENV = "VRDEMO_REAL_HANDS"
CHECKOUT = Path(__file__).resolve().parents[1]


def places() -> list[Path]:
    """The folders looked in, in order."""
    explicit = os.environ.get(ENV)
    if explicit:
        return [Path(explicit)]
    return [CHECKOUT.parent / "shared" / "real_hands", CHECKOUT / "tests" / "data" / "real_hands"]


def holds_corpus(folder: Path) -> bool:
    return folder.is_dir() and any(folder.glob("*.jsonl"))


def find_real_hands() -> Path | None:
    """The first place holding the corpus' logs, or None."""
    return next((p for p in places() if holds_corpus(p)), None)


def missing_message() -> str:
    if os.environ.get(ENV):
        looked = f"in ${ENV} only: {places()[0]}"
    else:
        looked = "in (${} unset):\n{}".format(ENV, "\n".join(f"  {p}" for p in places()))
    return (
        f"the corpus of real human hands (its *.jsonl logs) is not found; looked {looked}\n"
        "Build it with tools/make_real_hands.py from the three public repositories at the commits that "
        "docs/real-hands-sources.md names (steps: docs/ingest.md, 'The corpus of real hands'), "
        f"or point ${ENV} at a folder holding it."
    )


def require_real_hands() -> Path:
    """The corpus folder; fails the calling test with `missing_message` when there is none."""
    import pytest

    found = find_real_hands()
    if found is None:
        pytest.fail(missing_message(), pytrace=False)
    return found


if __name__ == "__main__":
    found = find_real_hands()
    if found is None:
        print(missing_message(), file=sys.stderr)
        sys.exit(1)
    print(f"corpus of real hands: {found}")

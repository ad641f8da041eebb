"""tests/scheduling.py names only what exists: every file of SHARED, SPLIT, COST and QUICK is a test file of tests/,
and every test a pattern of COST, SHARED_TESTS or QUICK names (file::test_function...) is defined in that file, so
that a renamed file or test cannot leave an entry that silently orders or marks nothing."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from scheduling import COST, QUICK, SHARED, SHARED_TESTS, SPLIT

TESTS = Path(__file__).resolve().parent
UNITS = set(SHARED.values()) | set(SHARED_TESTS.values())  # unit names of their own, not files
ENTRIES = sorted({*SHARED, *SPLIT, *COST, *SHARED_TESTS, *QUICK})


@pytest.mark.parametrize("entry", ENTRIES)
def test_entry_names_an_existing_file_and_test(entry: str) -> None:
    if entry in UNITS:
        return
    name, _, test = entry.partition("::")
    path = TESTS / name
    assert path.is_file(), f"tests/scheduling.py names {name}, which is not in tests/"
    function = re.match(r"[A-Za-z0-9_]*", test).group(0)
    if function:  # a pattern's literal start: the test function's name or its beginning
        assert re.search(rf"^def {function}", path.read_text(encoding="utf-8"), re.M), (
            f"tests/scheduling.py names {entry}: {name} defines no test starting {function}")


def test_shared_units_have_a_cost() -> None:
    """The shared units (one worker runs all their tests) are the long ones: each has its measured cost."""
    assert UNITS <= set(COST), sorted(UNITS - set(COST))

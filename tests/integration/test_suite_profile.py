"""The suite draws the same Hypothesis examples everywhere (tests/conftest.py)."""

import os

import pytest

from hypothesis import given, settings
from hypothesis import strategies as st

from tests.conftest import PROFILE


def test_the_suite_is_derandomized_without_a_database_unless_fuzzing():
    current = settings()
    if PROFILE == "fuzz":
        assert not current.derandomize
    else:
        assert os.environ.get("GRADEDGE_HYPOTHESIS_PROFILE", "gradedge") == "gradedge"
        assert current.derandomize
    assert current.database is None


DRAWN = []


@settings(max_examples=5)
@given(st.integers())
def _draw(x):
    DRAWN.append(x)


def test_two_runs_of_a_property_draw_the_same_examples():
    if PROFILE == "fuzz":
        pytest.skip("the fuzz profile draws random examples")
    _draw()
    first = list(DRAWN)
    DRAWN.clear()
    _draw()
    assert DRAWN == first and len(first) == 5

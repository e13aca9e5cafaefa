"""The suite draws the same Hypothesis examples everywhere, and its processes collect
garbage as the program does (tests/conftest.py)."""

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


def test_the_test_processes_collect_garbage_as_the_program_does():
    import gc

    from gradedge.experiments import cli

    assert gc.get_threshold() == cli.GC_THRESHOLDS
    assert gc.get_freeze_count() > 0  # the collected suite, frozen (tests/conftest.py)

"""Shared test fixtures: the one way tests find the data in ``../shared``.

``../shared`` is resolved from the repository root (the folder above ``tests/``),
never from an absolute path; tests that need its data take the fixture and skip,
with the reason, when a checkout has no ``../shared`` beside it.
"""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
FR079 = SHARED / "data" / "fr079" / "fr079.log"


@pytest.fixture(scope="session")
def fr079() -> Path:
    """Path of the fr079 CARMEN log in ``../shared/data/fr079``; skips when absent."""
    if not FR079.is_file():
        pytest.skip(f"the fr079 log is not beside this checkout (looked for {FR079})")
    return FR079

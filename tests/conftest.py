"""Shared test fixtures: where the corpus of real files is, and the repository's own fixtures."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

FIXTURES = Path(__file__).parent / "fixtures"
REPOSITORY = Path(__file__).parent.parent


@pytest.fixture(scope="session")
def corpus() -> Path:
    """The folder named by GROUNDPLAN_CORPUS; tests that need it skip when it is unset."""
    folder = os.environ.get("GROUNDPLAN_CORPUS")
    if not folder:
        pytest.skip("GROUNDPLAN_CORPUS is unset: the corpus of real files is not available")
    path = Path(folder)
    if not path.is_dir():
        pytest.fail(f"GROUNDPLAN_CORPUS={folder} is not a folder")
    return path


@pytest.fixture(scope="session")
def fixtures() -> Path:
    return FIXTURES

"""Makes tests/grammar/strategies.py importable as ``rmpl_strategies`` from any test here.

tests/grammar is deliberately not a package: a package named ``grammar`` under tests/ could shadow
the real one. So the shared hypothesis strategies are loaded by path, once, before the test
modules of this folder are imported, whatever the import mode and however pytest is started.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

_NAME = "rmpl_strategies"

if _NAME not in sys.modules:
    _spec = importlib.util.spec_from_file_location(_NAME, Path(__file__).with_name("strategies.py"))
    _module = importlib.util.module_from_spec(_spec)
    sys.modules[_NAME] = _module
    _spec.loader.exec_module(_module)


def pytest_configure(config: pytest.Config) -> None:
    # pyproject.toml registers the mark too; a copy of tests/ run without it still knows it.
    config.addinivalue_line("markers", "slow: long cases; .ci/run still runs them")

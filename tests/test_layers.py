"""The rules of the house, checked on the source: arrows point down, the Session is the door.

console -> engine -> grammar: grammar imports neither engine nor console, engine never imports
console, and console reaches the engine only through engine.session.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _imports(path: Path) -> set[str]:
    """Every module a file imports, wherever the import statement is."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def _files(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


@pytest.mark.parametrize("path", _files("grammar"), ids=lambda p: p.name)
def test_grammar_knows_no_engine_and_no_console(path):
    assert not {n for n in _imports(path) if n.split(".")[0] in ("engine", "console")}


@pytest.mark.parametrize("path", _files("engine"), ids=lambda p: str(p.relative_to(ROOT)))
def test_the_engine_never_imports_the_console(path):
    assert not {n for n in _imports(path) if n.split(".")[0] == "console"}


@pytest.mark.parametrize("path", _files("console"), ids=lambda p: p.name)
def test_the_console_reaches_the_engine_only_through_the_session(path):
    reached = {n for n in _imports(path) if n.split(".")[0] == "engine"}
    assert reached <= {"engine", "engine.session"} | {
        n for n in reached if n.startswith("engine.session.")}

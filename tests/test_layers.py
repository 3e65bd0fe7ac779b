"""The rules of the house, checked on the source: arrows point down, no cycles, the Session is the door.

The layers, lowest first (docs/layout.md): grammar; engine.files; the engine's rooms planning,
motion, scene, grounding, execution; the map picture (engine.mapfigure); the stages' names
(engine.stage); the advice loop (engine.advice); the pipeline (engine.mission); the door
(engine.session); the console; bench, a face above the console. A
module imports only its own room or a lower layer, every import counted, wherever it stands (typing-only and function-local
ones too); the module graph has no cycle; the console reaches the engine only through the Session.
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx
import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("grammar", "engine", "console", "bench")

# Each layer, lowest first, as the prefixes of the modules it holds.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("grammar",),
    ("engine.files",),
    ("engine.cache",),
    ("engine.planning",),
    ("engine.motion",),
    ("engine.scene",),
    ("engine.grounding",),
    ("engine.execution",),
    ("engine.mapfigure",),
    ("engine.stage",),
    ("engine.advice",),
    ("engine.mission",),
    ("engine.session",),
    ("console",),
    ("bench",),
)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES: dict[str, Path] = {_module_name(p): p for package in PACKAGES
                            for p in sorted((ROOT / package).rglob("*.py"))}


def _resolve(name: str) -> str | None:
    """The project module an imported name lives in: the longest known module prefix."""
    parts = name.split(".")
    for end in range(len(parts), 0, -1):
        candidate = ".".join(parts[:end])
        if candidate in MODULES:
            return candidate
    return None


def _imports(module: str) -> set[str]:
    """Every project module that ``module`` imports, wherever the import statement is."""
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            names = [f"{base}.{alias.name}" for alias in node.names] + [base]
        else:
            continue
        found.update(r for r in map(_resolve, names) if r is not None and r != module)
    return found


def _layer(module: str) -> int:
    for rank, prefixes in enumerate(LAYERS):
        if any(module == p or module.startswith(p + ".") for p in prefixes):
            return rank
    raise AssertionError(f"{module} is in no layer of tests/test_layers.py: give it one")


def _room(module: str) -> str:
    """The room a module belongs to: its layer's prefix (package __init__ modules by their own)."""
    for prefixes in LAYERS:
        for p in prefixes:
            if module == p or module.startswith(p + "."):
                return p
    return module


GRAPH = nx.DiGraph((m, target) for m in MODULES for target in _imports(m))
GRAPH.add_nodes_from(MODULES)
# A package's own __init__ (engine, engine.planning, ...) holds only its docstring: a door, not a
# layer; importing ``from engine.planning import stn`` reaches engine.planning.stn, not it.
PACKAGE_DOORS = {m for m, p in MODULES.items() if p.name == "__init__.py"}


def test_every_module_has_a_layer():
    for module in set(MODULES) - PACKAGE_DOORS:
        _layer(module)


@pytest.mark.parametrize("module", sorted(set(MODULES) - PACKAGE_DOORS))
def test_every_import_points_down_or_stays_in_its_room(module):
    upward = sorted(t for t in GRAPH.successors(module) if t not in PACKAGE_DOORS
                    and _layer(t) > _layer(module))
    assert not upward, f"{module} imports a higher layer: {upward}"
    sideways = sorted(t for t in GRAPH.successors(module) if t not in PACKAGE_DOORS
                      and _layer(t) == _layer(module) and _room(t) != _room(module))
    assert not sideways, f"{module} imports a room of its own layer: {sideways}"


def test_the_module_graph_has_no_cycle_typing_imports_included():
    cycles = [sorted(c) for c in nx.strongly_connected_components(GRAPH) if len(c) > 1]
    assert not cycles, f"import cycles: {cycles}"


@pytest.mark.parametrize("module", sorted(m for m in MODULES if m.startswith("console")))
def test_the_console_reaches_the_engine_only_through_the_session(module):
    reached = {t for t in GRAPH.successors(module) if t.startswith("engine")}
    assert reached <= {"engine", "engine.session"}, sorted(reached)


def test_the_layers_check_sees_the_arrows_it_forbids():
    """The scan itself: a module known to import others is seen to, through every import form."""
    assert {"engine.planning.stn", "engine.planning.stnu"} <= set(
        GRAPH.successors("engine.planning.networks"))
    assert "engine.session" in set(GRAPH.successors("console.commands"))
    assert GRAPH.number_of_edges() > 200

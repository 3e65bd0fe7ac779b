"""The built-in office's domain, robot and mission commands, shared by the engine's tests.

Importable from any test (pyproject's pytest ``pythonpath`` puts this folder on the path); the
office's scene graph itself is a fixture in conftest.py, built once per run.
"""

from __future__ import annotations

from grammar.command import MissionCommand, parse_mission
from grammar.parse import parse_file
from engine.scene import worlds
from engine.planning.domain import build_domain
from engine.motion.vehicles import load_vehicles

DOMAIN_PROGRAM = parse_file(worlds.domain_path())
DOMAIN = build_domain([DOMAIN_PROGRAM])
(ROBOT,) = load_vehicles(worlds.vehicles_path())


def mission(target: str = "plant", room: str = "hallway", action: str = "move-and-water",
            agent: str = "robot", upper: float = 3600) -> MissionCommand:
    """The office mission command ``[agent, action, target, room, (0, upper)]``."""
    return parse_mission(f'["{agent}", "{action}", "{target}", "{room}", (0,{upper})]')

"""What the console shows of the session: ``show TOPIC``, the ``map``, the state, the scene tree.

Owns the views a face draws from the Session's results (the map's scene, the scene outline, the
state in words) and the text of ``show``; console.commands reads the command and calls these. It
runs no mission and changes no state: every function here only looks.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from console import mapview, render
from engine.session import Session, symbol
from grammar.command import Topic
from grammar.errors import GroundplanError

if TYPE_CHECKING:
    from engine.session import Execution, PlanResult, StepReport

__all__ = ["OutlineObject", "OutlineRoom", "OutlineBuilding", "SceneOutline", "Vocabulary",
           "state_of", "topic", "map_scene", "scene_outline", "vocabulary"]


@dataclass(frozen=True)
class OutlineObject:
    """An object in the scene tree: its id, name, class and where it is on the map."""

    id: int
    symbol: str
    name: str
    cls: str
    position: tuple[float, float]


@dataclass(frozen=True)
class OutlineRoom:
    """A room in the scene tree, with its type and the objects in it."""

    id: int
    symbol: str
    name: str
    type: str
    objects: tuple[OutlineObject, ...]


@dataclass(frozen=True)
class OutlineBuilding:
    """A building in the scene tree (``name`` is the scene's when it has no building node)."""

    name: str
    rooms: tuple[OutlineRoom, ...]


@dataclass(frozen=True)
class SceneOutline:
    """The scene as the TUI's tree shows it: buildings, rooms, objects; and those in no room."""

    world: str
    buildings: tuple[OutlineBuilding, ...]
    elsewhere: tuple[OutlineObject, ...]


def state_of(session: Session, vehicles: Path | None, last_plan: PlanResult | None,
             execution: StepReport | Execution | None) -> render.ConsoleState:
    """What the session holds now, in words (``vehicles`` the file loaded, if any)."""
    run = session.last_run
    programs = session.domain_programs
    time = getattr(execution, "time", None)
    return render.ConsoleState(
        world=str(session.world),
        domain=tuple(os.path.basename(str(p.file)) for p in programs) or ("the world's own",),
        vehicles=str(vehicles) if vehicles else "the world's own",
        mission=run.command.source if run else None,
        plan=None if last_plan is None else last_plan.status.value,
        out=str(run.out) if run else None,
        execution=(None if execution is None else execution.status.value
                   + (f" at t = {time:.2f} s" if time is not None else "")))


def topic(session: Session, shown: Topic) -> tuple[str, object]:
    """The text and value of ``show TOPIC`` for rmpl, tpn, model and regions.

    Raises
    ------
    engine.session.SessionStateError
        No mission (with a model, for the model and its regions) yet.
    """
    if shown is Topic.RMPL:
        return session.generated_rmpl(), None
    if shown is Topic.TPN:
        tpn = session.mission_tpn()
        return render.tpn(tpn), tpn
    model = session.mission_model()
    if shown is Topic.MODEL:
        return render.executive_model(model), model
    regions = session.mission_regions()
    return render.region_cover(regions), regions


def map_scene(session: Session, trail: list, *, regions: bool = True) -> mapview.MapScene:
    """What the map shows now: the last model (its safe regions when ``regions``), the planned
    trajectory and the executive's routes, the path executed (``trail``) and the vehicle.

    Raises
    ------
    engine.session.SessionStateError
        No mission with a model yet.
    """
    model = session.mission_model()
    run = session.last_run
    optimised = run.trajectory.trajectory if run.trajectory is not None else None
    planned = (() if optimised is None else (optimised.positions,)) + (
        session.execution_record().planned if session.execution_state() is not None else ())
    return mapview.scene_of(
        model, planned=planned, executed=np.array(trail) if trail else None,
        vehicle=trail[-1] if trail else None, regions=regions)


def scene_outline(session: Session) -> SceneOutline:
    """The session's world as buildings -> rooms -> objects (loads the scene if needed)."""
    index = session.scene()
    scene = index.scene

    def item(node: int) -> OutlineObject:
        f = index.found(node)
        return OutlineObject(node, symbol(node), f.name, f.cls, f.position[:2])

    by_building: dict[str, list[OutlineRoom]] = {}
    placed: set[int] = set()
    for room, classification in sorted(index.classification.items()):
        objects = tuple(item(o) for o in scene.contents(room) if o in index.room_of)
        placed.update(o.id for o in objects)
        parent = scene.parent(room)
        building = (scene.nodes[parent].name if parent is not None
                    else os.path.basename(str(session.world)))
        by_building.setdefault(building, []).append(OutlineRoom(
            room, symbol(room), scene.nodes[room].name, classification.type, objects))
    elsewhere = tuple(item(int(o)) for o in index.object_ids if int(o) not in placed)
    return SceneOutline(str(session.world),
                        tuple(OutlineBuilding(b, tuple(r)) for b, r in by_building.items()),
                        elsewhere)


@dataclass(frozen=True)
class Vocabulary:
    """The words completion offers: commands, and what the domain and the scene know."""

    commands: tuple[str, ...]
    classes: tuple[str, ...] = ()
    actions: tuple[str, ...] = ()
    room_types: tuple[str, ...] = ()
    rooms: tuple[str, ...] = ()
    objects: tuple[str, ...] = ()
    ids: tuple[str, ...] = ()


def vocabulary(session: Session, commands: tuple[str, ...]) -> Vocabulary:
    """The ``commands``, the domain's classes and actions, and the names of the session's scene
    when it is loaded (completion never waits for a scene to load)."""
    try:
        domain = session.domain()
        classes = tuple(sorted(domain.classes))
        actions = tuple(sorted(name for name, program in domain.programs.items()
                               if not program.is_primitive and name != "main"))
    except GroundplanError:
        classes, actions = (), ()
    index = session.scenes.get(str(session.world))
    if index is None:
        return Vocabulary(commands, classes, actions)
    return Vocabulary(
        commands, classes, actions,
        room_types=tuple(sorted(index.rooms_by_type)),
        rooms=tuple(sorted(index.room_by_name)),
        objects=tuple(sorted(index.by_name)),
        ids=tuple(symbol(int(i)) for i in index.object_ids)
        + tuple(symbol(r) for r in sorted(index.classification)))

"""Algorithm 2 of the thesis: ground a verified mission in the scene graph.

Owns the targets of a mission, their places and tour, and the planner's problem: the initial
state and ``main`` as AST (written out only through grammar.emit), with the comments that head the
generated files. It does not plan, builds no executive model and writes no files.
"""

from __future__ import annotations

import enum
import math
import re
from dataclasses import dataclass

import numpy as np
import scipy.sparse
from scipy.sparse.csgraph import dijkstra

from grammar import ast
from grammar.errors import GroundplanError
from grammar.symbols import is_name

from engine.domain import Domain
from engine.dsg import Layer, SceneGraph, symbol
from engine.query import CLASS_SYNONYMS, SceneIndex, plural, singular
from engine.vehicles import Vehicle
from engine.verify import NoTargetsError, VerifiedMission, mission_error

__all__ = [
    "GroundingError",
    "TourOrder",
    "Target",
    "PlannerProblem",
    "ground_mission",
    "generated_comments",
]


class GroundingError(GroundplanError, ValueError):
    """The scene graph or the vehicles cannot ground a verified mission (no start, no path)."""


class TourOrder(enum.Enum):
    """The order of the calls in ``main``."""

    SHORTEST = "shortest"
    AS_FOUND = "as-found"


@dataclass(frozen=True, slots=True)
class Target:
    """One object the mission acts on, grounded in the scene graph."""

    id: int
    name: str
    scene_name: str
    place: int
    room: int | None
    position: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class PlannerProblem:
    """Algorithm 2's output: the activity planner's situated knowledge and sketch, as AST.

    ``legs`` are the places-graph distances (metres) of each call's move, in ``main``'s order;
    ``move_lower_bounds`` the least seconds each call takes: its move at the vehicle's top
    speed and the rest of the action at its lower bounds.
    """

    initial_state: ast.InitialState
    main: ast.ControlProgram
    agent: str
    start_place: int
    targets: tuple[Target, ...]
    order: TourOrder
    legs: tuple[float, ...]
    move_lower_bounds: tuple[float, ...]
    skipped: tuple[str, ...]
    start: tuple[float, float]
    start_source: str
    warnings: tuple[str, ...] = ()

    @property
    def tour_length(self) -> float:
        return float(sum(self.legs))

    @property
    def program(self) -> ast.Program:
        return ast.Program((self.initial_state, self.main), "<generated>")


# How far (m) a vehicle's start may be from the nearest place before it looks like a mistake.
_START_TOLERANCE = 2.0


def _rmpl_name(text: str, taken: set[str]) -> str:
    base = re.sub(r"[^a-z0-9-]+", "-", text.lower()).strip("-") or "object"
    if not base[0].isalpha():
        base = "o-" + base
    name, n = base, 1
    while name in taken or not is_name(name):
        n += 1
        name = f"{base}-{n}"
    taken.add(name)
    return name


def _places_graph(scene: SceneGraph) -> tuple[list[int], scipy.sparse.csr_matrix]:
    places = [node.id for node in scene.layer(Layer.PLACES)]
    index = {p: i for i, p in enumerate(places)}
    xy = np.array([scene.nodes[p].position[:2] for p in places], dtype=float).reshape(-1, 2)
    rows, cols = [], []
    for a, b in scene.adjacency.edges:
        if a in index and b in index:
            rows.append(index[a])
            cols.append(index[b])
    rows_a, cols_a = np.array(rows, dtype=int), np.array(cols, dtype=int)
    weights = np.linalg.norm(xy[rows_a] - xy[cols_a], axis=1) + 1e-9
    graph = scipy.sparse.csr_matrix((weights, (rows_a, cols_a)), shape=(len(places),) * 2)
    return places, graph


def _nearest_place(scene: SceneGraph, places: list[int], xy: np.ndarray) -> int:
    positions = np.array([scene.nodes[p].position[:2] for p in places], dtype=float)
    return places[int(np.argmin(np.linalg.norm(positions - xy, axis=1)))]


def _tour(distances: np.ndarray) -> list[int]:
    """An open tour from stop 0 through every other stop: nearest neighbour, then 2-opt."""
    count = len(distances)
    order, left = [0], set(range(1, count))
    while left:
        here = order[-1]
        nearest = min(left, key=lambda j: (distances[here, j], j))
        order.append(nearest)
        left.remove(nearest)
    improved = True
    while improved:
        improved = False
        for i in range(1, count - 1):
            for j in range(i + 1, count):
                a, b = order[i - 1], order[i]
                c = order[j]
                d = order[j + 1] if j + 1 < count else None
                before = distances[a, b] + (distances[c, d] if d is not None else 0.0)
                after = distances[a, c] + (distances[b, d] if d is not None else 0.0)
                if after < before - 1e-9:
                    order[i:j + 1] = reversed(order[i:j + 1])
                    improved = True
    return order


def _slot_initarg(domain: Domain, cls: str, accessor: str) -> str | None:
    slot = domain.classes[cls].slot_for_accessor(accessor)
    return slot.initarg if slot is not None else None


def _scene_classes(index: SceneIndex, domain_class: str) -> tuple[str, ...]:
    """The scene's class names that stand for a domain class: itself, a synonym, a plural."""
    return tuple(sorted(cls for cls in index.by_class
                        if domain_class in (cls, CLASS_SYNONYMS.get(cls), *singular(cls))))


def _no_targets(verified: VerifiedMission, index: SceneIndex, room_type: str | None) -> str:
    cls = verified.target_class
    rooms = index.rooms_by_type.get(room_type, ()) if room_type else ()
    found = [node for name in _scene_classes(index, cls) for node in index.by_class[name]]
    where: dict[str, int] = {}
    for node in found:
        room = index.room_of.get(node)
        label = index.classification[room].type if room in index.classification else "no room"
        where[label] = where.get(label, 0) + 1
    parts = []
    if room_type:
        parts.append(f"{plural(room_type, len(rooms))}: " + (", ".join(symbol(r) for r in rooms)
                                                             or "none in this scene"))
    if where:
        parts.append(f"{plural(cls)} are in: "
                     + ", ".join(f"{k} ({n})" for k, n in sorted(where.items())))
    else:
        classes = sorted(index.by_class)
        parts.append(f"the scene has no {cls} at all; its classes: "
                     + (", ".join(classes[:12]) + (", ..." if len(classes) > 12 else "")
                        if classes else "none"))
    return "; ".join(parts)


def ground_mission(verified: VerifiedMission, index: SceneIndex, domain: Domain, vehicle: Vehicle,
                   *, order: TourOrder = TourOrder.SHORTEST) -> PlannerProblem:
    """Algorithm 2: find the targets, map them to places, and write the initial state and main.

    ``main`` is the action once per target, in a ``(sequence (:slack t) ...)`` under the
    mission's bounds; each call is wrapped in a with-temporal-constraint whose lower bound is
    its move's distance over the places graph divided by the vehicle's top speed (plus what the
    rest of the action needs at least), so that a deadline no robot can meet fails in the
    planner, in seconds.

    Raises
    ------
    NoTargetsError
        No object of the class in rooms of the type: says which rooms of that type exist and
        where objects of that class are instead.
    GroundingError
        No start for the vehicle, no places, or a target the places graph cannot reach.
    """
    command, scene = verified.command, index.scene
    room_type = None
    rooms: tuple[int, ...] | None = None
    if command.room is not None:
        for form in (command.room.text, *singular(command.room.text)):
            if form in index.rooms_by_type:
                room_type = form
                break
        if room_type is None:
            known = sorted(index.rooms_by_type)
            raise mission_error(
                NoTargetsError, command, command.room,
                f"the scene has no room of type {command.room.text}",
                "room types here: " + (", ".join(known) or "none"))
        rooms = index.rooms_by_type[room_type]
    found = tuple(sorted({node for cls in _scene_classes(index, verified.target_class)
                          for node in index.objects(cls, rooms)}))
    if not found:
        where = f" in any {room_type}" if room_type else ""
        raise mission_error(
            NoTargetsError, command, command.target,
            f"no {verified.target_class}{where} in this scene",
            _no_targets(verified, index, room_type))
    if scene.agents:
        agent_node = min(scene.agents)
        x, y, _ = scene.agents[agent_node]
        start, start_source = (x, y), f"the scene graph's agent {symbol(agent_node)}"
    elif vehicle.start is not None:
        start, start_source = vehicle.start, "the vehicles file"
    else:
        raise GroundingError(f"vehicle {vehicle.name} has no start: the scene graph has no agent "
                             f"layer, so give it start: [x, y] in the vehicles file")
    places, graph = _places_graph(scene)
    if not places:
        raise GroundingError("the scene graph has no places: targets cannot be mapped to "
                             "locations the planner can use")
    start_place = _nearest_place(scene, places, np.asarray(start, dtype=float))
    warnings = []
    gap = float(np.linalg.norm(np.asarray(scene.nodes[start_place].position[:2])
                               - np.asarray(start)))
    if gap > _START_TOLERANCE:
        warnings.append(f"{vehicle.name}'s start {start}, from {start_source}, is {gap:.1f} m "
                        f"from the nearest place {symbol(start_place)}: is it for this scene?")

    taken = {vehicle.name}
    targets, skipped = [], []
    for node in found:
        place = scene.place_of(node)
        if place is None:
            skipped.append(f"{scene.nodes[node].name} ({symbol(node)}) hangs from no place")
            continue
        targets.append(Target(node, _rmpl_name(scene.nodes[node].name, taken),
                              scene.nodes[node].name, place, index.room_of.get(node),
                              scene.nodes[node].position))
    if not targets:
        raise mission_error(
            NoTargetsError, command, command.target,
            f"no {verified.target_class} found is attached to a place",
            "; ".join(skipped))

    position = {p: i for i, p in enumerate(places)}
    stops = [start_place, *(t.place for t in targets)]
    from_stops = dijkstra(graph, directed=False, indices=[position[s] for s in stops])
    distances = from_stops[:, [position[s] for s in stops]]
    unreachable = [targets[i - 1] for i in range(1, len(stops)) if not np.isfinite(distances[0, i])]
    if unreachable:
        names = ", ".join(f"{t.name} at {symbol(t.place)}" for t in unreachable)
        raise GroundingError(f"{names} cannot be reached from the start {symbol(start_place)} "
                             f"over the places graph")
    sequence = _tour(distances) if order is TourOrder.SHORTEST else list(range(len(stops)))
    ordered = [targets[i - 1] for i in sequence[1:]]
    legs = tuple(float(distances[a, b]) for a, b in zip(sequence, sequence[1:]))
    speed = vehicle.top_speed
    lower_bounds = tuple(math.ceil(_shortest_call(domain, verified.program, leg / speed) * 100)
                         / 100 for leg in legs)

    initial_state = _initial_state(verified, domain, vehicle, start_place, ordered)
    main = _main(verified, vehicle.name, ordered, lower_bounds)
    return PlannerProblem(initial_state, main, vehicle.name, start_place, tuple(ordered), order,
                          legs, lower_bounds, tuple(skipped), (float(start[0]), float(start[1])),
                          start_source, tuple(warnings))


def _moves(program: ast.ControlProgram) -> bool:
    """Whether a primitive changes a location: its effect sets ``(location ...)``."""
    if not isinstance(program.body, ast.Primitive) or program.body.effect is None:
        return False
    return any(isinstance(side, ast.Application) and side.function == "location"
               for equality in ast.equalities(program.body.effect)
               for side in (equality.left, equality.right))


def _shortest_call(domain: Domain, program: ast.ControlProgram, travel: float) -> float:
    """The least time a call of ``program`` can take when each move in it takes ``travel``.

    Sequences add, parallel branches and with-temporal-constraint take the longest, a choice
    the shortest alternative; a primitive takes its lower bound, a move at least ``travel``.
    """
    def body_time(body: ast.Body) -> float:
        if isinstance(body, ast.Call):
            callee = domain.programs.get(body.program)
            return program_time(callee) if callee is not None else 0.0
        if isinstance(body, ast.Sequence):
            return sum(body_time(step) for step in body.steps)
        if isinstance(body, ast.Parallel):
            return max((body_time(branch) for branch in body.branches), default=0.0)
        if isinstance(body, ast.Choose):
            return min(body_time(a.body) for a in body.alternatives)
        if isinstance(body, ast.WithTemporalConstraint):
            return max(body.lower or 0.0, body_time(body.body))
        if isinstance(body, ast.Delay):
            return body.duration.lower or 0.0
        return 0.0

    def program_time(callee: ast.ControlProgram) -> float:
        if isinstance(callee.body, ast.Primitive):
            own = (callee.body.duration.lower or 0.0) if callee.body.duration else 0.0
            return max(own, travel) if _moves(callee) else own
        return body_time(callee.body)

    return float(program_time(program))


def _initial_state(verified: VerifiedMission, domain: Domain, vehicle: Vehicle, start_place: int,
                   targets: list[Target]) -> ast.InitialState:
    location = _slot_initarg(domain, verified.target_class, "location")
    agent_location = _slot_initarg(domain, verified.agent_class, "location")
    if location is None or agent_location is None:
        lacking = verified.target_class if location is None else verified.agent_class
        raise GroundingError(f"class {lacking} has no slot with accessor location and an "
                             f"initarg: the scene's place ids have nowhere to go")
    objects = [ast.ObjectDefinition(t.name, verified.target_class,
                                    (ast.InitArg(location, ast.Integer(t.place)),))
               for t in targets]
    agent_args = [ast.InitArg(agent_location, ast.Integer(start_place))]
    identity = _slot_initarg(domain, verified.agent_class, "id")
    if identity is not None:
        agent_args.insert(0, ast.InitArg(identity, ast.Integer(1)))
    objects.append(ast.ObjectDefinition(vehicle.name, verified.agent_class, tuple(agent_args)))
    return ast.InitialState("start-state", (), tuple(objects))


def _main(verified: VerifiedMission, agent: str, targets: list[Target],
          lower_bounds: tuple[float, ...]) -> ast.ControlProgram:
    steps: list[ast.Body] = []
    for target, lower in zip(targets, lower_bounds):
        arguments = [ast.Variable(agent), ast.Variable(agent)]
        arguments[verified.target_parameter] = ast.Variable(target.name)
        call = ast.Call(verified.program.name, tuple(arguments))
        steps.append(ast.WithTemporalConstraint(call, lower=lower) if lower > 0 else call)
    command = verified.command
    bounds = ast.WithTemporalConstraint(ast.Sequence(tuple(steps), slack=True),
                                        lower=_whole(command.lower), upper=_whole(command.upper))
    return ast.ControlProgram("main", (agent, *(t.name for t in targets)), bounds)


def _whole(value: float) -> int | float:
    return int(value) if float(value).is_integer() else value


def generated_comments(problem: PlannerProblem, vehicle: Vehicle) -> tuple[str, str]:
    """The comments that head the generated ``initial-state.rmpl`` and ``main.rmpl``.

    They say where each target is, which order ``main`` takes them in and how long the tour is,
    and where each call's lower bound comes from.
    """
    how = ("the shortest tour found (nearest neighbour, then 2-opt) over the places graph"
           if problem.order is TourOrder.SHORTEST else "the order the scene graph lists them in")
    state = [f"Generated by groundplan: {len(problem.targets)} targets and the agent "
             f"{problem.agent}, who starts at {symbol(problem.start_place)} (the place nearest "
             f"its start in {problem.start_source})."]
    for target in problem.targets:
        x, y, _ = target.position
        room = symbol(target.room) if target.room is not None else "no room"
        state.append(f"  {target.name}: {target.scene_name} {symbol(target.id)} in {room}, "
                     f"at place {symbol(target.place)} ({x:.2f}, {y:.2f})")
    state += [f"  skipped: {reason}" for reason in problem.skipped]
    main = [f"Generated by groundplan: main takes the targets in {how}, "
            f"{problem.tour_length:.1f} m in all.",
            f"A call's lower bound is its move's distance at {vehicle.name}'s top speed, "
            f"{vehicle.top_speed:.2f} m/s, plus the least time the rest of the call takes:"]
    for target, leg, lower in zip(problem.targets, problem.legs, problem.move_lower_bounds):
        main.append(f"  {target.name}: {leg:.1f} m, at least {lower:g} s")
    return tuple("".join(f";;; {line}\n" for line in lines) for lines in (state, main))

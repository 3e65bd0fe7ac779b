"""Algorithms 1-3 of the thesis: verify a mission, ground it as RMPL, build the executive model.

Owns the typed verification failures, which class a program's parameter takes, the targets of a
mission in the scene graph, their tour, the initial state and ``main`` as AST (written out only
through grammar.emit), and the assembly of the executive model from engine.geometry's pieces.
It does not plan (engine.planner) and writes no files.
"""

from __future__ import annotations

import difflib
import enum
import functools
import math
import re
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import scipy.sparse
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import Polygon

from grammar import ast
from grammar.command import CommandError, MissionCommand, Words
from grammar.errors import GroundplanError
from grammar.symbols import is_name

from engine.domain import ClassInfo, Domain
from engine.dsg import Layer, SceneGraph, symbol
from engine.executive_model import ExecutiveModel, InterestRegion
from engine.geometry import (fill_narrow_holes, interest_region, obstacle_polygons,
                             obstacles_from_boxes, project_triangles, relevant_faces,
                             standing_room)
from engine.query import CLASS_SYNONYMS, SceneIndex, plural, singular
from engine.vehicles import Vehicle

__all__ = [
    "MissionError",
    "UnknownActionError",
    "UnknownAgentTypeError",
    "UnknownObjectTypeError",
    "AgentCannotActError",
    "ActionNotApplicableError",
    "NoTargetsError",
    "GroundingError",
    "TypingRule",
    "ParameterType",
    "VerifiedMission",
    "parameter_types",
    "verify",
    "TourOrder",
    "Target",
    "PlannerProblem",
    "planner_domain",
    "executive_domain",
    "problem_comments",
]


# ---------------------------------------------------------------- failures


class MissionError(CommandError):
    """A mission that cannot be carried out, pointing at the element of the command at fault."""


class UnknownActionError(MissionError):
    """The action is not a control program of the domain."""


class UnknownAgentTypeError(MissionError):
    """The agent type is not a class of the domain."""


class UnknownObjectTypeError(MissionError):
    """The target type is not a class of the domain."""


class AgentCannotActError(MissionError):
    """The action has no parameter an agent of this type can stand for."""


class ActionNotApplicableError(MissionError):
    """The action has no parameter an object of the target type can stand for."""


class NoTargetsError(MissionError):
    """The scene graph has no object of the target type in rooms of the room type."""


class GroundingError(GroundplanError, ValueError):
    """The scene graph or the vehicles cannot ground a verified mission (no start, no path)."""


def _fail(kind: type[MissionError], command: MissionCommand, words: Words, message: str,
          hint: str = "") -> MissionError:
    return kind(message, command.source, words.column, words.end_column - words.column,
                hint=hint)


# ---------------------------------------------------------------- algorithm 1


class TypingRule(enum.Enum):
    """How the class a parameter takes was decided; the value is said when reporting."""

    NAMED = "its name is the class (the RMPL convention)"
    PASSED = "it is passed on to a parameter named after a class"
    VALUE = "it is compared with an attribute that holds a value, not an object"
    ACCESSORS = "only these classes define every accessor applied to it"
    UNCONSTRAINED = "nothing in the program constrains it"


@dataclass(frozen=True, slots=True)
class ParameterType:
    """The classes a program's parameter may stand for, and the rule that decided it."""

    parameter: str
    classes: tuple[str, ...]
    rule: TypingRule
    detail: str

    def accepts(self, cls: ClassInfo, domain: Domain) -> bool:
        return any(cls.is_a(name, domain.classes) for name in self.classes)

    @property
    def reason(self) -> str:
        return f"{self.parameter}: {self.rule.value}" + (f" ({self.detail})" if self.detail else "")


def _expressions(node) -> Iterator[ast.Expression]:
    """Every expression inside a condition, a body form or an expression, outermost first."""
    if isinstance(node, (ast.Conjunction, ast.Disjunction)):
        for item in node.items:
            yield from _expressions(item)
    elif isinstance(node, ast.Negation):
        yield from _expressions(node.item)
    elif isinstance(node, ast.Timed):
        yield from _expressions(node.condition)
    elif isinstance(node, ast.Equality):
        yield from _expressions(node.left)
        yield from _expressions(node.right)
    elif isinstance(node, ast.Application):
        yield node
        for argument in node.arguments:
            yield from _expressions(argument)
    elif isinstance(node, ast.Call):
        for argument in node.arguments:
            yield from _expressions(argument)


def _bodies(body: ast.Body) -> Iterator[ast.Body]:
    yield body
    children: tuple = ()
    if isinstance(body, ast.Sequence):
        children = body.steps
    elif isinstance(body, ast.Parallel):
        children = body.branches
    elif isinstance(body, ast.Choose):
        children = tuple(a.body for a in body.alternatives)
    elif isinstance(body, ast.WithTemporalConstraint):
        children = (body.body,)
    for child in children:
        yield from _bodies(child)


def _equalities(node) -> Iterator[ast.Equality]:
    if isinstance(node, ast.Equality):
        yield node
    elif isinstance(node, (ast.Conjunction, ast.Disjunction)):
        for item in node.items:
            yield from _equalities(item)
    elif isinstance(node, (ast.Negation, ast.Timed)):
        yield from _equalities(node.item if isinstance(node, ast.Negation) else node.condition)


def _holds_value(domain: Domain, accessor: str) -> str | None:
    """The type of the attribute ``accessor`` reads when it is a value type (not a class)."""
    for cls in domain.classes.values():
        slot = cls.slot_for_accessor(accessor)
        if slot is not None and slot.type is not None and not (
                isinstance(slot.type, ast.SymbolType) and slot.type.name in domain.classes):
            return slot.type_text
    return None


def _uses(domain: Domain, program: ast.ControlProgram, parameter: str,
          seen: frozenset[tuple[str, str]]) -> tuple[set[str], set[tuple[str, str]], str]:
    """Accessors applied to ``parameter`` (through calls too), the class-named parameters it
    reaches as (program, parameter), and the attribute it is compared with if that holds a
    value (so the parameter is a value, not an object)."""
    accessors: set[str] = set()
    named: set[tuple[str, str]] = set()
    value = ""
    is_it = ast.Variable(parameter)
    if isinstance(program.body, ast.Primitive):
        parts = [p for p in (program.body.requires, program.body.effect) if p is not None]
        for part in parts:
            for expression in _expressions(part):
                if isinstance(expression, ast.Application) and is_it in expression.arguments:
                    accessors.add(expression.function)
            for equality in _equalities(part):
                sides = (equality.left, equality.right)
                for this, other in (sides, sides[::-1]):
                    if this == is_it and isinstance(other, ast.Application):
                        kind = _holds_value(domain, other.function)
                        if kind is not None:
                            value = f"({other.function} ...) holds {kind}"
        return accessors, named, value
    for body in _bodies(program.body):
        if not isinstance(body, ast.Call):
            continue
        for expression in _expressions(body):
            if isinstance(expression, ast.Application) and is_it in expression.arguments:
                accessors.add(expression.function)
        callee = domain.programs.get(body.program)
        if callee is None:
            continue
        for argument, callee_parameter in zip(body.arguments, callee.parameters):
            key = (callee.name, callee_parameter)
            if argument != is_it or key in seen:
                continue
            if callee_parameter in domain.classes:
                named.add(key)
            more_accessors, more_named, more_value = _uses(domain, callee, callee_parameter,
                                                           seen | {key})
            accessors |= more_accessors
            named |= more_named
            value = value or (more_value and f"{more_value}, in {callee.name}")
    return accessors, named, value


def parameter_types(domain: Domain, program: ast.ControlProgram) -> tuple[ParameterType, ...]:
    """The classes each parameter of ``program`` may stand for.

    A parameter named after a class takes that class (``water (robot plant)``); otherwise the
    class-named parameters it is passed on to decide; otherwise the classes that define every
    accessor the program (and the programs it calls) applies to it; otherwise any class.
    Subclasses of a class it takes are accepted too.
    """
    types = []
    every = tuple(sorted(domain.classes))
    for parameter in program.parameters:
        if parameter in domain.classes:
            types.append(ParameterType(parameter, (parameter,), TypingRule.NAMED, ""))
            continue
        accessors, named, value = _uses(domain, program, parameter, frozenset())
        if value and not named and not accessors:
            types.append(ParameterType(parameter, (), TypingRule.VALUE, value))
        elif named:
            classes = tuple(sorted({p for _, p in named}))
            detail = ", ".join(f"{p} of {prog}" for prog, p in sorted(named))
            types.append(ParameterType(parameter, classes, TypingRule.PASSED, detail))
        elif accessors:
            classes = tuple(name for name in every if all(
                domain.classes[name].slot_for_accessor(a) is not None for a in accessors))
            types.append(ParameterType(parameter, classes, TypingRule.ACCESSORS,
                                       ", ".join(sorted(accessors))))
        else:
            types.append(ParameterType(parameter, every, TypingRule.UNCONSTRAINED, ""))
    return tuple(types)


@dataclass(frozen=True, slots=True)
class VerifiedMission:
    """A mission the domain can carry out: which program, and which parameter is which."""

    command: MissionCommand
    program: ast.ControlProgram
    agent_class: str
    target_class: str
    agent_parameter: int
    target_parameter: int
    typing: tuple[ParameterType, ...]


def _resolve_class(domain: Domain, words: Words) -> str | None:
    for form in (words.text, *singular(words.text)):
        name = form.replace(" ", "-")
        if name in domain.classes:
            return name
    return None


def _participle(action: str) -> str:
    verb = action.split("-")[-1]
    if verb.endswith("y") and verb[-2:-1] not in "aeiou":
        return verb[:-1] + "ied"
    return verb + ("d" if verb.endswith("e") else "ed")


def _article(word: str) -> str:
    return ("an " if word[:1] in "aeiou" else "a ") + word


def verify(command: MissionCommand, domain: Domain) -> VerifiedMission:
    """Algorithm 1: check a mission against the domain, on the parsed Domain, not on text.

    Raises
    ------
    UnknownActionError, UnknownAgentTypeError, UnknownObjectTypeError
        A name the domain does not define, with a did-you-mean.
    AgentCannotActError
        The action has no parameter for an agent of this type.
    ActionNotApplicableError
        The action has no parameter for objects of the target type ("a trashcan cannot be
        watered: move-and-water takes a plant").
    """
    def close(word: str, names) -> str:
        match = difflib.get_close_matches(word, sorted(names), n=1)
        return f"did you mean {match[0]}?" if match else (
            "known: " + ", ".join(sorted(names)[:10]))

    action = command.action.text
    program = domain.programs.get(action)
    if program is None:
        raise _fail(UnknownActionError, command, command.action,
                    f"the action {action} is not defined in the domain",
                    close(action, domain.programs))
    agent_class = _resolve_class(domain, command.agent)
    if agent_class is None:
        raise _fail(UnknownAgentTypeError, command, command.agent,
                    f"the agent type {command.agent.text} does not exist in the domain",
                    close(command.agent.text, domain.classes))
    target_class = _resolve_class(domain, command.target)
    if target_class is None:
        raise _fail(UnknownObjectTypeError, command, command.target,
                    f"the object type {command.target.text} does not exist in the domain",
                    close(command.target.text, domain.classes))
    typing = parameter_types(domain, program)
    signature = f"{action} ({' '.join(program.parameters)})"
    if len(program.parameters) != 2:
        raise _fail(AgentCannotActError, command, command.action,
                    f"{signature} takes {len(program.parameters)} parameters; a mission binds "
                    f"two, the agent and the target",
                    "choose a program of an agent and one object, such as move-and-water")
    agent_info, target_info = domain.classes[agent_class], domain.classes[target_class]
    agent_slots = [i for i, t in enumerate(typing) if t.accepts(agent_info, domain)]
    target_slots = [i for i, t in enumerate(typing) if t.accepts(target_info, domain)]
    for agent_parameter in agent_slots:
        for target_parameter in target_slots:
            if agent_parameter != target_parameter:
                return VerifiedMission(command, program, agent_class, target_class,
                                       agent_parameter, target_parameter, typing)

    def takes(t: ParameterType) -> str:
        return " or ".join(_article(c) for c in t.classes) or "a value, not an object"

    if not agent_slots:
        raise _fail(AgentCannotActError, command, command.agent,
                    f"{_article(agent_class)} cannot carry out {action}: {signature} takes "
                    f"{' and '.join(takes(t) for t in typing)}",
                    "decided because " + "; ".join(t.reason for t in typing))
    # Both fit only one and the same parameter: by convention the first is the agent's.
    shared = agent_slots[0] if agent_slots == target_slots else None
    if shared == 1:
        raise _fail(AgentCannotActError, command, command.agent,
                    f"{_article(agent_class)} cannot carry out {action}: its agent parameter "
                    f"{typing[0].parameter} takes {takes(typing[0])}",
                    f"decided because {typing[0].reason}")
    target_typing = typing[1 - agent_slots[0]]
    raise _fail(ActionNotApplicableError, command, command.target,
                f"{_article(target_class)} cannot be {_participle(action)}: {action} takes "
                f"{takes(target_typing)}", f"decided because {target_typing.reason}")


# ---------------------------------------------------------------- algorithm 2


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


def planner_domain(verified: VerifiedMission, index: SceneIndex, domain: Domain, vehicle: Vehicle,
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
            raise _fail(NoTargetsError, command, command.room,
                        f"the scene has no room of type {command.room.text}",
                        "room types here: " + (", ".join(known) or "none"))
        rooms = index.rooms_by_type[room_type]
    found = tuple(sorted({node for cls in _scene_classes(index, verified.target_class)
                          for node in index.objects(cls, rooms)}))
    if not found:
        where = f" in any {room_type}" if room_type else ""
        raise _fail(NoTargetsError, command, command.target,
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
        raise _fail(NoTargetsError, command, command.target,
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
               for equality in _equalities(program.body.effect)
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


# ---------------------------------------------------------------- algorithm 3


@functools.lru_cache(maxsize=4)
def _obstacles(scene: SceneGraph, height: float, radius: float
               ) -> tuple[tuple[Polygon, ...], str, int, int, str]:
    """A scene's obstacles for an agent of this size: kept, since every mission needs the same.

    Returns the polygons, their source, the mesh's face count, the faces kept, and a warning.
    """
    mesh = scene.mesh
    if mesh is not None and len(mesh.faces):
        kept = relevant_faces(mesh.vertices, mesh.faces, height)
        obstacles = fill_narrow_holes(obstacle_polygons(
            project_triangles(mesh.vertices, mesh.faces[kept])), radius)
        return obstacles, "mesh", len(mesh.faces), len(kept), ""
    boxed = [n for n in scene.layer(Layer.OBJECTS) if n.box is not None]
    low = np.array([n.box.min for n in boxed], dtype=float).reshape(-1, 3)
    high = np.array([n.box.max for n in boxed], dtype=float).reshape(-1, 3)
    return (obstacles_from_boxes(low, high, height), "bounding boxes", 0, 0,
            f"the scene graph has no mesh: obstacles are the bounding boxes of its {len(boxed)} "
            f"objects, so walls are missing")


def executive_domain(verified: VerifiedMission, index: SceneIndex, vehicles: tuple[Vehicle, ...],
                     problem: PlannerProblem, *, delta: float = 0.5) -> ExecutiveModel:
    """Algorithm 3 and the interest regions: the executive's model of the mission.

    Obstacles are the mesh faces with a vertex between 5 cm and the agent's height, projected to
    the floor and merged; a scene graph without a mesh falls back to the objects' bounding boxes
    and says so in the warnings. Each target's interest region is its bounding box grown by
    ``delta``; a region left with no room for the agent to stand in is warned about.
    """
    scene, targets = index.scene, problem.targets
    agent = vehicles[0]
    obstacles, source, faces, filtered, note = _obstacles(scene, agent.height, agent.bounding_box)
    warnings: list[str] = [note] if note else []

    regions = []
    for target in targets:
        node = scene.nodes[target.id]
        if node.box is not None:
            low, high = np.array(node.box.min), np.array(node.box.max)
        else:
            low = high = np.array(node.position)
            warnings.append(f"{target.name} has no bounding box: its region is drawn around "
                            f"its position")
        polygon = interest_region(low, high, delta)
        blocked = tuple(o.buffer(agent.bounding_box) for o in obstacles
                        if o.distance(polygon) <= agent.bounding_box)
        area = standing_room(polygon, blocked)
        if area < 1e-3:
            warnings.append(f"the interest region of {target.name} ({symbol(target.id)}) leaves "
                            f"no free space for a {agent.bounding_box} m robot to stand in; "
                            f"try a larger delta than {delta} m")
        regions.append(InterestRegion(target.name, target.id, polygon, area))

    start = problem.start
    points = [np.array(start)] + [np.array(o.bounds).reshape(2, 2) for o in obstacles] + [
        np.array(r.polygon.bounds).reshape(2, 2) for r in regions]
    stacked = np.vstack([np.atleast_2d(p) for p in points])
    margin = 1.0
    bounds = (float(stacked[:, 0].min() - margin), float(stacked[:, 1].min() - margin),
              float(stacked[:, 0].max() + margin), float(stacked[:, 1].max() + margin))
    return ExecutiveModel(vehicles, obstacles, source, tuple(regions),
                          (float(start[0]), float(start[1])), bounds, faces, filtered, delta,
                          tuple(warnings))


def problem_comments(problem: PlannerProblem, vehicle: Vehicle) -> tuple[str, str]:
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

"""Algorithm 2 of the thesis: ground a verified mission in the scene graph.

Owns the targets of a mission, their places and tour, and the planner's problem: the initial
state and ``main`` as AST (written out only through grammar.emit), with the comments that head the
generated files. It does not plan, builds no executive model and writes no files.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
import shapely
import shapely.ops

from grammar import ast
from grammar.errors import GroundplanError
from grammar.symbols import is_name
from grammar.words import plural

from engine.planning.domain import Domain
from engine.scene.dsg import Layer, SceneGraph
from engine.scene.ids import symbol
from engine.grounding.space import ConfigurationSpace, configuration_space, region_of
from engine.scene.query import SceneIndex
from engine.planning.tpn import TPN, Episode, EpisodeBounds, Fluent
from engine.motion.vehicles import Vehicle
from engine.grounding.verify import NoTargetsError, VerifiedMission, mission_error
from engine.grounding.kinds import TourOrder

__all__ = [
    "MAX_TARGETS",
    "GroundingError",
    "Target",
    "PlannerProblem",
    "Unreachable",
    "ground_mission",
    "vehicle_start",
    "MoveLeg",
    "MoveBounds",
    "move_bounds",
    "generated_comments",
]


MAX_TARGETS = 1000
"""The most targets one mission grounds: each needs its interest region, a standing place and a
leg of the tour (10,006 targets ran for minutes saying nothing); more are refused up front."""


class GroundingError(GroundplanError, ValueError):
    """The scene graph or the vehicles cannot ground a verified mission (no start, no path)."""


@dataclass(frozen=True, slots=True)
class Target:
    """One object the mission acts on, grounded in the scene graph."""

    id: int
    name: str
    scene_name: str
    place: int
    room: int | None
    position: tuple[float, float, float]
    stand: tuple[float, float] = (math.nan, math.nan)


@dataclass(frozen=True, slots=True)
class Unreachable:
    """A target the vehicle cannot stand beside from its start, and why (in words)."""

    name: str
    object_id: int
    room: int | None
    cause: str


@dataclass(frozen=True, slots=True)
class PlannerProblem:
    """Algorithm 2's output: the activity planner's situated knowledge and sketch, as AST.

    ``legs`` are the shortest free-path lengths (metres, through the vehicle's configuration
    space, true lower bounds) of each call's move, in ``main``'s order, and ``paths`` their
    polylines; ``move_seconds`` each move's lower bound (the leg at the vehicle's top speed);
    ``move_lower_bounds`` the least seconds each call takes (its move and the rest of the
    action at its lower bounds). ``unreachable`` lists the targets the vehicle cannot stand by
    from its start: a mission with any is infeasible before planning.
    """

    initial_state: ast.InitialState
    main: ast.ControlProgram
    agent: str
    start_place: int
    targets: tuple[Target, ...]
    order: TourOrder
    legs: tuple[float, ...]
    move_lower_bounds: tuple[float, ...]
    start: tuple[float, float]
    start_source: str
    warnings: tuple[str, ...] = ()
    move_seconds: tuple[float, ...] = ()
    paths: tuple[np.ndarray | None, ...] = ()
    unreachable: tuple[Unreachable, ...] = ()
    delta: float = 1.0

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
                        if domain_class in (cls, index.lexicon.canonical(cls))))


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


def vehicle_start(scene: SceneGraph, vehicle: Vehicle) -> tuple[tuple[float, float], str]:
    """Where ``vehicle`` starts, and where that came from: the scene graph's first agent, else
    the vehicles file's ``start``.

    Raises
    ------
    GroundingError
        Neither gives a start.
    """
    if scene.agents:
        agent_node = min(scene.agents)
        x, y, _ = scene.agents[agent_node]
        return (x, y), f"the scene graph's agent {symbol(agent_node)}"
    if vehicle.start is not None:
        return vehicle.start, "the vehicles file"
    raise GroundingError(f"vehicle {vehicle.name} has no start: the scene graph has no agent "
                         f"layer, so give it start: [x, y] in the vehicles file")


def ground_mission(verified: VerifiedMission, index: SceneIndex, domain: Domain, vehicle: Vehicle,
                   *, order: TourOrder = TourOrder.SHORTEST,
                   space: ConfigurationSpace | None = None, delta: float = 1.0) -> PlannerProblem:
    """Algorithm 2: find the targets, map them to places, and write the initial state and main.

    ``main`` is the action once per target, in a ``(sequence (:slack t) ...)`` under the
    mission's bounds (thesis listing 3.5). Each move's lower bound, the shortest free path for
    the vehicle (``space``, its configuration space) divided by its top speed, is not written in
    ``main``: ``move_bounds`` gives it to the TPN expansion, so that a deadline no robot can meet
    fails in the planner, naming the legs. A
    target's place is one inside its interest region (its box grown by ``delta``, where the
    vehicle can stand facing it); a target with no such region reachable from the start is
    listed in ``unreachable`` with the cause.

    Raises
    ------
    NoTargetsError
        No object of the class in rooms of the type: says which rooms of that type exist and
        where objects of that class are instead.
    GroundingError
        No start for the vehicle, a start inside an obstacle or off the map, or no places.
    """
    scene = index.scene
    found = _find_targets(verified, index)
    if len(found) > MAX_TARGETS:
        raise GroundingError(f"the mission names {len(found):,} targets; one mission grounds at "
                             f"most {MAX_TARGETS:,} (each needs its interest region and a leg "
                             "of the tour): narrow it to a room or a class")
    start, start_source = vehicle_start(scene, vehicle)
    layer = scene.layer(Layer.PLACES)
    places = [node.id for node in layer if np.isfinite(node.position).all()]
    if not places:
        where = (f"its {len(layer)} places have no finite position (NaN or infinite)" if layer
                 else "the scene graph has no places")
        raise GroundingError(f"{where}: targets cannot be mapped to locations the planner "
                             "can use")
    space = space if space is not None else configuration_space(scene, vehicle)
    start = (float(start[0]), float(start[1]))
    start_component = _start_component(space, vehicle, start, start_source)
    start_place = _nearest_place(scene, places, np.asarray(start, dtype=float))
    warnings = []
    gap = float(np.linalg.norm(np.asarray(scene.nodes[start_place].position[:2])
                               - np.asarray(start)))
    if gap > _START_TOLERANCE:
        warnings.append(f"{vehicle.name}'s start {start}, from {start_source}, is {gap:.1f} m "
                        f"from the nearest place {symbol(start_place)}: is it for this scene?")
    targets, unreachable, notes = _ground_targets(space, index, places, found, vehicle.name,
                                                  delta, start, start_component)
    warnings += notes
    distances, paths = space.distances([start, *(t.stand for t in targets)])
    sequence = _tour(distances) if order is TourOrder.SHORTEST else list(range(len(targets) + 1))
    ordered = [targets[i - 1] for i in sequence[1:]]
    legs = tuple(Leg(float(distances[a, b]), paths[a][b]) for a, b in zip(sequence, sequence[1:]))
    speed = vehicle.top_speed
    # Rounded down to the hundredth, so that a bound stays below what any robot can do.
    move_seconds = tuple(math.floor(leg.length / speed * 100) / 100 for leg in legs)
    # A sum of hundredths is not one in binary (6.31 + 2 is 8.30999...): rounded to a millionth
    # of a hundredth before the floor, so that it is not a hundredth short.
    lower_bounds = tuple(math.floor(round(_shortest_call(domain, verified.program, move) * 100,
                                          6)) / 100 for move in move_seconds)

    initial_state = _initial_state(verified, domain, vehicle, start_place,
                                   ordered + [_placeholder(u, scene) for u in unreachable])
    main = _main(verified, vehicle.name, ordered)
    return PlannerProblem(initial_state, main, vehicle.name, start_place, tuple(ordered), order,
                          tuple(leg.length for leg in legs), lower_bounds, start,
                          start_source, tuple(warnings), move_seconds,
                          tuple(leg.path for leg in legs), tuple(unreachable), delta)


def _find_targets(verified: VerifiedMission, index: SceneIndex) -> tuple[int, ...]:
    """The scene's objects of the mission's class, in rooms of its room type if it names one.

    Raises NoTargetsError for a room type the scene lacks or no such object.
    """
    command = verified.command
    room_type = None
    rooms: tuple[int, ...] | None = None
    if command.room is not None:
        named = index.lexicon.canonical(command.room.text, known=index.rooms_by_type)
        room_type = named if named in index.rooms_by_type else None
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
    return found


def _start_component(space: ConfigurationSpace, vehicle: Vehicle, start: tuple[float, float],
                     start_source: str) -> int:
    """The part of the free space the vehicle starts in; GroundingError when it is in none."""
    component = space.component_of(start)
    if component is not None:
        return component
    x, y = space.nearest_free(start)
    inside = space.footprint.covers(shapely.Point(start))
    raise GroundingError(
        f"{vehicle.name}'s start ({start[0]:g}, {start[1]:g}), from {start_source}, is "
        + ("inside an obstacle (for its radius of {:g} m)".format(vehicle.radius) if inside
           else "off the map") + f"; the nearest free point is ({x:.2f}, {y:.2f}): move the "
        f"start there in the vehicles file")


def _ground_targets(space: ConfigurationSpace, index: SceneIndex, places: list[int],
                    found: tuple[int, ...], agent: str, delta: float, start: tuple[float, float],
                    start_component: int) -> tuple[list[Target], list[Unreachable], list[str]]:
    """Each found object as a Target with its place and standing point, or as Unreachable with
    the cause; and the notes of targets with no place where the vehicle can stand."""
    scene = index.scene
    taken = {agent}
    targets, unreachable, notes = [], [], []
    gaps: dict[int, float] = {}
    for node in found:
        name = _rmpl_name(scene.nodes[node].name, taken)
        region = region_of(space, scene, name, node, delta, start_component)
        room = index.room_of.get(node)
        if region.polygon.is_empty:
            unreachable.append(Unreachable(name, node, room, _why_unreachable(
                space, scene, node, name, room, delta, start, gaps)))
            continue
        place, stand, note = _standing_place(scene, places, node, region.polygon)
        notes += [note] if note else []
        targets.append(Target(node, name, scene.nodes[node].name, place, room,
                              scene.nodes[node].position, stand))
    return targets, unreachable, notes


@dataclass(frozen=True)
class Leg:
    """One move of the tour: its free-path length (m) and polyline (N x 2), None when none."""

    length: float
    path: np.ndarray | None


def _placeholder(unreachable: Unreachable, scene: SceneGraph) -> Target:
    place = scene.place_of(unreachable.object_id)
    return Target(unreachable.object_id, unreachable.name, scene.nodes[unreachable.object_id].name,
                  place if place is not None else 0, unreachable.room,
                  scene.nodes[unreachable.object_id].position, (math.nan, math.nan))


def _standing_place(scene: SceneGraph, places: list[int], node: int, standing
                    ) -> tuple[int, tuple[float, float], str]:
    """The place the planner uses for a target, a point to stand at, and a note if no place is
    inside where the vehicle can stand (then the nearest place, and its nearest standing point)."""
    own = scene.place_of(node)
    xy = np.array([scene.nodes[p].position[:2] for p in places], dtype=float)
    inside = np.asarray(shapely.covers(standing, shapely.points(xy)))
    if own is not None and inside[places.index(own)]:
        return own, tuple(map(float, scene.nodes[own].position[:2])), ""
    target = np.asarray(scene.nodes[node].position[:2], dtype=float)
    if inside.any():
        candidates = np.flatnonzero(inside)
        best = candidates[np.argmin(np.linalg.norm(xy[candidates] - target, axis=1))]
        return places[best], (float(xy[best, 0]), float(xy[best, 1])), ""
    nearest = own if own is not None else places[int(np.argmin(
        np.linalg.norm(xy - target, axis=1)))]
    point = shapely.ops.nearest_points(standing,
                                       shapely.Point(scene.nodes[nearest].position[:2]))[0]
    return nearest, (float(point.x), float(point.y)), (
        f"no place of the scene graph lies where the robot can stand to reach "
        f"{scene.nodes[node].name} ({symbol(node)}): the plan uses {symbol(nearest)}, the legs "
        f"a free point beside it ({point.x:.2f}, {point.y:.2f})")


def _why_unreachable(space: ConfigurationSpace, scene: SceneGraph, node: int, name: str,
                     room: int | None, delta: float, start: tuple[float, float],
                     gaps: dict[int, float]) -> str:
    """Why the vehicle cannot stand by a target: no room around it, or no way there."""
    vehicle = space.vehicle
    width = 2 * vehicle.radius
    anywhere = region_of(space, scene, name, node, delta, None)
    where = scene.nodes[room].name if room is not None else "the scene"
    if anywhere.polygon.is_empty:
        return (f"no free space within {delta:g} m of it for {vehicle.name}, "
                f"{width:.2f} m across; try a larger --delta")
    point = anywhere.polygon.representative_point()
    component = space.component_of((point.x, point.y))
    if component not in gaps:
        gaps[component] = space.narrowest_gap(start, (point.x, point.y))
    return (f"the way from the start into {where} is {gaps[component]:.2f} m wide at its "
            f"narrowest; {vehicle.name} needs {width:.2f} m")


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


def _main(verified: VerifiedMission, agent: str, targets: list[Target]) -> ast.ControlProgram:
    """The mission's main: the action called once per target, in the tour's order."""
    calls: list[ast.Body] = []
    for target in targets:
        arguments: list[ast.Expression] = [ast.Variable(agent), ast.Variable(agent)]
        arguments[verified.target_parameter] = (
            ast.Application("location", (ast.Variable(target.name),)) if verified.by_location
            else ast.Variable(target.name))
        calls.append(ast.Call(verified.program.name, tuple(arguments)))
    command = verified.command
    bounds = ast.WithTemporalConstraint(ast.Sequence(tuple(calls), slack=True),
                                        lower=_whole(command.lower), upper=_whole(command.upper))
    return ast.ControlProgram("main", (agent, *(t.name for t in targets)), bounds)


def _whole(value: float) -> int | float:
    return int(value) if float(value).is_integer() else value


@dataclass(frozen=True, slots=True)
class MoveLeg:
    """One leg of the tour as the planner bounds it: the place the move goes to, its least
    seconds, and why (the conflict's name for that bound)."""

    place: int
    seconds: float
    reason: str


@dataclass(frozen=True)
class MoveBounds:
    """Each leg's least duration, as the TPN expansion's episode-bounds hook
    (``engine.planning.tpn.expand(..., episode_bounds=...)``).

    ``legs`` are the tour's legs in its order. A move episode is one that sets
    ``(location agent)`` at its end. When the TPN has one move episode a leg (the generated
    ``main`` takes the targets in the tour's order, one move each), the k-th of them gets the
    k-th leg's bound: the robot comes to each target from the one before it, so the bound is a
    true lower bound of that move. Otherwise a move gets the least bound of the legs that end
    where it does.
    """

    agent: str
    legs: tuple[MoveLeg, ...]

    @property
    def reasons(self) -> tuple[str, ...]:
        """Each leg's reason, in the tour's order."""
        return tuple(leg.reason for leg in self.legs)

    def _destination(self, episode: Episode) -> frozenset:
        location = Fluent("location", self.agent)
        return frozenset(effect.value for effect in episode.effects
                         if effect.fluent == location and effect.when is ast.When.AT_END)

    def __call__(self, tpn: TPN, episode: Episode) -> EpisodeBounds | None:
        places = self._destination(episode)
        if not places:
            return None
        moves = [e.id for e in tpn.episodes if self._destination(e)]
        if len(moves) == len(self.legs):
            leg = self.legs[moves.index(episode.id)]
            if leg.place in places:
                return EpisodeBounds(leg.seconds, None, leg.reason)
        bounds = [(leg.seconds, leg.reason) for leg in self.legs if leg.place in places]
        if not bounds:
            return None
        seconds, reason = min(bounds)
        return EpisodeBounds(seconds, None, reason)


def move_bounds(problem: PlannerProblem, vehicle: Vehicle) -> MoveBounds:
    """The hook that gives each move of ``problem``'s main its leg's lower bound (the shortest
    free path at the vehicle's top speed, rounded down to the hundredth)."""
    stops = ["the start", *(t.name for t in problem.targets)]
    return MoveBounds(problem.agent, tuple(
        MoveLeg(target.place, move, f"the {leg:.2f} m free path from {here} to {target.name} "
                                    f"at {vehicle.top_speed:.2f} m/s")
        for target, here, leg, move in zip(problem.targets, stops, problem.legs,
                                           problem.move_seconds)))


def generated_comments(problem: PlannerProblem, vehicle: Vehicle) -> tuple[str, str]:
    """The comments that head the generated ``initial-state.rmpl`` and ``main.rmpl``.

    They say where each target is, which order ``main`` takes them in and how long the tour is,
    and where each call's lower bound comes from.
    """
    how = ("the shortest tour found (nearest neighbour, then 2-opt) over the free space"
           if problem.order is TourOrder.SHORTEST else "the order the scene graph lists them in")
    state = [f"Generated by groundplan: {len(problem.targets)} targets and the agent "
             f"{problem.agent}, who starts at {symbol(problem.start_place)} (the place nearest "
             f"its start in {problem.start_source})."]
    for target in problem.targets:
        x, y, _ = target.position
        room = symbol(target.room) if target.room is not None else "no room"
        state.append(f"  {target.name}: {target.scene_name} {symbol(target.id)} in {room}, "
                     f"at place {symbol(target.place)} ({x:.2f}, {y:.2f})")
    main = [f"Generated by groundplan: main takes the targets in {how}, "
            f"{problem.tour_length:.1f} m in all.",
            f"Each move's lower bound is the shortest free path for {vehicle.name} "
            f"({2 * vehicle.radius:.2f} m across) at its top speed, {vehicle.top_speed:.2f} m/s; "
            "the planner gets it through the TPN expansion (it is not written below):"]
    for leg in move_bounds(problem, vehicle).legs:
        main.append(f"  {leg.reason}: at least {leg.seconds:g} s")
    main += [f"  unreachable: {u.name}: {u.cause}" for u in problem.unreachable]
    return tuple("".join(f";;; {line}\n" for line in lines) for lines in (state, main))

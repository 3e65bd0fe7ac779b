"""The world the executive acts in: free space, a simulated vehicle, disturbances, object state.

Owns the simulated vehicle (a double integrator held to its velocity and acceleration bounds), the
disturbances an operator can inject (seeded position noise, a push, a slowed actuator, a closed
door), the free space the vehicle may occupy (a grid over the executive model, with routes through
it) and the state of the RMPL objects as the activities' effects change it. It dispatches nothing
and decides nothing: engine.executive drives it one control step at a time.
"""

from __future__ import annotations

import enum
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np
import scipy.sparse
import shapely
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import Polygon

from grammar.errors import GroundplanError

from engine.values import Symbol, Value, format_value
from engine.dsg import Layer, SceneGraph

__all__ = [
    "DisturbanceError",
    "DisturbanceKind",
    "Disturbance",
    "parse_disturbance",
    "NoRouteError",
    "FreeSpace",
    "VehicleState",
    "SimulatedVehicle",
    "WorldState",
    "door_blocker",
    "effect_target",
]


class DisturbanceError(GroundplanError, ValueError):
    """A disturbance the simulation does not know, or one that names no door of the scene."""


class DisturbanceKind(enum.Enum):
    """What goes wrong during a simulated execution."""

    NOISE = "noise"
    PUSH = "push"
    SLOW = "slow"
    BLOCK = "block"


@dataclass(frozen=True, slots=True)
class Disturbance:
    """One disturbance: ``noise`` (sigma, metres), ``push``, ``slow`` (fraction), ``block``
    (the door between ``rooms``)."""

    kind: DisturbanceKind
    value: float = 0.0
    rooms: tuple[str, str] | None = None

    def __str__(self) -> str:
        if self.kind is DisturbanceKind.NOISE or self.kind is DisturbanceKind.SLOW:
            return f"{self.kind.value}:{self.value:g}"
        if self.kind is DisturbanceKind.BLOCK:
            return f"block:{self.rooms[0]}/{self.rooms[1]}"
        return self.kind.value


_FORMS = "noise:SIGMA, push, slow:F or block:A/B"


def parse_disturbance(text: str) -> Disturbance:
    """Read ``noise:SIGMA``, ``push``, ``slow:F`` (0 < F <= 1) or ``block:A/B``.

    Raises
    ------
    DisturbanceError
        For any other text, with the forms it accepts.

    Examples
    --------
    >>> parse_disturbance("slow:0.3")
    Disturbance(kind=<DisturbanceKind.SLOW: 'slow'>, value=0.3, rooms=None)
    >>> str(parse_disturbance("block:lobby/hallway-south"))
    'block:lobby/hallway-south'
    """
    kind, _, argument = text.strip().partition(":")
    try:
        which = DisturbanceKind(kind)
    except ValueError:
        raise DisturbanceError(f"unknown disturbance {text!r}: give {_FORMS}") from None
    if which is DisturbanceKind.PUSH:
        if argument:
            raise DisturbanceError(f"'push' takes no value (got {text!r})")
        return Disturbance(which)
    if which is DisturbanceKind.BLOCK:
        a, slash, b = argument.partition("/")
        if not (a and slash and b):
            raise DisturbanceError(f"{text!r}: a closed door is block:ROOM/ROOM, e.g. "
                                   "block:lobby/hallway-south")
        return Disturbance(which, rooms=(a, b))
    try:
        value = float(argument)
    except ValueError:
        raise DisturbanceError(f"{text!r}: {kind} needs a number, e.g. {kind}:"
                               f"{'0.05' if which is DisturbanceKind.NOISE else '0.5'}") from None
    if which is DisturbanceKind.NOISE and not 0 <= value < 10:
        raise DisturbanceError(f"{text!r}: the noise sigma is in metres, 0 to 10")
    if which is DisturbanceKind.SLOW and not 0 < value <= 1:
        raise DisturbanceError(f"{text!r}: the actuator fraction must be in (0, 1]")
    return Disturbance(which, value)


class NoRouteError(GroundplanError, ValueError):
    """No way through free space joins two points."""


# ------------------------------------------------------------------ free space


class FreeSpace:
    """Where the vehicle's centre may be: a grid of square cells over the map, a cell blocked when
    it touches an obstacle grown by the vehicle's radius and a margin.

    Routes are shortest 8-connected paths over free cells (no diagonal squeezes between two
    blocked cells), shortened to the fewest straight segments that stay on free cells.

    Parameters
    ----------
    obstacles
        The obstacles, in metres.
    bounds
        ``(x_min, y_min, x_max, y_max)`` of the map.
    clearance
        The vehicle's radius plus a safety margin: how far the centre keeps from any obstacle.
    cell
        The cell edge, metres.
    """

    def __init__(self, obstacles: Iterable[Polygon], bounds: tuple[float, float, float, float],
                 clearance: float, cell: float = 0.1) -> None:
        x0, y0, x1, y1 = bounds
        self.cell = float(cell)
        self.clearance = float(clearance)
        self.origin = np.array([x0, y0], dtype=float)
        self.shape = (max(1, int(np.ceil((y1 - y0) / cell))), max(1, int(np.ceil((x1 - x0) / cell))))
        self.obstacles = tuple(obstacles)
        self.blocked = np.zeros(self.shape, dtype=bool)
        self.version = 0
        self._graph = None
        self._mark(self.obstacles)

    def _mark(self, polygons: Iterable[Polygon]) -> None:
        polygons = [p for p in polygons if not p.is_empty]
        if not polygons:
            return
        rows, cols = self.shape
        r, c = np.divmod(np.arange(rows * cols), cols)
        low = self.origin + np.stack([c, r], axis=1) * self.cell
        boxes = shapely.box(low[:, 0], low[:, 1], low[:, 0] + self.cell, low[:, 1] + self.cell)
        tree = shapely.STRtree(boxes)
        grown = [p.buffer(self.clearance, quad_segs=4) for p in polygons]
        _, hit = tree.query(grown, predicate="intersects")
        self.blocked.flat[np.unique(hit)] = True
        self._graph = None
        self.version += 1

    def close(self, polygon: Polygon) -> None:
        """Block every cell the polygon, grown by the clearance, touches."""
        self._mark([polygon])

    def copy(self) -> FreeSpace:
        """An independent copy (blocking cells of one leaves the other as it was)."""
        other = object.__new__(FreeSpace)
        other.cell, other.clearance, other.origin = self.cell, self.clearance, self.origin
        other.shape, other.obstacles = self.shape, self.obstacles
        other.blocked = self.blocked.copy()
        other.version = self.version
        other._graph = self._graph
        return other

    def cells(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The (row, column) of each point, clipped to the grid."""
        points = np.atleast_2d(np.asarray(points, dtype=float))
        index = np.floor((points - self.origin) / self.cell).astype(int)
        return (np.clip(index[:, 1], 0, self.shape[0] - 1),
                np.clip(index[:, 0], 0, self.shape[1] - 1))

    def is_free(self, points: np.ndarray) -> np.ndarray:
        """Whether each point lies on a free cell (points off the map are not free)."""
        points = np.atleast_2d(np.asarray(points, dtype=float))
        rows, cols = self.cells(points)
        inside = np.all((points >= self.origin)
                        & (points < self.origin + self.cell * np.array(self.shape[::-1])), axis=1)
        return inside & ~self.blocked[rows, cols]

    def segment_free(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether the straight segment from ``a`` to ``b`` crosses only free cells."""
        length = float(np.linalg.norm(np.asarray(b) - np.asarray(a)))
        steps = max(2, int(np.ceil(length / (self.cell / 4))) + 1)
        s = np.linspace(0.0, 1.0, steps)[:, None]
        return bool(self.is_free(np.asarray(a) * (1 - s) + np.asarray(b) * s).all())

    def nearest_free(self, point: np.ndarray, within: Polygon | None = None) -> np.ndarray:
        """The free point nearest ``point``: the point itself when it is free (and ``within``),
        else the centre of the nearest free cell (inside ``within`` when it has one).

        Raises
        ------
        NoRouteError
            When no cell of the map is free.
        """
        point = np.asarray(point, dtype=float)
        inside = within is None or within.contains(shapely.Point(*point))
        if inside and self.is_free(point)[0]:
            return point
        free = np.argwhere(~self.blocked)
        if not len(free):
            raise NoRouteError("the map has no free space for the vehicle")
        centres = self.origin + (free[:, ::-1] + 0.5) * self.cell
        if within is not None:
            kept = shapely.contains_xy(within, centres[:, 0], centres[:, 1])
            if kept.any():
                centres = centres[kept]
        return centres[np.argmin(np.linalg.norm(centres - point, axis=1))]

    def _grid_graph(self) -> scipy.sparse.csr_matrix:
        if self._graph is not None:
            return self._graph
        rows, cols = self.shape
        free = ~self.blocked
        index = np.arange(rows * cols).reshape(rows, cols)
        sources, targets, weights = [], [], []
        for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
            r0, r1 = max(0, -dr), rows - max(0, dr)
            c0, c1 = max(0, -dc), cols - max(0, dc)
            a = free[r0:r1, c0:c1]
            b = free[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
            ok = a & b
            if dr and dc:
                # A diagonal step needs both cells it squeezes between to be free.
                ok &= free[r0 + dr:r1 + dr, c0:c1] & free[r0:r1, c0 + dc:c1 + dc]
            sources.append(index[r0:r1, c0:c1][ok])
            targets.append(index[r0 + dr:r1 + dr, c0 + dc:c1 + dc][ok])
            weights.append(np.full(int(ok.sum()), np.hypot(dr, dc) * self.cell))
        source, target = np.concatenate(sources), np.concatenate(targets)
        weight = np.concatenate(weights)
        self._graph = scipy.sparse.csr_matrix(
            (np.concatenate([weight, weight]),
             (np.concatenate([source, target]), np.concatenate([target, source]))),
            shape=(rows * cols, rows * cols))
        return self._graph

    def route(self, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """A polyline from ``start`` to ``goal`` over free space, as a ``(k, 2)`` array.

        The ends are moved to the nearest free cell first when they are not free (a vehicle
        pushed into the margin, a place by a wall); the polyline then begins at ``start``.

        Raises
        ------
        NoRouteError
            When no free path joins the two.
        """
        start = np.asarray(start, dtype=float)
        goal = self.nearest_free(np.asarray(goal, dtype=float))
        first = self.nearest_free(start)
        if self.segment_free(first, goal):
            return np.array([start, goal]) if np.allclose(first, start) else np.array(
                [start, first, goal])
        cols = self.shape[1]
        (r0,), (c0,) = self.cells(first)
        (r1,), (c1,) = self.cells(goal)
        source, target = r0 * cols + c0, r1 * cols + c1
        # No route worth driving is more than a few times the straight distance: the search
        # stops there (and searches the whole map only when it found nothing).
        straight = float(np.linalg.norm(goal - first))
        distances, predecessors = dijkstra(self._grid_graph(), indices=source,
                                           return_predecessors=True, limit=3 * straight + 10)
        if not np.isfinite(distances[target]):
            distances, predecessors = dijkstra(self._grid_graph(), indices=source,
                                               return_predecessors=True)
        if not np.isfinite(distances[target]):
            raise NoRouteError("no free path joins the two points")
        chain = [target]
        while chain[-1] != source:
            chain.append(int(predecessors[chain[-1]]))
        chain.reverse()
        cells = np.array(chain)
        centres = self.origin + (np.stack([cells % cols, cells // cols], axis=1) + 0.5) * self.cell
        points = np.vstack([first, centres[1:-1], goal]) if len(centres) > 2 else np.array(
            [first, goal])
        kept = [0]
        # String pulling: from each kept point, jump to the farthest point still in sight.
        while kept[-1] != len(points) - 1:
            here = kept[-1]
            reach = here + 1
            for ahead in range(len(points) - 1, here + 1, -1):
                if self.segment_free(points[here], points[ahead]):
                    reach = ahead
                    break
            kept.append(reach)
        polyline = points[kept]
        return polyline if np.allclose(first, start) else np.vstack([start, polyline])


def door_blocker(scene: SceneGraph, a: str, b: str) -> Polygon:
    """The polygon that closes the door between rooms ``a`` and ``b`` (names as the scene gives).

    A door is where the places graph crosses from one room to the other: the polygon covers the
    midpoints of those crossings, grown by 0.6 m so that it spans the opening.

    Raises
    ------
    DisturbanceError
        When a room is unknown or no places edge joins the two rooms.
    """
    rooms = {node.name: node.id for node in scene.layer(Layer.ROOMS)}
    for name in (a, b):
        if name not in rooms:
            raise DisturbanceError(f"block:{a}/{b}: no room {name!r} in this scene graph; rooms "
                                   f"are {', '.join(sorted(rooms))}")
    ra, rb = rooms[a], rooms[b]
    midpoints = []
    neighbours: set[str] = set()
    names = {v: k for k, v in rooms.items()}
    for u, v in scene.adjacency.edges:
        nu, nv = scene.nodes.get(u), scene.nodes.get(v)
        if nu is None or nv is None or nu.layer is not Layer.PLACES or nv.layer is not Layer.PLACES:
            continue
        room_u, room_v = scene.room_of(u), scene.room_of(v)
        if {room_u, room_v} == {ra, rb}:
            midpoints.append((np.array(nu.position[:2]) + np.array(nv.position[:2])) / 2)
        elif ra in (room_u, room_v) and room_u != room_v:
            other = room_v if room_u == ra else room_u
            if other in names:
                neighbours.add(names[other])
    if not midpoints:
        raise DisturbanceError(f"block:{a}/{b}: no door joins {a} and {b}; {a} has doors to "
                               f"{', '.join(sorted(neighbours)) or 'no room'}")
    return shapely.MultiPoint(np.array(midpoints)).convex_hull.buffer(0.6, quad_segs=8)


# ------------------------------------------------------------------ the vehicle


@dataclass(frozen=True)
class VehicleState:
    """The vehicle at one instant: time (s), position (m), velocity (m/s), acceleration (m/s^2)."""

    time: float
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray

    def to_json(self) -> dict:
        return {"time": round(self.time, 3),
                "position": [round(float(v), 3) for v in self.position],
                "velocity": [round(float(v), 3) for v in self.velocity],
                "acceleration": [round(float(v), 3) for v in self.acceleration]}


class SimulatedVehicle:
    """A double integrator, ``p' = v, v' = a``, with each axis held to its bounds.

    The actuator delivers the commanded acceleration clipped to ``fraction`` of the bounds, and
    the velocity never leaves ``fraction`` of its bounds (a slowed actuator has fraction < 1).
    Position noise, drawn from ``rng``, is added after each step; ``push`` shoves the vehicle.

    Parameters
    ----------
    position
        Where it starts (m), at rest.
    velocity_bounds, accel_bounds
        ``(2, 2)`` arrays, one ``[low, high]`` row per axis.
    """

    def __init__(self, position: np.ndarray, velocity_bounds: np.ndarray, accel_bounds: np.ndarray,
                 *, fraction: float = 1.0, noise: float = 0.0,
                 rng: np.random.Generator | None = None) -> None:
        self.velocity_bounds = np.asarray(velocity_bounds, dtype=float) * fraction
        self.accel_bounds = np.asarray(accel_bounds, dtype=float) * fraction
        self.noise = float(noise)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.state = VehicleState(0.0, np.asarray(position, dtype=float).copy(), np.zeros(2),
                                  np.zeros(2))

    def advance(self, command: np.ndarray, dt: float) -> VehicleState:
        """Apply ``command`` (m/s^2) for ``dt`` seconds; returns the new state."""
        s = self.state
        accel = np.clip(np.asarray(command, dtype=float), self.accel_bounds[:, 0],
                        self.accel_bounds[:, 1])
        velocity = np.clip(s.velocity + accel * dt, self.velocity_bounds[:, 0],
                           self.velocity_bounds[:, 1])
        # The acceleration actually delivered, after the velocity limit.
        accel = (velocity - s.velocity) / dt if dt > 0 else accel
        position = s.position + (s.velocity + velocity) / 2 * dt
        if self.noise > 0 and dt > 0:
            position = position + self.rng.normal(0.0, self.noise * np.sqrt(dt), 2)
        self.state = VehicleState(float(s.time + dt), position, velocity, accel)
        return self.state

    def push(self, offset: np.ndarray) -> VehicleState:
        """Shove the vehicle by ``offset`` metres (it keeps its velocity)."""
        s = self.state
        self.state = VehicleState(s.time, s.position + np.asarray(offset, dtype=float), s.velocity,
                                  s.acceleration)
        return self.state


# ------------------------------------------------------------------ the objects


_EFFECT = re.compile(r"^\(at :(?P<when>start|end) \(= \((?P<accessor>\S+) (?P<obj>\S+)\) "
                     r"(?P<value>.+)\)\)$")


def _value(text: str) -> Value:
    if text == "t":
        return True
    if text == "nil":
        return False
    if len(text) >= 2 and text[0] == '"' == text[-1]:
        return text[1:-1]
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return Symbol(text)


class WorldState:
    """The RMPL objects' attributes (object -> accessor -> value), changed by effects.

    >>> w = WorldState({"plant-1": {"watered": False}})
    >>> w.apply("(at :end (= (watered plant-1) t))", "end")
    True
    >>> w.to_json()
    {'plant-1': {'watered': True}}
    """

    def __init__(self, values: Mapping[str, Mapping[str, Value]]) -> None:
        self.values: dict[str, dict[str, Value]] = {o: dict(a) for o, a in values.items()}

    def apply(self, effect: str, when: str) -> bool:
        """Apply one effect written as the planner prints it, if it happens ``when`` (start or
        end); returns whether it applied."""
        match = _EFFECT.match(effect.strip())
        if match is None or match["when"] != when:
            return False
        self.values.setdefault(match["obj"], {})[match["accessor"]] = _value(match["value"])
        return True

    def get(self, obj: str, accessor: str) -> Value | None:
        return self.values.get(obj, {}).get(accessor)

    def to_json(self) -> dict:
        """object -> attribute -> value, values as JSON has them (symbols as their names)."""
        def plain(v: Value) -> object:
            return v.name if isinstance(v, Symbol) else v
        return {o: {a: plain(v) for a, v in sorted(attrs.items())}
                for o, attrs in sorted(self.values.items())}

    def describe(self, obj: str, accessor: str) -> str:
        value = self.get(obj, accessor)
        return "unset" if value is None else format_value(value)


def effect_target(effect: str) -> tuple[str, str, Value] | None:
    """``(object, accessor, value)`` an effect writes, or None when it is not an assignment."""
    match = _EFFECT.match(effect.strip())
    if match is None:
        return None
    return match["obj"], match["accessor"], _value(match["value"])

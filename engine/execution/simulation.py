"""The world the executive acts in: a simulated vehicle, disturbances, the objects' state.

Owns the simulated vehicle (a double integrator held to its velocity and acceleration bounds), the
disturbances an operator can inject (seeded position noise, a push, a slowed actuator, a closed
door, with the polygon that closes it) and the state of the RMPL objects as the activities'
effects change it. It dispatches nothing and decides nothing: engine.execution.executive drives it one
control step at a time, and engine.execution.tracking keeps the safe regions a closed door cuts.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon

from grammar import ast
from grammar.errors import GroundplanError

from engine.planning.tpn import Effect
from engine.planning.values import Symbol, Value, format_value
from engine.scene.dsg import Layer, SceneGraph

__all__ = [
    "DisturbanceError",
    "DisturbanceKind",
    "Disturbance",
    "parse_disturbance",
    "VehicleState",
    "SimulatedVehicle",
    "EffectError",
    "WorldState",
    "door_blocker",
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


class EffectError(GroundplanError, ValueError):
    """An effect the simulation cannot apply: one that is not at an instant of its activity."""


class WorldState:
    """The RMPL objects' attributes (object -> accessor -> value), changed by effects.

    >>> from engine.planning.tpn import Fluent
    >>> w = WorldState({"plant-1": {"watered": False}})
    >>> w.apply(Effect(ast.When.AT_END, Fluent("watered", "plant-1"), True, ast.NO_SPAN),
    ...         ast.When.AT_END)
    True
    >>> w.to_json()
    {'plant-1': {'watered': True}}
    """

    def __init__(self, values: Mapping[str, Mapping[str, Value]]) -> None:
        self.values: dict[str, dict[str, Value]] = {o: dict(a) for o, a in values.items()}

    def apply(self, effect: Effect, at: ast.When) -> bool:
        """Apply ``effect`` if it happens ``at`` this end of its activity (start or end);
        returns whether it did (False: it happens at the other end).

        Raises
        ------
        EffectError
            When ``at`` or the effect's own time is not an instant (``over :all``).
        """
        for when in (at, effect.when):
            if when is ast.When.OVER_ALL:
                raise EffectError(f"{effect}: an effect happens at the start or the end of its "
                                  f"activity, not {when.value}")
        if effect.when is not at:
            return False
        self.values.setdefault(effect.fluent.obj, {})[effect.fluent.accessor] = effect.value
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

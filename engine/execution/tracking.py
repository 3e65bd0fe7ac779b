"""Following the planned trajectory: the legs of the tour, the reference each control step
follows, the safe regions as the vehicle knows them, and trajectory replans from its state.

Owns ``Leg`` (one move's part of an engine.motion.trajectory Trajectory, timed from the move's start,
with the safe region that owns each step), ``cut_legs`` (a tour's trajectory split at its
arrivals), ``RegionMap`` (the safe regions and their graph; a door found closed cuts every
region it meets to the side of the region's centre, and only the cut regions' overlaps are
recomputed), the rows of the regions each predicted position must lie in, and ``replan_legs``
(engine.motion.trajectory's region-graph planner from the vehicle's position and velocity through the
moves still to make). It dispatches nothing and keeps no schedule: the executive hands it the
windows.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import networkx as nx
import numpy as np
import shapely
from shapely.geometry import Polygon

from engine.motion.iris_region import SafeRegion, chebyshev_ball, halfspaces
from engine.motion.legs import State, Status
from engine.motion.trajectory import (Method, Trajectory, TrajectoryResult, Waypoint,
                                      plan_trajectory)
from engine.motion.vehicles import Vehicle

__all__ = ["Leg", "cut_legs", "braked", "brake_point", "RegionMap", "MoveTarget", "replan_legs",
           "scaled"]

# Reference samples per second along a leg, for projecting the vehicle onto its path.
_DENSITY = 20.0
# Overlaps thinner than this (m, Chebyshev radius) are no place to change regions in, as in
# engine.motion.iris.region_graph.
_MIN_OVERLAP = 0.05


@dataclass(frozen=True, eq=False)
class Leg:
    """One move's motion: samples timed from the move's start (``times[0] == 0``).

    ``accelerations[i]`` is held from ``times[i]`` to ``times[i + 1]``, and ``owners[i]`` is the
    safe region that holds that step (engine.motion.trajectory's convention); the last sample is the
    goal, at rest.
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    owners: np.ndarray

    def __post_init__(self) -> None:
        dense = np.linspace(0.0, self.duration, max(2, int(self.duration * _DENSITY) + 1))
        object.__setattr__(self, "_dense_times", dense)
        object.__setattr__(self, "_dense", self.at(dense)[0])

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    @property
    def goal(self) -> np.ndarray:
        return self.positions[-1]

    @property
    def start(self) -> np.ndarray:
        return self.positions[0]

    @property
    def path(self) -> np.ndarray:
        """The motion sampled densely, ``(k, 2)``: what the map draws and deviation is from."""
        return self._dense

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities and owning regions at the times ``t`` (clipped to the leg): the
        exact parabolas between samples, not a straight interpolation."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        k = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 1)
        tau = (t - self.times[k])[:, None]
        accel = self.accelerations[k]
        positions = self.positions[k] + self.velocities[k] * tau + accel * tau * tau / 2
        velocities = self.velocities[k] + accel * tau
        return positions, velocities, self.owners[k]

    def progress(self, point: np.ndarray) -> tuple[float, float]:
        """The leg time of the path's point nearest ``point``, and how far ``point`` is from it."""
        gaps = np.linalg.norm(self._dense - np.asarray(point, dtype=float), axis=1)
        k = int(np.argmin(gaps))
        return float(self._dense_times[k]), float(gaps[k])

    def sequence(self) -> list[int]:
        """The regions the leg crosses, in order."""
        return [int(r) for r in dict.fromkeys(self.owners.tolist())]


def _leg(trajectory: Trajectory, begin: float, end: float) -> Leg:
    t = trajectory.times
    inside = np.flatnonzero((t >= begin - 1e-9) & (t <= end + 1e-9))
    first, last = int(inside[0]), int(inside[-1])
    # A wait at rest before the move (for a window to open) is the dispatcher's business.
    def at_rest(k: int) -> bool:
        return (np.allclose(trajectory.positions[k], trajectory.positions[k + 1])
                and not trajectory.velocities[k].any() and not trajectory.accelerations[k].any())

    while first < last and at_rest(first):
        first += 1
    rows = slice(first, last + 1)
    accelerations = trajectory.accelerations[rows].copy()
    accelerations[-1] = 0.0
    velocities = trajectory.velocities[rows].copy()
    velocities[-1] = 0.0
    return Leg(trajectory.times[rows] - trajectory.times[first], trajectory.positions[rows].copy(),
               velocities, accelerations, trajectory.regions[rows].astype(int))


def cut_legs(trajectory: Trajectory) -> tuple[Leg, ...]:
    """A tour's legs: from each departure (the start for the first) to the next arrival."""
    begins = np.concatenate([[trajectory.times[0]], trajectory.departures[:-1]])
    return tuple(_leg(trajectory, float(b), float(e)) for b, e in zip(begins, trajectory.arrivals))


def braked(leg: Leg, position: np.ndarray, velocity: np.ndarray, accel: float,
           owner: int) -> Leg:
    """``leg`` with a full brake in front of it: from ``position`` at ``velocity``, a constant
    deceleration ``accel`` along the velocity to rest where the leg begins (held by ``owner``).
    """
    speed = float(np.linalg.norm(velocity))
    if speed <= 1e-9:
        return leg
    stop = speed / accel
    deceleration = -np.asarray(velocity, dtype=float) / speed * accel
    return Leg(np.concatenate([[0.0], leg.times + stop]),
               np.vstack([position, leg.positions]), np.vstack([velocity, leg.velocities]),
               np.vstack([deceleration, leg.accelerations]),
               np.concatenate([[owner], leg.owners]).astype(int))


def brake_point(position: np.ndarray, velocity: np.ndarray, accel: float) -> np.ndarray:
    """Where a full brake at ``accel`` (m/s^2) along the velocity leaves the vehicle."""
    speed = float(np.linalg.norm(velocity))
    return np.asarray(position, dtype=float) + np.asarray(velocity, dtype=float) * speed / (
        2 * accel)


def scaled(vehicle: Vehicle, fraction: float) -> Vehicle:
    """The vehicle with its velocity and acceleration bounds at ``fraction`` of the full ones."""
    return replace(vehicle, velocity_bounds=vehicle.velocity_bounds * fraction,
                   accel_bounds=vehicle.accel_bounds * fraction)


@dataclass(frozen=True)
class MoveTarget:
    """A move still to make, as the trajectory planner needs it: its name and the polygon to
    arrive in."""

    name: str
    target: Polygon


class RegionMap:
    """The safe regions as the vehicle knows them, with their region graph.

    Parameters
    ----------
    regions, graph
        engine.motion.iris's cover and region graph (the graph is copied, never changed in place).
    clearance
        How far (m) the vehicle's centre must stay from a closed door.
    """

    def __init__(self, regions: Sequence[SafeRegion], graph: nx.Graph | None,
                 clearance: float) -> None:
        self.regions = list(regions)
        self.graph = graph.copy() if graph is not None else nx.Graph()
        self.clearance = float(clearance)
        self._index()

    def _index(self) -> None:
        self.by_id = {r.id: r for r in self.regions}
        self.max_rows = max((len(r.b) for r in self.regions), default=0)
        # Every region's rows stacked, so that one product says which regions hold a point.
        self._A = np.vstack([r.A for r in self.regions]) if self.regions else np.zeros((0, 2))
        self._b = np.concatenate([r.b for r in self.regions]) if self.regions else np.zeros(0)
        self._firsts = np.cumsum([0] + [len(r.b) for r in self.regions[:-1]]).astype(int)
        self._ids = np.array([r.id for r in self.regions], dtype=int)

    def holding(self, point: np.ndarray, tolerance: float = 1e-7) -> list[int]:
        """The ids of the regions that contain ``point``."""
        if not self.regions:
            return []
        excess = self._A @ np.asarray(point, dtype=float) - self._b
        worst = np.maximum.reduceat(excess, self._firsts)
        return self._ids[worst <= tolerance].tolist()

    def nearest_inside(self, point: np.ndarray, reach: float = 0.3) -> np.ndarray | None:
        """``point`` when a region holds it, else the nearest point of a region toward its
        Chebyshev centre within ``reach`` metres, else None."""
        p = np.asarray(point, dtype=float)
        if self.holding(p):
            return p
        best = None
        for region in self.regions:
            excess = region.A @ p - region.b
            if excess.max() > reach:
                continue
            centre, _ = chebyshev_ball(region.A, region.b)
            # The least step toward the centre that satisfies every row (the centre does).
            toward = region.A @ (p - centre)
            need = np.where(excess > 0, (excess + 1e-9) / np.maximum(toward, 1e-12), 0.0)
            candidate = p + min(1.0, float(need.max())) * (centre - p)
            gap = float(np.linalg.norm(candidate - p))
            if gap <= reach and (best is None or gap < best[0]):
                best = (gap, candidate)
        return None if best is None else best[1]

    def close(self, door: Polygon) -> tuple[int, ...]:
        """Close ``door``: replace each region it meets (the door grown by the clearance, as the
        smallest rectangle around it) by its parts beyond each side of that rectangle, each
        convex: a region along a hallway keeps the hallway past the door and the strip beside
        it, a region in a room the room. Parts too small to matter, or inside a larger part,
        are dropped. The largest part keeps the region's id, the others get new ones. Returns
        the ids of the regions that changed or went."""
        blocked = door.convex_hull.buffer(self.clearance, quad_segs=4).minimum_rotated_rectangle
        corners = np.asarray(shapely.geometry.polygon.orient(blocked, 1.0).exterior.coords)[:-1]
        sides_A, sides_b = halfspaces(corners)
        changed: list[int] = []
        added: list[SafeRegion] = []
        kept = []
        next_id = max((r.id for r in self.regions), default=-1) + 1
        parents: dict[int, int] = {}
        for region in self.regions:
            polygon = region.polygon
            if polygon.intersection(blocked).area <= 1e-9:
                kept.append(region)
                continue
            changed.append(region.id)
            # Beyond side k of the rectangle: -A_k x <= -b_k.
            pieces = sorted((polygon.intersection(_below(-normal, -offset, polygon))
                             for normal, offset in zip(sides_A, sides_b)),
                            key=lambda p: -p.area)
            parts: list[Polygon] = []
            for piece in pieces:
                if not isinstance(piece, Polygon) or piece.area <= max(0.05, 0.02 * region.area):
                    continue
                if any(part.buffer(1e-6).covers(piece) for part in parts):
                    continue
                parts.append(piece)
            for k, part in enumerate(parts):
                vertices = np.asarray(shapely.geometry.polygon.orient(part, 1.0)
                                      .exterior.coords)[:-1]
                A, b = halfspaces(vertices)
                region_id = region.id if k == 0 else next_id
                if k > 0:
                    next_id += 1
                    parents[region_id] = region.id
                piece_region = SafeRegion(region_id, A, b, vertices, float(part.area),
                                          region.seed, region.C, region.d)
                (kept if k == 0 else added).append(piece_region)
                parents.setdefault(region.id, region.id)
        if not changed:
            return ()
        self.regions = kept + added
        self._index()
        family: dict[int, list[int]] = {}
        for piece, parent in parents.items():
            family.setdefault(parent, []).append(piece)
        for parent in changed:
            neighbours = list(self.graph.neighbors(parent)) if parent in self.graph else []
            if parent in self.graph:
                self.graph.remove_node(parent)
            pieces = family.get(parent, [])
            # Pieces of other cut regions join through their parents' neighbours too.
            around = {p for n in neighbours for p in family.get(n, [n])}
            for piece in pieces:
                self.graph.add_node(piece, region=self.by_id[piece])
            for piece in pieces:
                for other in around | set(pieces):
                    if other != piece and other in self.by_id:
                        self._join(piece, other)
        return tuple(changed)

    def _join(self, i: int, j: int) -> None:
        overlap = self.by_id[i].polygon.intersection(self.by_id[j].polygon)
        if not isinstance(overlap, Polygon) or overlap.area <= 0:
            return
        vertices = np.asarray(shapely.geometry.polygon.orient(overlap, 1.0).exterior.coords)[:-1]
        A, b = halfspaces(vertices)
        centre, radius = chebyshev_ball(A, b)
        if radius > _MIN_OVERLAP:
            self.graph.add_edge(i, j, A=A, b=b, vertices=vertices, centre=centre, radius=radius)

    def rows(self, owners: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
        """The half-planes each predicted position must satisfy: position k (1..N) lies in the
        owner of the step into it and of the step out of it (``owners`` has N + 1 entries, one
        per step from the current one), so a change of region happens inside an overlap.

        Returns ``normals`` ``(N, width, 2)`` and ``offsets`` ``(N, width)``; unused rows read
        ``0 <= 1``.
        """
        n = len(owners) - 1
        normals = np.zeros((n, width, 2))
        offsets = np.ones((n, width))
        for k in range(n):
            used = 0
            for region_id in dict.fromkeys((int(owners[k]), int(owners[k + 1]))):
                region = self.by_id.get(region_id)
                if region is None:
                    continue
                m = len(region.b)
                normals[k, used:used + m] = region.A
                offsets[k, used:used + m] = region.b
                used += m
        return normals, offsets


def _below(normal: np.ndarray, offset: float, around: Polygon) -> Polygon:
    """The part of a square well around ``around`` where ``normal @ x <= offset``."""
    x0, y0, x1, y1 = around.bounds
    size = 4 * max(x1 - x0, y1 - y0, 1.0)
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    foot = centre - (normal @ centre - offset) * normal
    along = np.array([-normal[1], normal[0]])
    return Polygon([foot + along * size, foot - along * size, foot - along * size - normal * size,
                    foot + along * size - normal * size])


def replan_legs(regions: RegionMap, position: np.ndarray, velocity: np.ndarray,
                moves: Sequence[MoveTarget], vehicle: Vehicle, bounds,
                step: float = 1.0) -> TrajectoryResult:
    """A new trajectory from the vehicle's state through the moves still to make, by
    engine.motion.trajectory's region-graph planner. It has no windows: whether the schedule still
    holds the legs' durations is the executive's question, asked next.

    A start just outside every region (pushed, or noise at an edge) is moved into the nearest
    region first, a few centimetres: the tracker closes the gap. ``step`` is the planner's
    nominal time step: coarser than the mission's first plan (0.5 s), since a replan is paid
    for while the vehicle drives and the tracker refines the motion between samples anyway.
    Returns the planner's result, NO_PATH with a message when no region is near the start.
    """
    start = regions.nearest_inside(position)
    if start is None:
        return TrajectoryResult(Status.NO_PATH, Method.REGION_GRAPH, None, (),
                                f"no safe region holds ({position[0]:.2f}, {position[1]:.2f})")
    if not regions.regions:
        return TrajectoryResult(Status.NO_PATH, Method.REGION_GRAPH, None, (),
                                "every safe region is closed")
    waypoints = [Waypoint(m.name, m.target, 0.0, math.inf) for m in moves]
    # Faster than the bounds allow (an actuator found weaker): planned from the fastest
    # velocity they allow; the tracker brakes to it.
    velocity = np.clip(np.asarray(velocity, dtype=float), vehicle.velocity_bounds[:, 0],
                       vehicle.velocity_bounds[:, 1])
    return plan_trajectory(regions.regions, regions.graph, State(start, velocity), waypoints,
                           vehicle, method=Method.REGION_GRAPH, bounds=bounds, step=step)

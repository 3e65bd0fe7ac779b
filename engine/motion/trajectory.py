"""Trajectories through safe regions for a double integrator: a tour of targets, leg by leg.

Owns the timing of a tour (arrive inside each window, stay for the dwell, each leg's duration
grown until its problem is feasible), the shortest path over the region graph that picks a
leg's regions, the legs solved lately, the Trajectory type and trajectory.csv (engine.mapfigure
draws it). The leg problems themselves (the thesis' MILP, the convex problem) and the State and
Status they exchange are engine.motion.legs'. It computes no regions (engine.motion.iris does)
and reads no files.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import hashlib
import io
import math
import time
from collections import OrderedDict
from collections.abc import Hashable, Sequence
from dataclasses import dataclass
from pathlib import Path

import networkx as nx
import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon

from engine.files import write_atomic
from engine.motion.iris_region import SafeRegion
from engine.motion.legs import (ConvexLeg, LegSolution, State, Status, convex_part, goal_part,
                                milp_leg, target_piece)
from engine.motion.vehicles import Vehicle
from grammar.errors import GroundplanError


__all__ = [
    "TrajectoryInputError",
    "Method",
    "Waypoint",
    "LegReport",
    "Trajectory",
    "TrajectoryResult",
    "region_path",
    "milp_regions",
    "plan_trajectory",
    "write_csv",
]


class TrajectoryInputError(GroundplanError, ValueError):
    """A tour that cannot be posed: a window that closes before it opens, a negative dwell, no
    regions, bounds that do not fit a vehicle."""


class Method(enum.Enum):
    """Which formulation produced a trajectory."""

    MILP = "milp"
    REGION_GRAPH = "region-graph"


@dataclass(frozen=True)
class Waypoint:
    """One target of the tour: arrive inside ``target`` in [earliest, latest], stay ``dwell`` s.

    ``target`` is a convex polygon (an interest region); of a non-convex one only its largest
    convex piece is used, and a leg ends at least ``engine.motion.legs.GOAL_MARGIN`` inside it
    (less in a small piece: ``goal_part``). ``ready`` is the earliest time the leg to it may start (the window of
    its move's start event), ``after`` the least pause between the previous departure and it.
    """

    name: str
    target: Polygon
    earliest: float
    latest: float
    dwell: float = 0.0
    ready: float = 0.0
    after: float = 0.0


@dataclass(frozen=True)
class LegReport:
    """One leg's solve: the leg from the previous waypoint (or the start) to waypoint ``index``."""

    index: int
    name: str
    status: Status
    duration: float
    steps: int
    objective: float | None
    mip_gap: float | None
    seconds: float
    regions: tuple[int, ...]


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Samples of the vehicle's motion.

    ``accelerations[i]`` is held from ``times[i]`` to ``times[i + 1]`` (the last is zero);
    ``regions[i]`` is the safe region that holds the motion from sample i to i + 1 (and sample
    i itself). ``arrivals`` and ``departures`` are the times each waypoint is reached and left.
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    regions: np.ndarray
    arrivals: np.ndarray
    departures: np.ndarray
    method: Method


@dataclass(frozen=True)
class TrajectoryResult:
    """A solve's outcome: a trajectory, or the leg that cannot be flown in time and by how much.

    ``shortfall`` is the number of seconds the leg's window (or the mission's end) would have to
    grow by; ``message`` says it in words.
    """

    status: Status
    method: Method
    trajectory: Trajectory | None
    legs: tuple[LegReport, ...]
    message: str = ""
    infeasible_leg: int | None = None
    shortfall: float | None = None
    seconds: float = 0.0


# ---------------------------------------------------------------- the region path


def region_path(regions: Sequence[SafeRegion], graph: nx.Graph, start: np.ndarray,
                target: Polygon) -> tuple[list[int], list[float], float] | None:
    """The shortest way from ``start`` into ``target`` through the region graph.

    Its nodes are the Chebyshev centres of the regions' intersections (the graph's edges), the
    start and one point in each region's piece of the target; two of them are joined when one
    region holds both, so each straight hop is safe.

    Returns
    -------
    regions, lengths, total
        The ids of the regions crossed, the length of the hop in each, and the path's length;
        None when no region holds the start or no path reaches the target.
    """
    start = np.asarray(start, dtype=float)
    target = convex_part(target)
    hops = nx.DiGraph()
    members: dict[int, list[tuple[str, object]]] = {r.id: [] for r in regions}
    points: dict[object, np.ndarray] = {"start": start}
    for region in regions:
        if region.contains(start, tolerance=1e-7).all():
            members[region.id].append(("node", "start"))
        piece = target_piece(region, target)
        if piece is not None:
            goal = ("goal", region.id)
            points[goal] = piece[2]
            members[region.id].append(("node", goal))
    for i, j, data in graph.edges(data=True):
        key = ("edge", min(i, j), max(i, j))
        points[key] = data["centre"]
        members[i].append(("node", key))
        members[j].append(("node", key))
    for region_id, nodes in members.items():
        keys = [k for _, k in nodes]
        for a in keys:
            for b in keys:
                if a == b or b == "start" or (isinstance(a, tuple) and a[0] == "goal"):
                    continue
                length = float(np.linalg.norm(points[a] - points[b]))
                if not hops.has_edge(a, b) or hops.edges[a, b]["weight"] > length:
                    hops.add_edge(a, b, weight=length, region=region_id)
        for goal in [k for k in keys if isinstance(k, tuple) and k[0] == "goal"]:
            hops.add_edge(goal, "finish", weight=0.0, region=region_id)
    if "start" not in hops or "finish" not in hops:
        return None
    try:
        nodes = nx.dijkstra_path(hops, "start", "finish")
    except nx.NetworkXNoPath:
        return None
    sequence, lengths = [], []
    for a, b in zip(nodes[:-2], nodes[1:-1]):
        data = hops.edges[a, b]
        if sequence and sequence[-1] == data["region"]:
            lengths[-1] += data["weight"]
        else:
            sequence.append(data["region"])
            lengths.append(data["weight"])
    return sequence, lengths, float(sum(lengths))


def _min_time(length: float, vehicle: Vehicle) -> float:
    """Rest-to-rest time along a straight line at the slowest axis' limits (bang-coast-bang)."""
    speed = float(np.abs(vehicle.velocity_bounds).max(axis=1).min())
    accel = float(np.abs(vehicle.accel_bounds).max(axis=1).min())
    if length >= speed ** 2 / accel:
        return length / speed + speed / accel
    return 2 * math.sqrt(max(length, 0.0) / accel)


# ---------------------------------------------------------------- the tour


def milp_regions(regions: Sequence[SafeRegion], graph: nx.Graph, sequence: list[int],
                  limit: int) -> list[SafeRegion]:
    """The regions the MILP may use on a leg: the shortest path's, then their neighbours."""
    chosen = list(dict.fromkeys(sequence))
    for region_id in sequence:
        for neighbour in sorted(graph.neighbors(region_id)):
            if len(chosen) >= limit:
                break
            if neighbour not in chosen:
                chosen.append(neighbour)
    by_id = {r.id: r for r in regions}
    return [by_id[i] for i in chosen[:max(limit, len(sequence))]]


_STRETCH = 1.2


def _milp_duration(regions, graph, state, target, vehicle, bounds, duration, crossings, *,
                   step, time_limit, max_stretch) -> tuple[LegSolution, float, int, float]:
    """The MILP at growing durations (by 20%) until one is feasible."""
    solved = 0.0
    for _ in range(max_stretch + 1):
        steps = max(2 * crossings + 2, math.ceil(duration / step))
        dt = duration / steps
        solution = milp_leg(regions, graph, state, target, steps, dt, vehicle, bounds,
                            time_limit=time_limit)
        solved += solution.seconds
        if solution.status.solved or solution.status in (Status.NO_PATH, Status.TIMEOUT):
            break
        duration *= _STRETCH
    return (LegSolution(solution.status, solution.positions, solution.velocities,
                        solution.accelerations, solution.owners, solution.objective,
                        solution.mip_gap, solved), duration, steps, dt)


def _convex_duration(regions, sequence, lengths, state, target, vehicle, bounds, duration, *,
                     step, max_stretch, refine: int = 2) -> tuple[LegSolution, float, int, float]:
    """The shortest duration (to a few per cent) at which the leg's convex problem is feasible.

    Grows the duration by 20% until feasible, then bisects ``refine`` times between the last
    infeasible duration and the first feasible one; every solve re-uses one parametric problem
    (rebuilt only when the step would grow past 1.5 times the nominal one).
    """
    solved = 0.0

    def build(duration: float) -> ConvexLeg:
        steps = max(2 * len(sequence) + 2, math.ceil(duration / step))
        return ConvexLeg(regions, sequence, state, target, steps, vehicle, bounds)

    leg = build(duration)
    switches = leg.allocation(lengths)
    found, low = None, None
    for _ in range(max_stretch + 1):
        if duration / leg.steps > 1.5 * step:
            leg = build(duration)
            switches = leg.allocation(lengths)
        solution, switches = leg.best(duration, switches)
        solved += solution.seconds
        if solution.status.solved or solution.status is Status.NO_PATH:
            found = (solution, duration, leg, switches)
            break
        low = duration
        duration *= _STRETCH
    if found is None:
        return LegSolution(solution.status, seconds=solved), duration, leg.steps, duration / leg.steps
    solution, high, leg, switches = found
    if solution.status.solved and low is not None:
        for _ in range(refine):
            middle = (low + high) / 2
            trial, trial_switches = leg.best(middle, switches, budget=6)
            solved += trial.seconds
            if trial.status.solved:
                solution, high, switches = trial, middle, trial_switches
            else:
                low = middle
    return (LegSolution(solution.status, solution.positions, solution.velocities,
                        solution.accelerations, solution.owners, solution.objective, None,
                        solved), high, leg.steps, high / leg.steps)


def plan_trajectory(regions: Sequence[SafeRegion], graph: nx.Graph, start: State,
                    waypoints: Sequence[Waypoint], vehicle: Vehicle, *,
                    end_window: tuple[float, float] = (0.0, math.inf),
                    method: Method = Method.REGION_GRAPH, bounds=None, step: float = 0.5,
                    time_limit: float = 10.0, max_milp_regions: int = 10,
                    max_stretch: int = 14) -> TrajectoryResult:
    """A trajectory from ``start`` through every waypoint in order, inside the safe regions.

    Each leg ends at rest in its waypoint's target and the vehicle stays there for the dwell, so
    the legs are independent problems that meet at rest (solving them together would give the
    same optimum). A leg's duration starts from the shortest path's rest-to-rest time at the
    vehicle's limits and grows by 20% until its problem is feasible; the vehicle waits at the
    leg's start when the window opens later. Times start at 0 at ``start``.

    Parameters
    ----------
    regions, graph
        The safe regions and their region graph (engine.motion.iris).
    start
        The vehicle's state at time 0; it must be inside a region.
    waypoints
        The targets in visiting order, with their windows and dwells (seconds from the start).
    vehicle
        Its velocity and acceleration bounds, per axis.
    end_window
        [earliest, latest] for the end of the mission (the last departure).
    method
        REGION_GRAPH: a shortest path over the region graph then a convex problem per leg (any
        map size). MILP: thesis eq. 5.1/5.2, with the regions of the shortest path and their
        neighbours, at most ``max_milp_regions`` (short legs, few regions).
    bounds
        The map bounds (the MILP's big-M); by default the regions' bounding box.
    step
        The nominal time step in seconds; each leg's step is its duration over a whole number.
    time_limit
        HiGHS' time limit per MILP solve, in seconds.
    max_stretch
        How many times a leg's duration may grow by 20% before the leg is declared infeasible.

    Returns
    -------
    TrajectoryResult
        With status INFEASIBLE, ``infeasible_leg`` and ``shortfall`` when a window cannot be met;
        NO_PATH when the region graph does not reach a target.

    Raises
    ------
    TrajectoryInputError
        For a window that closes before it opens, a negative dwell, an empty target, no regions.
    """
    started = time.perf_counter()
    regions = list(regions)
    _validate(regions, waypoints, end_window, step)
    if bounds is None:
        corners = np.vstack([r.vertices for r in regions])
        bounds = (*corners.min(axis=0), *corners.max(axis=0))
    legs = _LegSolver(regions, graph, vehicle, bounds, method, step=step, time_limit=time_limit,
                      max_milp_regions=max_milp_regions, max_stretch=max_stretch)
    tour = _Tour(State(np.asarray(start.position, float), np.asarray(start.velocity, float)))
    failure = _fly(legs, tour, waypoints)
    end = max(tour.now, end_window[0])
    if failure is None:
        failure = _late_end(end, end_window, len(waypoints))
    if failure is not None:
        return TrajectoryResult(failure.status, method, None, tuple(tour.reports), failure.message,
                                failure.leg, failure.shortfall, time.perf_counter() - started)
    trajectory = tour.finish(end, regions, method)
    worst = (Status.FEASIBLE if any(r.status is Status.FEASIBLE for r in tour.reports)
             else Status.OPTIMAL)
    return TrajectoryResult(worst, method, trajectory, tuple(tour.reports),
                            f"{len(waypoints)} legs by {method.value}, {end:.1f} s",
                            seconds=time.perf_counter() - started)


@dataclass(frozen=True)
class _Failure:
    """Why a tour cannot be flown: the status, in words, the leg at fault and its shortfall."""

    status: Status
    message: str
    leg: int | None = None
    shortfall: float | None = None


def _fly(legs: _LegSolver, tour: _Tour, waypoints: Sequence[Waypoint]) -> _Failure | None:
    """Solve and fly each leg in turn, leaving each as early as its window and the pause after
    the previous departure allow; the first leg that cannot be flown in time stops the tour."""
    for index, waypoint in enumerate(waypoints):
        leg = legs.solve(index, waypoint, tour.state)
        if leg is None:
            return _Failure(Status.NO_PATH, f"leg {index + 1} to {waypoint.name}: no chain of "
                                            f"safe regions joins {_where(tour.state.position)} "
                                            f"to its target", index)
        tour.reports.append(leg.report)
        if not leg.solution.status.solved:
            return _Failure(leg.solution.status,
                            f"leg {index + 1} to {waypoint.name}: no trajectory within "
                            f"{leg.duration:.1f} s ({leg.solution.status.value})", index)
        leave = max(tour.now + waypoint.after, waypoint.ready, waypoint.earliest - leg.duration)
        arrive = leave + leg.duration
        if arrive > waypoint.latest + 1e-9:
            short = arrive - waypoint.latest
            return _Failure(Status.INFEASIBLE,
                            f"leg {index + 1} to {waypoint.name} needs {leg.duration:.1f} s from "
                            f"t = {tour.now:.1f} s: it arrives at {arrive:.1f} s, {short:.1f} s "
                            f"after its window [{waypoint.earliest:g}, {waypoint.latest:g}] "
                            f"closes", index, short)
        tour.fly(leg, leave, arrive, waypoint.dwell)
    return None


def _late_end(end: float, end_window: tuple[float, float], legs: int) -> _Failure | None:
    """The failure of a tour that ends at ``end``, after the mission's latest end."""
    if end <= end_window[1] + 1e-9:
        return None
    short = end - end_window[1]
    return _Failure(Status.INFEASIBLE, f"the tour ends at {end:.1f} s, {short:.1f} s after the "
                                       f"mission's latest end {end_window[1]:g} s",
                    legs - 1 if legs else None, short)


@dataclass(frozen=True)
class _Leg:
    """One leg solved at the duration its problem first became feasible (or the last tried)."""

    solution: LegSolution
    duration: float
    steps: int
    dt: float
    report: LegReport


_SOLVED_LEGS: OrderedDict[Hashable, _Leg | None] = OrderedDict()
"""The convex legs solved lately, least recently used first. A leg's problem depends only on
what its key holds and Clarabel answers one problem the same way each time, so a mission's
advice, which flies the same legs under other deadlines, and a console that runs a mission
again solve each leg once. (The MILP's answer depends on its time limit: it is not kept.)"""

_SOLVED_LEGS_KEPT = 512


@dataclass(frozen=True)
class _LegSolver:
    """Each leg's region path, its least duration and the formulation's problem at it."""

    regions: list[SafeRegion]
    graph: nx.Graph
    vehicle: Vehicle
    bounds: tuple
    method: Method
    step: float
    time_limit: float
    max_milp_regions: int
    max_stretch: int

    @functools.cached_property
    def cover(self) -> Polygon | MultiPolygon:
        """Where the safe regions reach."""
        return shapely.union_all([r.polygon for r in self.regions])

    @functools.cached_property
    def problem_key(self) -> bytes:
        """A digest of everything a leg's problem reads besides its start and target: the
        regions, the graph's edges, the vehicle, the bounds and the method's settings."""
        digest = hashlib.sha256()
        for region in self.regions:
            digest.update(f"{region.id}:".encode())
            digest.update(np.ascontiguousarray(region.A, dtype=float).tobytes())
            digest.update(np.ascontiguousarray(region.b, dtype=float).tobytes())
        digest.update(repr(sorted(tuple(sorted(map(int, edge))) for edge in self.graph.edges))
                      .encode())
        for limits in (self.vehicle.accel_bounds, self.vehicle.velocity_bounds):
            digest.update(np.ascontiguousarray(limits, dtype=float).tobytes())
        digest.update(repr((tuple(map(float, self.bounds)), self.method, float(self.step),
                            self.max_stretch)).encode())
        return digest.digest()

    def solve(self, index: int, waypoint: Waypoint, state: State) -> _Leg | None:
        """The leg from ``state`` into ``waypoint``'s target; None when no region path joins
        them. A convex leg solved before from the same state into the same target is taken
        from _SOLVED_LEGS."""
        if self.method is not Method.REGION_GRAPH:
            return self._solve(index, waypoint, state)
        key = (self.problem_key, waypoint.target.wkb, np.asarray(state.position, float).tobytes(),
               np.asarray(state.velocity, float).tobytes())
        if key in _SOLVED_LEGS:
            _SOLVED_LEGS.move_to_end(key)
            leg = _SOLVED_LEGS[key]
            return None if leg is None else dataclasses.replace(
                leg, report=dataclasses.replace(leg.report, index=index, name=waypoint.name))
        leg = self._solve(index, waypoint, state)
        _SOLVED_LEGS[key] = leg
        if len(_SOLVED_LEGS) > _SOLVED_LEGS_KEPT:
            _SOLVED_LEGS.popitem(last=False)
        return leg

    def _solve(self, index: int, waypoint: Waypoint, state: State) -> _Leg | None:
        # The leg ends deep inside the part of the target the safe regions cover, not on its
        # edge: the vehicle that stops near the goal, or drifts while it works there, stays
        # inside.
        covered = waypoint.target.intersection(self.cover)
        target = goal_part(covered if covered.area > 1e-9 else waypoint.target)
        found = region_path(self.regions, self.graph, state.position, target)
        if found is None:
            return None
        sequence, lengths, total = found
        duration = max(_min_time(total, self.vehicle), self.step)
        if self.method is Method.MILP:
            solution, duration, steps, dt = _milp_duration(
                milp_regions(self.regions, self.graph, sequence, self.max_milp_regions),
                self.graph, state, target, self.vehicle, self.bounds, duration,
                len(sequence), step=self.step, time_limit=self.time_limit,
                max_stretch=self.max_stretch)
        else:
            solution, duration, steps, dt = _convex_duration(
                self.regions, sequence, lengths, state, target, self.vehicle,
                self.bounds, duration, step=self.step, max_stretch=self.max_stretch)
        report = LegReport(index, waypoint.name, solution.status, duration, steps,
                           solution.objective, solution.mip_gap, solution.seconds,
                           tuple(dict.fromkeys(int(o) for o in solution.owners))
                           if solution.owners is not None else tuple(sequence))
        return _Leg(solution, duration, steps, dt, report)


class _Tour:
    """The samples of a tour as its legs are flown: each leg's, and a row at rest wherever the
    vehicle waits (before a leg whose window opens later, during a dwell, at the end)."""

    def __init__(self, state: State) -> None:
        self.state = state
        self.now = 0.0
        self.times: list[float] = []
        self.positions: list[np.ndarray] = []
        self.velocities: list[np.ndarray] = []
        self.accelerations: list[np.ndarray] = []
        self.owners: list[int] = []
        self.arrivals: list[float] = []
        self.departures: list[float] = []
        self.reports: list[LegReport] = []

    def rest(self, time: float, owner: int) -> None:
        self.times.append(time)
        self.positions.append(self.state.position)
        self.velocities.append(np.zeros(2))
        self.accelerations.append(np.zeros(2))
        self.owners.append(int(owner))

    def fly(self, leg: _Leg, leave: float, arrive: float, dwell: float) -> None:
        """Wait until ``leave``, fly ``leg`` to arrive at ``arrive``, stay ``dwell`` seconds."""
        solution = leg.solution
        if leave > self.now:   # wait where the leg starts, at rest
            self.rest(self.now, solution.owners[0])
        leg_times = leave + np.arange(leg.steps + 1) * leg.dt
        self.times.extend(leg_times[:-1])
        self.positions.extend(solution.positions[:-1])
        self.velocities.extend(solution.velocities[:-1])
        self.accelerations.extend(solution.accelerations)
        self.owners.extend(int(o) for o in solution.owners)
        self.arrivals.append(arrive)
        self.now = arrive + dwell
        self.departures.append(self.now)
        self.state = State(solution.positions[-1], np.zeros(2))
        if self.now > arrive:   # a dwell too short to move the clock adds no row
            self.rest(arrive, solution.owners[-1])

    def finish(self, end: float, regions: Sequence[SafeRegion], method: Method) -> Trajectory:
        """The trajectory, at rest from the last departure until ``end``."""
        last_owner = self.owners[-1] if self.owners else next(
            (r.id for r in regions if r.contains(self.state.position, 1e-7).all()), regions[0].id)
        self.rest(end, last_owner)
        return Trajectory(np.asarray(self.times, float), np.asarray(self.positions, float),
                          np.asarray(self.velocities, float),
                          np.asarray(self.accelerations, float), np.asarray(self.owners, int),
                          np.asarray(self.arrivals, float), np.asarray(self.departures, float),
                          method)


def _validate(regions: list[SafeRegion], waypoints: Sequence[Waypoint],
              end_window: tuple[float, float], step: float) -> None:
    if not regions:
        raise TrajectoryInputError("there are no safe regions to plan in; compute a cover first")
    if not step > 0:
        raise TrajectoryInputError(f"the time step must be positive, not {step!r}")
    for k, waypoint in enumerate(waypoints):
        where = f"waypoint {k + 1} ({waypoint.name})"
        if not waypoint.earliest <= waypoint.latest:
            raise TrajectoryInputError(f"{where}: its window [{waypoint.earliest:g}, "
                                       f"{waypoint.latest:g}] closes before it opens")
        if not waypoint.dwell >= 0:
            raise TrajectoryInputError(f"{where}: the dwell must not be negative, "
                                       f"not {waypoint.dwell:g} s")
        if waypoint.target.is_empty or waypoint.target.area <= 0:
            raise TrajectoryInputError(f"{where}: its target has no area")
    if not end_window[0] <= end_window[1]:
        raise TrajectoryInputError(f"the mission's end window [{end_window[0]:g}, "
                                   f"{end_window[1]:g}] closes before it opens")


def _where(point: np.ndarray) -> str:
    return f"({point[0]:.2f}, {point[1]:.2f})"


# ---------------------------------------------------------------- output


def write_csv(trajectory: Trajectory, path: Path) -> Path:
    """Write ``trajectory.csv``: ``t,x,y,vx,vy,ax,ay,region``, one row per sample (atomic)."""
    buffer = io.StringIO()
    buffer.write("t,x,y,vx,vy,ax,ay,region\n")
    for t, (x, y), (vx, vy), (ax, ay), region in zip(
            trajectory.times, trajectory.positions, trajectory.velocities,
            trajectory.accelerations, trajectory.regions):
        buffer.write(f"{t:.4f},{x:.4f},{y:.4f},{vx:.4f},{vy:.4f},{ax:.4f},{ay:.4f},{region}\n")
    return write_atomic(Path(path), buffer.getvalue().encode())


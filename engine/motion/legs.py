"""One leg of a trajectory as an optimisation problem, for a double integrator in safe regions.

Owns the two leg formulations: the thesis' mixed-integer program (ownership and transition
binaries of eq. 5.1/5.2, HiGHS) and the convex problem through a fixed sequence of regions
(parametric, Clarabel), with the State, Status and LegSolution they exchange. It plans no tour
and chooses no durations (engine.motion.trajectory does), and reads or writes no files.
"""

from __future__ import annotations

import enum
import os
import sys
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import cvxpy as cp
import networkx as nx
import numpy as np
import shapely
import shapely.ops
from shapely.geometry import Polygon

from engine.motion.geometry import ccw_vertices
from engine.motion.iris_region import SafeRegion, chebyshev_ball, halfspaces
from engine.motion.vehicles import Vehicle

__all__ = [
    "Status",
    "State",
    "LegSolution",
    "ConvexLeg",
    "convex_leg",
    "milp_leg",
    "convex_part",
    "GOAL_MARGIN",
    "goal_part",
    "target_piece",
]

def _silence_highs_banner() -> None:
    """Construct HiGHS once with the process' stdout pointed at /dev/null.

    HiGHS prints its banner on the first construction in a process, whatever its options, and
    cvxpy constructs one before it passes ``output_flag``; on stdout it would corrupt a command's
    JSON. Done once, at import, before any console owns the terminal.
    """
    try:
        import highspy
    except ImportError:
        return
    sys.stdout.flush()
    saved, null = os.dup(1), os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    try:
        highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(null)
        os.close(saved)


_silence_highs_banner()

class Status(enum.Enum):
    """How a solve ended. FEASIBLE: the time limit stopped the MILP with a solution in hand."""

    OPTIMAL = "optimal"
    FEASIBLE = "feasible"
    INFEASIBLE = "infeasible"
    NO_PATH = "no path"
    TIMEOUT = "timeout"

    @property
    def solved(self) -> bool:
        """Whether there is a trajectory to use (optimal, or the best found in the time limit)."""
        return self in (Status.OPTIMAL, Status.FEASIBLE)


@dataclass(frozen=True)
class State:
    """A position and a velocity, (x, y) in metres and m/s."""

    position: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))


@dataclass(frozen=True)
class LegSolution:
    """One leg's solve: samples every ``dt`` from the leg's start, with the owner of each step."""

    status: Status
    positions: np.ndarray | None = None
    velocities: np.ndarray | None = None
    accelerations: np.ndarray | None = None
    owners: np.ndarray | None = None
    objective: float | None = None
    mip_gap: float | None = None
    seconds: float = 0.0


# ---------------------------------------------------------------- geometry


def convex_part(polygon: Polygon) -> Polygon:
    """The polygon itself when convex, else its largest constrained-Delaunay triangle."""
    hull = polygon.convex_hull
    if hull.area - polygon.area <= 1e-9 * max(hull.area, 1.0):
        return hull
    triangles = shapely.constrained_delaunay_triangles(polygon)
    return max(triangles.geoms, key=lambda t: t.area)


# How far inside its target (m) a leg ends, at most: a vehicle that stops a little short of its
# goal, or drifts while it works there, is still inside the target.
GOAL_MARGIN = 0.3


def _pieces(area, least: float = 1e-9) -> list[Polygon]:
    return [p for p in getattr(area, "geoms", [area])
            if isinstance(p, Polygon) and p.area > least]


def goal_part(target, margin: float = GOAL_MARGIN) -> Polygon:
    """Where a leg into ``target`` (a polygon or several) may end: the convex part
    (``convex_part``) of its largest piece shrunk by ``margin``, so that every point of it is
    that far inside ``target``. A target too small for that margin is shrunk by half its
    inscribed radius instead (its pole of inaccessibility, ``shapely.ops.polylabel``, stays
    inside)."""
    pieces = _pieces(target.buffer(-margin, join_style="mitre"), 1e-6)
    if pieces:
        return convex_part(max(pieces, key=lambda p: p.area))
    convex = convex_part(max(_pieces(target), key=lambda p: p.area))
    centre = shapely.ops.polylabel(convex, tolerance=1e-3)
    inner = convex.buffer(-centre.distance(convex.exterior) / 2, join_style="mitre")
    return inner if isinstance(inner, Polygon) and inner.area > 1e-9 else convex


def target_piece(region: SafeRegion, target: Polygon
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``region`` ∩ ``target`` as A, b and a point inside, or None when they hardly meet."""
    overlap = region.polygon.intersection(target)
    if not isinstance(overlap, Polygon) or overlap.area <= 1e-9:
        return None
    A, b = halfspaces(ccw_vertices(overlap))
    centre, radius = chebyshev_ball(A, b)
    return (A, b, centre) if radius > 1e-6 else None


# ---------------------------------------------------------------- the leg problems


def _dynamics(steps: int, dt, half, square, start: State, vehicle: Vehicle, bounds
              ) -> tuple[cp.Variable, cp.Variable, cp.Variable, cp.Expression, list]:
    """Positions, velocities, accelerations and each step's middle Bezier point of a double
    integrator from ``start`` to rest, inside the vehicle's bounds and the map's.

    ``dt``, ``half`` and ``square`` are the step, half of it and half its square: numbers, or
    cvxpy Parameters when one problem is solved at several durations.
    """
    x = cp.Variable((steps + 1, 2))
    v = cp.Variable((steps + 1, 2))
    a = cp.Variable((steps, 2))
    control = x[:-1] + v[:-1] * half
    low_v, high_v = vehicle.velocity_bounds[:, 0], vehicle.velocity_bounds[:, 1]
    low_a, high_a = vehicle.accel_bounds[:, 0], vehicle.accel_bounds[:, 1]
    constraints = [
        x[1:] == x[:-1] + v[:-1] * dt + a * square,
        v[1:] == v[:-1] + a * dt,
        x[0] == np.asarray(start.position, float), v[0] == np.asarray(start.velocity, float),
        v[-1] == 0,
        v >= low_v[None], v <= high_v[None], a >= low_a[None], a <= high_a[None],
    ]
    x0, y0, x1, y1 = bounds
    for points in (x, control):   # inside the map, so that the big-M of every row is valid
        constraints += [points[:, 0] >= x0, points[:, 0] <= x1,
                        points[:, 1] >= y0, points[:, 1] <= y1]
    return x, v, a, control, constraints


def _status(problem: cp.Problem) -> Status:
    if problem.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        return Status.OPTIMAL
    if problem.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        return Status.INFEASIBLE
    if problem.status == cp.USER_LIMIT and problem.value is not None and np.isfinite(problem.value):
        return Status.FEASIBLE
    return Status.TIMEOUT


_CONVEX_SOLVER = cp.CLARABEL


class ConvexLeg:
    """One leg through a fixed sequence of regions, as one parametric convex problem (an LP).

    Each step's parabola (both samples and its middle Bézier point) is kept in the region that
    owns the step; steps are owned in order, region after region, so two consecutive regions
    meet at a sample in their intersection. The last sample is in the target, at rest. The
    objective is the total absolute acceleration times dt. The problem is built once; the step
    length and the ownership of the steps are parameters, so trying another duration or moving
    the switch from one region to the next is a re-solve, not a rebuild.

    Parameters
    ----------
    regions, sequence
        The safe regions and the ids of those the leg crosses, in order.
    start, target
        The state the leg starts in and the polygon it ends in.
    steps
        The number of steps, at least one per region of the sequence.
    vehicle
        Its velocity and acceleration bounds.
    bounds
        The map bounds: a step outside its owner is held only to these (a per-row big-M).
    """

    def __init__(self, regions: Sequence[SafeRegion], sequence: Sequence[int], start: State,
                 target: Polygon, steps: int, vehicle: Vehicle, bounds) -> None:
        by_id = {r.id: r for r in regions}
        self.sequence = [int(i) for i in sequence]
        self.steps = steps
        if steps < len(self.sequence):
            raise ValueError(f"{steps} steps cannot cross {len(self.sequence)} regions")
        self.piece = target_piece(by_id[self.sequence[-1]], convex_part(target))
        self.dt = cp.Parameter(nonneg=True, value=1.0)
        self.half = cp.Parameter(nonneg=True, value=0.5)
        self.square = cp.Parameter(nonneg=True, value=0.5)
        self.own = cp.Parameter((len(self.sequence), steps), nonneg=True)
        x, v, a, control, constraints = _dynamics(steps, self.dt, self.half, self.square, start,
                                                  vehicle, bounds)
        for j, region_id in enumerate(self.sequence):
            region = by_id[region_id]
            slack = cp.multiply(1 - self.own[j][:, None], _big_m(region.A, region.b, bounds)[None])
            for points in (x[:-1], control, x[1:]):
                constraints.append(points @ region.A.T <= region.b[None] + slack)
        if self.piece is not None:
            constraints.append(self.piece[0] @ x[-1] <= self.piece[1])
        self.x, self.v, self.a = x, v, a
        self.problem = cp.Problem(cp.Minimize(self.dt * cp.sum(cp.abs(a))), constraints)

    def _owners(self, switches: Sequence[int]) -> np.ndarray:
        edges = np.concatenate([[0], switches, [self.steps]]).astype(int)
        return np.repeat(np.arange(len(self.sequence)), np.diff(edges))

    def solve(self, duration: float, switches: Sequence[int]) -> LegSolution:
        """Solve for a leg of ``duration`` seconds whose j-th region owns the steps from
        ``switches[j - 1]`` to ``switches[j]`` (the first from 0, the last to the end)."""
        started = time.perf_counter()
        if self.piece is None:
            return LegSolution(Status.NO_PATH, seconds=time.perf_counter() - started)
        dt = duration / self.steps
        self.dt.value, self.half.value, self.square.value = dt, dt / 2, dt * dt / 2
        index = self._owners(switches)
        own = np.zeros((len(self.sequence), self.steps))
        own[index, np.arange(self.steps)] = 1.0
        self.own.value = own
        try:
            self.problem.solve(solver=_CONVEX_SOLVER)
        except cp.SolverError:
            return LegSolution(Status.INFEASIBLE, seconds=time.perf_counter() - started)
        status = _status(self.problem)
        if not status.solved:
            return LegSolution(status, seconds=time.perf_counter() - started)
        return LegSolution(status, self.x.value, self.v.value, self.a.value,
                           np.asarray(self.sequence)[index], float(self.problem.value), None,
                           time.perf_counter() - started)

    def allocation(self, lengths: Sequence[float]) -> list[int]:
        """Switches that share the steps out in proportion to the path's length in each region."""
        weights = np.asarray(lengths, dtype=float) + 1e-3
        share = np.maximum(1, np.floor(weights / weights.sum() * self.steps)).astype(int)
        while share.sum() > self.steps:
            share[np.argmax(share)] -= 1
        while share.sum() < self.steps:
            share[np.argmax(weights / share)] += 1
        return np.cumsum(share)[:-1].tolist()

    def best(self, duration: float, switches: Sequence[int], budget: int = 24
             ) -> tuple[LegSolution, list[int]]:
        """Solve, then move each switch a step earlier or later while that lowers the objective
        (or makes an infeasible leg feasible), within ``budget`` solves."""
        switches = list(switches)
        best = self.solve(duration, switches)
        solves = 1
        improved = True
        while improved and solves < budget:
            improved = False
            for q in range(len(switches)):
                for delta in (1, -1):
                    trial = list(switches)
                    trial[q] += delta
                    edges = [0, *trial, self.steps]
                    if any(b <= a for a, b in zip(edges, edges[1:])) or solves >= budget:
                        continue
                    solution = self.solve(duration, trial)
                    solves += 1
                    if solution.status.solved and (not best.status.solved
                                                   or solution.objective < best.objective - 1e-6):
                        best, switches, improved = solution, trial, True
                        break
        return best, switches


def convex_leg(regions: Sequence[SafeRegion], sequence: Sequence[int], lengths: Sequence[float],
               start: State, target: Polygon, steps: int, dt: float, vehicle: Vehicle, bounds
               ) -> LegSolution:
    """One leg through ``sequence`` in ``steps`` steps of ``dt``: ConvexLeg with the switches
    placed by path length, then improved by moving them (see ConvexLeg.best)."""
    if steps < len(sequence):
        return LegSolution(Status.INFEASIBLE)
    leg = ConvexLeg(regions, sequence, start, target, steps, vehicle, bounds)
    return leg.best(steps * dt, leg.allocation(lengths))[0]


def _big_m(A: np.ndarray, b: np.ndarray, bounds) -> np.ndarray:
    """Per row, the most ``a . x - b`` can be anywhere in the map bounds: a tight big-M."""
    x0, y0, x1, y1 = bounds
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    return np.maximum((corners @ A.T).max(axis=0) - b, 0.0)


def milp_leg(regions: Sequence[SafeRegion], graph: nx.Graph, start: State, target: Polygon,
             steps: int, dt: float, vehicle: Vehicle, bounds, *, corner_rule: bool = True,
             time_limit: float = 10.0) -> LegSolution:
    """One leg as the thesis' mixed-integer program, solved by HiGHS.

    Ownership binaries ``p[n, i]``: sample i is in region n, exactly one owner per sample (eq.
    5.1, big-M per row from the map bounds). With ``corner_rule`` (the default), transition
    binaries ``c[e, i]`` for each directed region-graph edge e = (j, h): a sample owned by j
    followed by one owned by h must lie in their intersection (eq. 5.2), the owner may change only
    along an edge, and the step's middle Bézier point lies in the next owner too, so the whole
    parabola between the samples stays in one region. Without it, only eq. 5.1 holds: the samples
    are safe but the motion between them may cut a corner (thesis figure 5.1).
    """
    started = time.perf_counter()
    regions = list(regions)
    count = len(regions)
    index = {r.id: k for k, r in enumerate(regions)}
    x, v, a, control, constraints = _dynamics(steps, dt, dt / 2, dt ** 2 / 2, start, vehicle,
                                              bounds)
    p = cp.Variable((count, steps + 1), boolean=True)
    constraints.append(cp.sum(p, axis=0) == 1)
    for n, region in enumerate(regions):
        big = _big_m(region.A, region.b, bounds)
        constraints.append(x @ region.A.T <= region.b[None] + cp.multiply(
            1 - p[n][:, None], big[None]))
    if corner_rule:
        directed = [(index[i], index[j]) for i, j in graph.edges if i in index and j in index]
        directed += [(h, j) for j, h in directed]
        if directed:
            c = cp.Variable((len(directed), steps), boolean=True)
            entering = {h: [] for h in range(count)}
            for e, (j, h) in enumerate(directed):
                data = graph.edges[regions[j].id, regions[h].id]
                big = _big_m(data["A"], data["b"], bounds)
                constraints += [
                    c[e] >= p[j, :-1] + p[h, 1:] - 1, c[e] <= p[j, :-1], c[e] <= p[h, 1:],
                    x[:-1] @ data["A"].T <= data["b"][None] + cp.multiply(
                        1 - c[e][:, None], big[None]),
                ]
                entering[h].append(e)
            for h in range(count):
                incoming = cp.sum(c[entering[h]], axis=0) if entering[h] else 0
                constraints.append(p[h, 1:] <= p[h, :-1] + incoming)
        else:
            constraints.append(p[:, 1:] == p[:, :-1])
        for n, region in enumerate(regions):
            big = _big_m(region.A, region.b, bounds)
            constraints.append(control @ region.A.T <= region.b[None] + cp.multiply(
                1 - p[n, 1:][:, None], big[None]))
    convex = convex_part(target)
    target_A, target_b = halfspaces(ccw_vertices(convex))
    constraints.append(target_A @ x[-1] <= target_b)
    problem = cp.Problem(cp.Minimize(cp.sum(cp.abs(a)) * dt), constraints)
    try:
        with warnings.catch_warnings():   # the inaccurate-solution warning: the status says it
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=cp.HIGHS, time_limit=float(time_limit), output_flag=False)
    except cp.SolverError:
        return LegSolution(Status.TIMEOUT, seconds=time.perf_counter() - started)
    status = _status(problem)
    info = problem.solver_stats.extra_stats
    gap = getattr(info, "mip_gap", None)
    gap = float(gap) if gap is not None and np.isfinite(gap) else None
    # Stopped by the time limit, cvxpy may call it optimal (inaccurate); HiGHS knows better:
    # primal_solution_status 2 is a feasible solution in hand.
    if status.solved and getattr(info, "primal_solution_status", 2) != 2:
        status = Status.TIMEOUT
    elif status is Status.OPTIMAL and gap is not None and gap > 1e-3:
        status = Status.FEASIBLE
    if not status.solved:
        return LegSolution(status, mip_gap=gap, seconds=time.perf_counter() - started)
    owner_rows = np.argmax(p.value, axis=0)
    ids = np.array([regions[k].id for k in owner_rows])
    # The step from sample i to i + 1 is held by the owner of i + 1 (eq. 5.2 puts sample i there).
    owners = ids[1:] if corner_rule else ids[:-1]
    return LegSolution(status, x.value, v.value, a.value, owners, float(problem.value), gap,
                       time.perf_counter() - started)

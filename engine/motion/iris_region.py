"""One IRIS region in 2D (Deits and Tedrake, 2014): the separating hyperplanes, the largest
inscribed ellipse, and the polytope helpers they share (half-planes, obstacle segments).

Owns SafeRegion, SeedError, iris_region and the exact small solvers it rests on (the inscribed
ellipse, the Chebyshev disc), and drawing regions onto a given matplotlib Axes. It takes numpy
arrays and shapely geometry already in configuration space; it knows nothing of covers, region
graphs, scene graphs or files (engine.motion.iris covers free space with these regions).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, HalfspaceIntersection
from shapely.geometry import Point, Polygon

from grammar.errors import GroundplanError

from engine.motion.geometry import polygons

__all__ = [
    "Bounds",
    "SeedError",
    "SafeRegion",
    "obstacle_edges",
    "halfspaces",
    "chebyshev_ball",
    "inscribed_ellipse",
    "iris_region",
    "draw_regions",
]

Bounds = tuple[float, float, float, float]


class SeedError(GroundplanError, ValueError):
    """A seed that IRIS cannot grow a region from: outside the bounds or not in free space."""


@dataclass(frozen=True, eq=False)
class SafeRegion:
    """One convex obstacle-free polygon, ``{x : A x <= b}``.

    Attributes
    ----------
    id
        The region's index in its cover.
    A, b
        m x 2 and m: one row per edge, each row of A a unit outward normal.
    vertices
        k x 2, counter-clockwise, the same polygon as A and b.
    area
        Square metres.
    seed
        The point it was grown from.
    C, d
        The largest inscribed ellipse ``{C u + d : |u| <= 1}`` (C symmetric positive definite).
    """

    id: int
    A: np.ndarray
    b: np.ndarray
    vertices: np.ndarray
    area: float
    seed: np.ndarray
    C: np.ndarray
    d: np.ndarray

    @property
    def polygon(self) -> Polygon:
        """The region as a shapely polygon."""
        return Polygon(self.vertices)

    def contains(self, points: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
        """Which of the n x 2 ``points`` satisfy every row of A x <= b (to ``tolerance``)."""
        points = np.atleast_2d(np.asarray(points, dtype=float))
        return (points @ self.A.T <= self.b + tolerance).all(axis=1)


# ---------------------------------------------------------------- geometry helpers


def obstacle_edges(geometry) -> np.ndarray:
    """Every boundary segment of a (Multi)Polygon or a sequence of polygons: an E x 2 x 2 array.

    >>> obstacle_edges(shapely.box(0, 0, 1, 2)).shape
    (4, 2, 2)
    """
    if isinstance(geometry, (list, tuple)):
        parts = [p for g in geometry for p in polygons(g, min_area=0.0)]
    else:
        parts = polygons(geometry, min_area=0.0)
    chunks = []
    for polygon in parts:
        for ring in (polygon.exterior, *polygon.interiors):
            coordinates = np.asarray(ring.coords, dtype=float)[:, :2]
            chunks.append(np.stack([coordinates[:-1], coordinates[1:]], axis=1))
    return np.concatenate(chunks) if chunks else np.zeros((0, 2, 2))


def halfspaces(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The irredundant ``A x <= b`` of a convex polygon given by its counter-clockwise vertices.

    >>> A, b = halfspaces(np.array([[0, 0], [2, 0], [2, 1], [0, 1]], float))
    >>> (A.round(6) + 0.0).tolist(), b.round(6).tolist()
    ([[0.0, -1.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]], [0.0, 2.0, 1.0, 0.0])
    """
    vertices = np.asarray(vertices, dtype=float)
    edges = np.roll(vertices, -1, axis=0) - vertices
    normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
    lengths = np.linalg.norm(normals, axis=1)
    keep = lengths > 1e-12
    normals = normals[keep] / lengths[keep, None]
    return normals, np.einsum("ij,ij->i", normals, vertices[keep])


def _bounds_rows(bounds: Bounds) -> tuple[np.ndarray, np.ndarray]:
    x0, y0, x1, y1 = bounds
    return (np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]),
            np.array([x1, -x0, y1, -y0], dtype=float))


def _vertices(A: np.ndarray, b: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """The counter-clockwise vertices of the bounded polygon ``A x <= b`` around ``inside``."""
    stacked = np.hstack([A, -b[:, None]])
    corners = HalfspaceIntersection(stacked, inside).intersections
    hull = ConvexHull(corners)   # in 2D, hull.vertices are already counter-clockwise
    return corners[hull.vertices]


_EXACT_ROWS = 24
"""Up to this many rows the Chebyshev disc is found by enumerating vertices (2024 triples at
most); beyond it, by HiGHS."""


def chebyshev_ball(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
    """The centre and radius of the largest disc inside ``A x <= b``.

    The linear program ``max r  s.t.  a_i . c + |a_i| r <= b_i`` has three unknowns, so for a
    polygon of a few dozen edges its optimum is found exactly by enumeration: every three rows
    give a candidate vertex, the best feasible one whose three rows certify optimality (the
    objective is a non-negative combination of them) is the answer. That is a few dozen
    microseconds where a general LP solver's set-up alone takes milliseconds; larger or
    degenerate inputs go to HiGHS. The radius is negative when the polytope is empty.

    >>> centre, radius = chebyshev_ball(*halfspaces(np.array([[0, 0], [4, 0], [4, 2], [0, 2]], float)))
    >>> round(radius, 6), round(float(centre[1]), 6)
    (1.0, 1.0)
    """
    A = np.asarray(A, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1)
    rows = np.hstack([A, np.linalg.norm(A, axis=1)[:, None]])
    if 3 <= len(A) <= _EXACT_ROWS:
        found = _enumerated_ball(rows, b)
        if found is not None:
            return found
    result = linprog(c=[0.0, 0.0, -1.0], A_ub=rows, b_ub=b,
                     bounds=[(None, None), (None, None), (None, None)], method="highs")
    if result.status != 0:
        return np.zeros(2), -math.inf
    return result.x[:2], float(result.x[2])


def _triples(m: int) -> np.ndarray:
    return np.array(list(itertools.combinations(range(m), 3)), dtype=int).reshape(-1, 3)


_TRIPLES = [_triples(m) for m in range(_EXACT_ROWS + 1)]


def _enumerated_ball(rows: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The LP's optimal vertex by enumeration, or None when no vertex is certified optimal."""
    triples = _TRIPLES[len(rows)]
    systems = rows[triples]                                    # k x 3 x 3
    regular = np.abs(np.linalg.det(systems)) > 1e-12
    if not regular.any():
        return None
    systems, triples = systems[regular], triples[regular]
    vertices = np.linalg.solve(systems, b[triples][..., None])[..., 0]           # k x 3
    tolerance = 1e-9 * (1.0 + np.abs(b))
    feasible = (vertices @ rows.T <= b + tolerance).all(axis=1)
    # Optimal when (0, 0, 1) is a non-negative combination of the vertex's three rows.
    objective = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (len(systems), 3))
    multipliers = np.linalg.solve(np.transpose(systems, (0, 2, 1)), objective[..., None])[..., 0]
    optimal = feasible & (multipliers >= -1e-9).all(axis=1)
    if not optimal.any():
        return None
    best = vertices[np.flatnonzero(optimal)[np.argmax(vertices[optimal, 2])]]
    return best[:2].copy(), float(best[2])


# ---------------------------------------------------------------- the inscribed ellipse


def inscribed_ellipse(A: np.ndarray, b: np.ndarray, C: np.ndarray, d: np.ndarray, *,
                      gap: float = 1e-5) -> tuple[np.ndarray, np.ndarray]:
    """The maximum-area ellipse ``{C u + d : |u| <= 1}`` inside ``{x : A x <= b}``.

    Solves ``max log det C  s.t.  |C a_i| + a_i . d <= b_i`` with a barrier method and Newton
    steps on its five unknowns (C symmetric: c11, c12, c22; d), vectorised over the rows: the same
    problem as a log-det cone program, two orders of magnitude faster than building one for
    cvxpy in a loop. The Hessian of each row's barrier is a sum of two rank-one terms (the norm's
    curvature lies along the direction normal to ``C a_i``), so a Newton step is two small
    matrix products.

    Parameters
    ----------
    A, b
        The polygon, m x 2 and m; it must be bounded.
    C, d
        A strictly feasible start: an ellipse strictly inside the polygon.
    gap
        Stop when the duality gap of log det C is below this.

    Returns
    -------
    C, d
        The optimum to within ``gap`` in log det.

    Examples
    --------
    >>> A, b = halfspaces(np.array([[0, 0], [4, 0], [4, 2], [0, 2]], float))
    >>> C, d = inscribed_ellipse(A, b, 0.1 * np.eye(2), np.array([1.0, 1.0]))
    >>> np.round(C, 4).tolist(), np.round(d, 4).tolist()
    ([[2.0, 0.0], [0.0, 1.0]], [2.0, 1.0])
    """
    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float)
    m = len(A)
    barrier = _EllipseBarrier(A, b)
    x = np.array([C[0, 0], C[0, 1], C[1, 1], d[0], d[1]], dtype=float)
    # Starting the central path at a duality gap of one (not m) saves a centring stage.
    t = float(m)
    while True:
        x = barrier.centre(x, t)
        if m / t < gap:
            break
        t *= 50.0
    return np.array([[x[0], x[1]], [x[1], x[2]]]), x[3:].copy()


class _EllipseBarrier:
    """The inscribed-ellipse problem's barrier ``-t log det C - sum_i log s_i`` in the five
    unknowns x = (c11, c12, c22, d1, d2), where ``s_i = b_i - a_i . d - |C a_i|`` is row i's
    slack, and its damped Newton centring."""

    def __init__(self, A: np.ndarray, b: np.ndarray) -> None:
        self.a1, self.a2 = A[:, 0].copy(), A[:, 1].copy()
        self.b = b
        self.zeros = np.zeros(len(A))

    def rows(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Each row's slack, ``C a_i`` (two components) and its norm."""
        a1, a2 = self.a1, self.a2
        g1 = x[0] * a1 + x[1] * a2            # C a_i
        g2 = x[1] * a1 + x[2] * a2
        norm = np.hypot(g1, g2)
        return self.b - x[3] * a1 - x[4] * a2 - norm, g1, g2, norm

    def value(self, x: np.ndarray, t: float) -> float:
        det = x[0] * x[2] - x[1] * x[1]
        if det <= 0 or x[0] <= 0:
            return math.inf
        s = self.rows(x)[0]
        if s.min() <= 0:
            return math.inf
        return -t * math.log(det) - float(np.log(s).sum())

    def newton(self, x: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The Newton step at ``x`` and the barrier's gradient there."""
        a1, a2, zeros = self.a1, self.a2, self.zeros
        s, g1, g2, norm = self.rows(x)
        u1, u2 = g1 / norm, g2 / norm
        # The gradient of s_i in (c11, c12, c22, d1, d2), and the curvature direction of
        # |C a_i| in c: its Hessian is w w^T / |C a_i| with w = M_i^T (-u2, u1).
        grad_s = np.stack([-u1 * a1, -(u1 * a2 + u2 * a1), -u2 * a2, -a1, -a2], axis=1)
        bend = np.stack([-u2 * a1, u1 * a1 - u2 * a2, u1 * a2, zeros, zeros], axis=1)
        scaled = grad_s / s[:, None]
        curved = bend / np.sqrt(norm * s)[:, None]
        gradient = -scaled.sum(axis=0)
        hessian = scaled.T @ scaled + curved.T @ curved
        det = x[0] * x[2] - x[1] * x[1]
        grad_det = np.array([x[2], -2 * x[1], x[0]])
        gradient[:3] -= t * grad_det / det
        hessian[:3, :3] += t * (np.outer(grad_det, grad_det) / det ** 2 - _HESS_DET / det)
        try:
            return -np.linalg.solve(hessian, gradient), gradient
        except np.linalg.LinAlgError:
            return -gradient, gradient

    def centre(self, x: np.ndarray, t: float) -> np.ndarray:
        """The barrier's minimiser for ``t``, from ``x``: at most 50 damped Newton steps, with
        a backtracking line search."""
        for _ in range(50):
            step, gradient = self.newton(x, t)
            decrement = float(-gradient @ step)
            if decrement / 2 <= 1e-9:
                break
            current = self.value(x, t)
            length = 1.0
            while self.value(x + length * step, t) > current - 0.25 * length * decrement:
                length *= 0.5
                if length < 1e-12:
                    break
            if length < 1e-12:
                break
            x = x + length * step
        return x


_HESS_DET = np.array([[0.0, 0.0, 1.0], [0.0, -2.0, 0.0], [1.0, 0.0, 0.0]])


# ---------------------------------------------------------------- IRIS


_TOUCHING = 1e-9
"""How far beyond a half-plane (relative, in the ellipse's unit-ball coordinates) a point may lie
and still count as on it: a segment that only touches the polygon built so far still meets it."""


def _separating_halfspaces(edges: np.ndarray, C: np.ndarray, d: np.ndarray,
                           box_A: np.ndarray, box_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """IRIS' separating-hyperplane step over every obstacle segment at once.

    In the ellipse's unit-ball coordinates ``u = C^-1 (x - d)`` the segments are taken in order
    of their distance to the ellipse (the exact nearest point of each segment, not of its
    vertices). A segment that still meets the closed polygon built so far (the bounds and the
    half-planes already chosen) gives the half-plane tangent to the grown ellipse at its nearest
    point; one that no longer meets it is skipped. Each segment keeps the interval of its
    parameter inside that polygon, clipped by every new half-plane, so the test is exact and
    vectorised.

    This is Drake's exclusion rule (``Iris`` in geometry/optimization/iris.cc). It differs from
    Deits and Tedrake's (drop a segment whose vertices all lie on or beyond one new hyperplane)
    in two ways: a segment cut off only by several half-planes together, or by the bounds, is
    skipped here; a segment that only touches the polygon is not. The second matters on the
    polygonised round obstacles of a configuration space: the tangent at a segment's inner
    nearest point contains the segment, so its neighbours touch the polygon at the shared
    vertices and get tangents of their own there. The paper's rule drops them and leads IRIS to
    another local optimum (office seed (10.0, 8.2): 15.6 m2 where Drake reaches 22.1).
    """
    if not len(edges):
        return np.zeros((0, 2)), np.zeros(0)
    inverse = np.linalg.inv(C)
    p = (edges[:, 0] - d) @ inverse.T
    u = (edges[:, 1] - d) @ inverse.T - p
    nearest = _nearest_on_segments(p, u)
    distance = np.linalg.norm(nearest, axis=1)
    order = np.argsort(distance, kind="stable")
    p, u, nearest, distance = p[order], u[order], nearest[order], distance[order]
    if distance[0] <= 1e-12:
        raise SeedError("an obstacle touches the seed's ellipse; the seed is not in free space")

    low, high = np.zeros(len(p)), np.ones(len(p))

    def clip(first: int, normal: np.ndarray, offset: float) -> None:
        """Shrink the inside intervals of segments ``first:`` to ``normal . x <= offset``."""
        rest = slice(first, None)
        excess = p[rest] @ normal - offset - _TOUCHING * (1.0 + abs(offset))
        slope = u[rest] @ normal
        with np.errstate(invalid="ignore", divide="ignore"):
            limit = -excess / slope
        low[rest] = np.where(slope < 0, np.maximum(low[rest], limit), low[rest])
        high[rest] = np.where(slope > 0, np.minimum(high[rest], limit), high[rest])
        high[rest] = np.where((slope == 0) & (excess > 0), -1.0, high[rest])

    # The bounds in ball coordinates: a . (C u + d) <= b, each row scaled to a unit normal.
    ball_box = box_A @ C
    scale = np.linalg.norm(ball_box, axis=1)
    for normal, offset in zip(ball_box / scale[:, None], (box_b - box_A @ d) / scale):
        clip(0, normal, offset)

    normals, offsets = [], []
    first = 0
    while True:
        meeting = np.flatnonzero(low[first:] <= high[first:])
        if not len(meeting):
            break
        i = first + meeting[0]
        normal = nearest[i] / distance[i]
        normals.append(normal)
        offsets.append(distance[i])
        first = i + 1
        clip(first, normal, distance[i])
    if not normals:
        return np.zeros((0, 2)), np.zeros(0)
    ball_normals = np.array(normals)
    # n . C^-1 (x - d) <= r  is  (C^-T n) . x <= r + (C^-T n) . d, then scaled to a unit normal.
    A = ball_normals @ inverse
    b = np.array(offsets) + A @ d
    scale = np.linalg.norm(A, axis=1)
    return A / scale[:, None], b / scale


def iris_region(obstacles, seed: np.ndarray, bounds: Bounds, *, region_id: int = 0,
                tolerance: float = 1e-3, absolute_tolerance: float = 2e-2,
                max_iterations: int = 100, initial_radius: float = 1e-2) -> SafeRegion:
    """Grow one convex obstacle-free region around ``seed`` with IRIS.

    Alternates the separating-hyperplane step (vectorised over every obstacle segment) and the
    maximum-area inscribed ellipse. The stopping rule is Drake's ``Iris`` with its default
    ``IrisOptions``: stop when one round grows the ellipse's area by at most
    ``absolute_tolerance`` square metres or by at most ``tolerance`` of itself, or after
    ``max_iterations`` rounds; the region is the polygon whose ellipse triggered the stop.

    Parameters
    ----------
    obstacles
        An E x 2 x 2 array of obstacle boundary segments (see obstacle_edges), or shapely
        (Multi)Polygons, in configuration space. Excluding every boundary segment of an
        obstacle excludes the obstacle, since the region is convex and its seed is outside.
    seed
        (x, y), in free space and inside ``bounds``.
    bounds
        (xmin, ymin, xmax, ymax): the region never leaves this box.
    region_id
        The id the region gets.
    tolerance, absolute_tolerance, max_iterations
        The stopping rule: Drake's ``relative_termination_threshold`` (1e-3),
        ``termination_threshold`` (2e-2 m2) and ``iteration_limit`` (100).
    initial_radius
        The first ellipse is a disc this size, or smaller near an obstacle.

    Returns
    -------
    SafeRegion

    Raises
    ------
    SeedError
        When the seed is outside the bounds, inside an obstacle or on its boundary.

    Examples
    --------
    >>> walls = shapely.box(0, 0, 10, 10).difference(shapely.box(1, 1, 9, 9))
    >>> region = iris_region([walls], np.array([5.0, 5.0]), (0, 0, 10, 10))
    >>> round(region.area, 6), len(region.vertices)
    (64.0, 4)
    """
    seed = np.asarray(seed, dtype=float).reshape(2)
    x0, y0, x1, y1 = bounds
    if not (x0 < seed[0] < x1 and y0 < seed[1] < y1):
        raise SeedError(f"the seed ({seed[0]:.3f}, {seed[1]:.3f}) is outside the map bounds "
                        f"{tuple(round(v, 3) for v in bounds)}")
    edges = _segments(obstacles, seed)
    box_A, box_b = _bounds_rows(bounds)
    clearance = float((box_b - box_A @ seed).min())
    if len(edges):
        p, q = edges[:, 0] - seed, edges[:, 1] - seed
        nearest = _nearest_on_segments(p, q - p)
        clearance = min(clearance, float(np.linalg.norm(nearest, axis=1).min()))
    if clearance <= 1e-9:
        raise SeedError(f"the seed ({seed[0]:.3f}, {seed[1]:.3f}) lies on an obstacle's boundary")
    C = np.eye(2) * min(initial_radius, clearance / 2)
    A, b, C, d = _grow(edges, seed, box_A, box_b, C, tolerance=tolerance,
                       absolute_tolerance=absolute_tolerance, max_iterations=max_iterations)
    vertices = _vertices(A, b, d)
    A, b = halfspaces(vertices)
    return SafeRegion(region_id, A, b, vertices, float(Polygon(vertices).area), seed, C, d)


def _segments(obstacles, seed: np.ndarray) -> np.ndarray:
    """iris_region's obstacles as E x 2 x 2 segments; SeedError when a polygon covers ``seed``."""
    if isinstance(obstacles, np.ndarray):
        return obstacles.reshape(-1, 2, 2).astype(float, copy=False)
    parts = [p for g in (obstacles if isinstance(obstacles, (list, tuple)) else [obstacles])
             for p in polygons(g, min_area=0.0)]
    point = Point(seed)
    if any(p.covers(point) for p in parts):
        raise SeedError(f"the seed ({seed[0]:.3f}, {seed[1]:.3f}) is inside an obstacle; "
                        f"seeds must be in free space")
    return obstacle_edges(parts)


def _grow(edges: np.ndarray, seed: np.ndarray, box_A: np.ndarray, box_b: np.ndarray,
          C: np.ndarray, *, tolerance: float, absolute_tolerance: float, max_iterations: int
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """IRIS' rounds from the disc ``C`` at ``seed``: the last polygon ``A x <= b`` that holds the
    seed, and its inscribed ellipse ``C``, ``d`` (see iris_region for the stopping rule)."""
    d = seed.copy()
    area = math.pi * np.linalg.det(C)
    A = b = None
    for iteration in range(1, max_iterations + 1):
        obstacle_A, obstacle_b = _separating_halfspaces(edges, C, d, box_A, box_b)
        next_A = np.vstack([box_A, obstacle_A])
        next_b = np.concatenate([box_b, obstacle_b])
        # As the ellipse moves away from the seed, a new half-plane may cut the seed off; the
        # region must hold its seed (the cover relies on it), so the last polygon that did is kept.
        if A is not None and (next_A @ seed > next_b + 1e-9).any():
            break
        A, b = next_A, next_b
        # The last ellipse lies in the new polygon (its hyperplanes are tangent to it grown by
        # a factor >= 1), so shrunk a little it is a strictly feasible start.
        C, d = inscribed_ellipse(A, b, 0.95 * C, d)
        grown = math.pi * np.linalg.det(C)
        if (iteration == max_iterations or grown - area <= absolute_tolerance
                or (grown - area) / area <= tolerance):
            break
        area = grown
    return A, b, C, d


def _nearest_on_segments(p: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The point of each segment ``p + t u`` (t in [0, 1]) nearest the origin: n x 2."""
    length2 = np.einsum("ij,ij->i", u, u)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(length2 > 0, -np.einsum("ij,ij->i", p, u) / length2, 0.0)
    return p + np.clip(t, 0.0, 1.0)[:, None] * u


def draw_regions(axes, regions: Sequence[SafeRegion], *, colour: str = "#1f77b4",
                 alpha: float = 0.25) -> list:
    """Fill each region on a matplotlib ``axes`` in blue, like the thesis' figure 6.1 and A.2;
    overlaps show darker. Returns the patches added."""
    from matplotlib.patches import Polygon as Patch

    patches = []
    for region in regions:
        patch = Patch(region.vertices, closed=True, facecolor=colour, edgecolor=colour,
                      alpha=alpha, linewidth=0.6)
        axes.add_patch(patch)
        patches.append(patch)
    return patches

"""Convex safe regions in a vehicle's configuration space: IRIS, the cover, the region graph.

Owns the SafeRegion and RegionCover types, IRIS in 2D (Deits and Tedrake, 2014), the greedy cover
of reachable free space, the region graph (Marcucci et al.'s graph of convex sets, one edge per
usable overlap), the regions JSON document (docs/formats.md) and its on-disk cache. It takes
shapely geometry and numpy arrays already in configuration space (obstacles dilated by the
vehicle's radius); it knows nothing of scene graphs, vehicles files or missions.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import networkx as nx
import numpy as np
import shapely
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, HalfspaceIntersection
from shapely.geometry import MultiPolygon, Point, Polygon

from engine.files import write_atomic
from grammar.errors import GroundplanError

__all__ = [
    "SeedError",
    "SafeRegion",
    "RegionCover",
    "obstacle_edges",
    "inscribed_ellipse",
    "iris_region",
    "cover",
    "region_graph",
    "unreachable_targets",
    "halfspaces",
    "chebyshev_ball",
    "to_json",
    "cover_from_json",
    "cover_key",
    "cached_cover",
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


@dataclass(frozen=True, eq=False)
class RegionCover:
    """Safe regions covering a share of the reachable free space.

    ``covered_fraction`` is the covered share of ``reachable_area`` (the free space connected to
    at least one seed); ``seconds`` the wall time the cover took to compute (not to load).
    """

    regions: tuple[SafeRegion, ...]
    covered_fraction: float
    reachable_area: float
    seconds: float
    bounds: Bounds


# ---------------------------------------------------------------- geometry helpers


def _polygons(geometry) -> list[Polygon]:
    if geometry is None or geometry.is_empty:
        return []
    if isinstance(geometry, Polygon):
        return [geometry]
    return [g for g in getattr(geometry, "geoms", []) if isinstance(g, Polygon) and not g.is_empty]


def obstacle_edges(geometry) -> np.ndarray:
    """Every boundary segment of a (Multi)Polygon or a sequence of polygons: an E x 2 x 2 array.

    >>> obstacle_edges(shapely.box(0, 0, 1, 2)).shape
    (4, 2, 2)
    """
    if isinstance(geometry, (list, tuple)):
        polygons = [p for g in geometry for p in _polygons(g)]
    else:
        polygons = _polygons(geometry)
    chunks = []
    for polygon in polygons:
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


def _ccw_vertices(polygon: Polygon) -> np.ndarray:
    ring = shapely.geometry.polygon.orient(polygon, 1.0).exterior
    return np.asarray(ring.coords, dtype=float)[:-1, :2]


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


def chebyshev_ball(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
    """The centre and radius of the largest disc inside ``A x <= b`` (rows of A of unit length).

    The radius is negative when the polytope is empty.

    >>> centre, radius = chebyshev_ball(*halfspaces(np.array([[0, 0], [4, 0], [4, 2], [0, 2]], float)))
    >>> round(radius, 6)
    1.0
    """
    norms = np.linalg.norm(A, axis=1)
    result = linprog(c=[0.0, 0.0, -1.0], A_ub=np.hstack([A, norms[:, None]]), b_ub=b,
                     bounds=[(None, None), (None, None), (None, None)], method="highs")
    if result.status != 0:
        return np.zeros(2), -math.inf
    return result.x[:2], float(result.x[2])


# ---------------------------------------------------------------- the inscribed ellipse


def inscribed_ellipse(A: np.ndarray, b: np.ndarray, C: np.ndarray, d: np.ndarray, *,
                      gap: float = 1e-5) -> tuple[np.ndarray, np.ndarray]:
    """The maximum-area ellipse ``{C u + d : |u| <= 1}`` inside ``{x : A x <= b}``.

    Solves ``max log det C  s.t.  |C a_i| + a_i . d <= b_i`` with a barrier method and Newton
    steps on its five unknowns (C symmetric: c11, c12, c22; d), vectorised over the rows: the same
    problem as a log-det cone program, two orders of magnitude faster than building one for
    cvxpy in a loop.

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
    a1, a2 = A[:, 0], A[:, 1]
    zeros = np.zeros(m)
    # g_i = C a_i = M_i c with c = (c11, c12, c22): M_i = [[a1, a2, 0], [0, a1, a2]].
    M = np.stack([np.stack([a1, a2, zeros], axis=1), np.stack([zeros, a1, a2], axis=1)], axis=1)
    x = np.array([C[0, 0], C[0, 1], C[1, 1], d[0], d[1]], dtype=float)
    hess_det = np.array([[0.0, 0.0, 1.0], [0.0, -2.0, 0.0], [1.0, 0.0, 0.0]])

    def slack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        g = np.einsum("mij,j->mi", M, x[:3])
        norm = np.linalg.norm(g, axis=1)
        det = x[0] * x[2] - x[1] ** 2
        return b - A @ x[3:] - norm, g, norm, det

    def value(x: np.ndarray, t: float) -> float:
        s, _, _, det = slack(x)
        if det <= 0 or x[0] <= 0 or (s <= 0).any():
            return math.inf
        return -t * math.log(det) - float(np.log(s).sum())

    t = 1.0
    while True:
        for _ in range(60):
            s, g, norm, det = slack(x)
            grad_det = np.array([x[2], -2 * x[1], x[0]])
            # The gradient and Hessian of f = -t log det C - sum log s_i.
            unit = g / norm[:, None]
            ds_dc = -np.einsum("mij,mi->mj", M, unit)                 # m x 3
            grad_s = np.hstack([ds_dc, -A])                           # m x 5
            curvature = (np.eye(2)[None] - unit[:, :, None] * unit[:, None, :]) / norm[:, None, None]
            hess_norm = np.einsum("mki,mkl,mlj->mij", M, curvature, M)  # m x 3 x 3
            gradient = -(grad_s / s[:, None]).sum(axis=0)
            hessian = np.einsum("mi,mj->ij", grad_s / s[:, None], grad_s / s[:, None])
            hessian[:3, :3] += (hess_norm / s[:, None, None]).sum(axis=0)
            gradient[:3] += -t * grad_det / det
            hessian[:3, :3] += t * (np.outer(grad_det, grad_det) / det ** 2 - hess_det / det)
            try:
                step = -np.linalg.solve(hessian, gradient)
            except np.linalg.LinAlgError:
                step = -gradient
            decrement = float(-gradient @ step)
            if decrement / 2 <= 1e-9:
                break
            current = value(x, t)
            length = 1.0
            while value(x + length * step, t) > current - 0.25 * length * decrement:
                length *= 0.5
                if length < 1e-12:
                    break
            if length < 1e-12:
                break
            x = x + length * step
        if m / t < gap:
            break
        t *= 50.0
    return np.array([[x[0], x[1]], [x[1], x[2]]]), x[3:].copy()


# ---------------------------------------------------------------- IRIS


def _separating_halfspaces(edges: np.ndarray, C: np.ndarray, d: np.ndarray
                           ) -> tuple[np.ndarray, np.ndarray]:
    """IRIS' separating-hyperplane step over every obstacle segment at once.

    In the ellipse's unit-ball coordinates ``u = C^-1 (x - d)`` the nearest segment gives the
    tangent half-plane through its nearest point; every segment wholly beyond that half-plane is
    dropped, and the nearest of those left gives the next, until none is left.
    """
    if not len(edges):
        return np.zeros((0, 2)), np.zeros(0)
    inverse = np.linalg.inv(C)
    p = (edges[:, 0] - d) @ inverse.T
    q = (edges[:, 1] - d) @ inverse.T
    u = q - p
    length2 = np.einsum("ij,ij->i", u, u)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(length2 > 0, -np.einsum("ij,ij->i", p, u) / length2, 0.0)
    nearest = p + np.clip(t, 0.0, 1.0)[:, None] * u
    distance = np.linalg.norm(nearest, axis=1)
    order = np.argsort(distance, kind="stable")
    p, q, nearest, distance = p[order], q[order], nearest[order], distance[order]
    if distance[0] <= 1e-12:
        raise SeedError("an obstacle touches the seed's ellipse; the seed is not in free space")

    normals, offsets = [], []
    alive = np.ones(len(p), dtype=bool)
    first = 0
    while True:
        remaining = np.flatnonzero(alive[first:])
        if not len(remaining):
            break
        i = first + remaining[0]
        normal = nearest[i] / distance[i]
        normals.append(normal)
        offsets.append(distance[i])
        first = i + 1
        rest = slice(first, None)
        beyond = (p[rest] @ normal >= distance[i] - 1e-12) & (q[rest] @ normal >= distance[i] - 1e-12)
        alive[rest] &= ~beyond
    ball_normals = np.array(normals)
    # n . C^-1 (x - d) <= r  is  (C^-T n) . x <= r + (C^-T n) . d, then scaled to a unit normal.
    A = ball_normals @ inverse
    b = np.array(offsets) + A @ d
    scale = np.linalg.norm(A, axis=1)
    return A / scale[:, None], b / scale


def iris_region(obstacles, seed: np.ndarray, bounds: Bounds, *, region_id: int = 0,
                tolerance: float = 1e-2, max_iterations: int = 20,
                initial_radius: float = 1e-2) -> SafeRegion:
    """Grow one convex obstacle-free region around ``seed`` with IRIS.

    Alternates the separating-hyperplane step (vectorised over every obstacle segment) and the
    maximum-area inscribed ellipse, until the ellipse's area grows by less than ``tolerance``
    (relative) in one round.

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
    tolerance, max_iterations
        The stopping rule.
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
    if isinstance(obstacles, np.ndarray):
        edges = obstacles.reshape(-1, 2, 2).astype(float, copy=False)
    else:
        polygons = [p for g in (obstacles if isinstance(obstacles, (list, tuple)) else [obstacles])
                    for p in _polygons(g)]
        point = Point(seed)
        if any(p.covers(point) for p in polygons):
            raise SeedError(f"the seed ({seed[0]:.3f}, {seed[1]:.3f}) is inside an obstacle; "
                            f"seeds must be in free space")
        edges = obstacle_edges(polygons)
    box_A, box_b = _bounds_rows(bounds)

    clearance = float((box_b - box_A @ seed).min())
    if len(edges):
        p, q = edges[:, 0] - seed, edges[:, 1] - seed
        u = q - p
        length2 = np.einsum("ij,ij->i", u, u)
        with np.errstate(invalid="ignore", divide="ignore"):
            t = np.where(length2 > 0, -np.einsum("ij,ij->i", p, u) / length2, 0.0)
        clearance = min(clearance, float(np.linalg.norm(
            p + np.clip(t, 0, 1)[:, None] * u, axis=1).min()))
    if clearance <= 1e-9:
        raise SeedError(f"the seed ({seed[0]:.3f}, {seed[1]:.3f}) lies on an obstacle's boundary")
    C = np.eye(2) * min(initial_radius, clearance / 2)
    d = seed.copy()

    area = math.pi * np.linalg.det(C)
    A = b = None
    for _ in range(max_iterations):
        obstacle_A, obstacle_b = _separating_halfspaces(edges, C, d)
        next_A = np.vstack([obstacle_A, box_A])
        next_b = np.concatenate([obstacle_b, box_b])
        # As the ellipse moves away from the seed, a new half-plane may cut the seed off; the
        # region must hold its seed (the cover relies on it), so the last polygon that did is kept.
        if A is not None and (next_A @ seed > next_b + 1e-9).any():
            break
        A, b = next_A, next_b
        # The last ellipse lies in the new polygon (its hyperplanes are tangent to it grown by
        # a factor >= 1), so shrunk a little it is a strictly feasible start.
        C, d = inscribed_ellipse(A, b, 0.95 * C, d)
        grown = math.pi * np.linalg.det(C)
        if (grown - area) / area < tolerance:
            break
        area = grown
    vertices = _vertices(A, b, d)
    A, b = halfspaces(vertices)
    return SafeRegion(region_id, A, b, vertices, float(Polygon(vertices).area), seed, C, d)


# ---------------------------------------------------------------- the cover


def _reachable(free, seeds: np.ndarray) -> Polygon | MultiPolygon:
    parts = _polygons(free)
    points = shapely.points(np.atleast_2d(seeds))
    kept = [p for p in parts if shapely.contains(p, points).any()]
    return shapely.union_all(kept) if kept else Polygon()


def cover(free, seeds: np.ndarray, bounds: Bounds, *, origin: np.ndarray | None = None,
          target_fraction: float = 0.95, max_regions: int = 200, min_clearance: float = 0.05,
          min_radius: float = 0.05, tolerance: float = 1e-2) -> RegionCover:
    """Cover the reachable free space with IRIS regions, greedily, until ``target_fraction``.

    The obstacles IRIS avoids are the boundary segments of ``free`` itself (the building minus
    the dilated obstacles), so every region lies in free space. The reachable free space is the
    part of ``free`` that holds ``origin`` (the vehicle's start), or without one the union of the
    parts that hold a seed. Seeds are tried first, the one farthest from
    what is already covered or blocked each time; when none is left in the uncovered space, the
    next seed is the centre of the largest disc in the largest uncovered piece. Then, where the
    regions fall apart into pieces the region graph does not join, regions are added between them
    (seeded nearest both sides) until it is connected.

    Parameters
    ----------
    free
        The configuration space's free part, a shapely (Multi)Polygon.
    seeds
        n x 2 candidate seeds, e.g. the scene graph's places; those outside ``free`` are ignored.
    bounds
        The map bounds (xmin, ymin, xmax, ymax).
    origin
        Where the vehicle starts: only the free space connected to it is covered.
    target_fraction
        Stop once this share of the reachable free area is covered.
    max_regions
        Stop after this many regions whatever the coverage.
    min_clearance
        Uncovered pieces narrower than a disc of this radius are not worth a region.
    min_radius
        The region graph's threshold (see region_graph), for the connecting step.
    tolerance
        IRIS' stopping rule (see iris_region).

    Returns
    -------
    RegionCover

    Raises
    ------
    SeedError
        When no seed lies in free space, or ``origin`` does not.
    """
    started = time.perf_counter()
    seeds = np.atleast_2d(np.asarray(seeds, dtype=float)).reshape(-1, 2)
    if origin is not None:
        origin = np.asarray(origin, dtype=float).reshape(2)
        reachable = _reachable(free, origin)
        if reachable.area <= 0:
            raise SeedError(f"the start ({origin[0]:.3f}, {origin[1]:.3f}) is not in free space: "
                            f"the vehicle is inside or against an obstacle")
        seeds = np.vstack([origin, seeds])
    else:
        reachable = _reachable(free, seeds)
    total = reachable.area
    if total <= 0:
        raise SeedError(f"none of the {len(seeds)} seeds lies in free space: nothing is reachable")
    edges = obstacle_edges(free)
    candidates = seeds[shapely.contains(reachable, shapely.points(seeds))]
    uncovered = reachable
    regions: list[SafeRegion] = []
    while len(regions) < max_regions and 1 - uncovered.area / total < target_fraction:
        seed = None
        if len(candidates):
            clearance = shapely.distance(shapely.points(candidates), uncovered.boundary)
            inside = shapely.contains(uncovered, shapely.points(candidates))
            clearance = np.where(inside, clearance, -1.0)
            best = int(np.argmax(clearance))
            if clearance[best] >= min_clearance:
                seed = candidates[best]
            candidates = candidates[clearance >= min_clearance]
        if seed is None:
            largest = max(_polygons(uncovered), key=lambda p: p.area)
            circle = shapely.maximum_inscribed_circle(largest, min_clearance / 10)
            centre, rim = np.asarray(circle.coords)
            if np.linalg.norm(rim - centre) < min_clearance:
                break
            seed = centre
        try:
            region = iris_region(edges, seed, bounds, region_id=len(regions), tolerance=tolerance)
        except SeedError:
            candidates = candidates[np.linalg.norm(candidates - seed, axis=1) > 1e-9]
            continue
        regions.append(region)
        # A difference can leave stray lines and points (a GeometryCollection); only area counts.
        uncovered = uncovered.difference(region.polygon)
        if not isinstance(uncovered, (Polygon, MultiPolygon)):
            uncovered = MultiPolygon(_polygons(uncovered))
        if uncovered.is_empty:
            break
    regions += _connect(regions, edges, reachable, seeds, bounds, max_regions - len(regions),
                        min_radius=min_radius, min_clearance=min_clearance, tolerance=tolerance)
    uncovered = reachable.difference(shapely.union_all([r.polygon for r in regions]))
    return RegionCover(tuple(regions), float(1 - uncovered.area / total), float(total),
                       time.perf_counter() - started, tuple(float(v) for v in bounds))


def _connect(regions: list[SafeRegion], edges: np.ndarray, reachable, seeds: np.ndarray,
             bounds: Bounds, budget: int, *, min_radius: float, min_clearance: float,
             tolerance: float, attempts: int = 3) -> list[SafeRegion]:
    """Regions that join the region graph's components, where a cover by area left gaps.

    Each round takes a component apart from the first region's and grows a region from the free
    point (a seed, or the middle of the gap) nearest both sides; a component that ``attempts``
    regions did not join (a pocket behind a passage narrower than the overlap threshold) is left.
    """
    added: list[SafeRegion] = []
    tried = np.zeros((0, 2))
    failures: dict[int, int] = {}
    while budget > len(added):
        everything = regions + added
        graph = region_graph(everything, min_radius=min_radius)
        components = sorted(nx.connected_components(graph), key=min)
        apart = [c for c in components[1:] if failures.get(min(c), 0) < attempts]
        if not apart:
            break
        target = max(apart, key=lambda c: sum(everything[i].area for i in c))
        main = shapely.union_all([everything[i].polygon for c in components if c is not target
                                  for i in c])
        side = shapely.union_all([everything[i].polygon for i in target])
        middle = np.asarray(shapely.shortest_line(main, side).coords).mean(axis=0)
        candidates = np.vstack([middle, seeds])
        points = shapely.points(candidates)
        usable = shapely.contains(reachable, points) & (
            shapely.distance(points, reachable.boundary) >= min_clearance)
        if len(tried):
            usable &= (np.linalg.norm(candidates[:, None] - tried[None], axis=2) > 1e-9).all(axis=1)
        failures[min(target)] = failures.get(min(target), 0) + 1
        if not usable.any():
            continue
        score = shapely.distance(points, main) + shapely.distance(points, side)
        seed = candidates[np.flatnonzero(usable)[np.argmin(score[usable])]]
        tried = np.vstack([tried, seed])
        try:
            added.append(iris_region(edges, seed, bounds, region_id=len(everything),
                                     tolerance=tolerance))
        except SeedError:
            continue
    return added


# ---------------------------------------------------------------- the region graph


def region_graph(regions: Sequence[SafeRegion], *, min_radius: float = 0.05) -> nx.Graph:
    """The graph of convex sets: one node per region, one edge per usable overlap.

    Two regions are joined when their intersection holds a disc of radius above ``min_radius``
    (its Chebyshev radius): a narrower overlap is no place to change regions in.

    Returns
    -------
    networkx.Graph
        Node ``i`` is ``regions[i].id`` with attribute ``region``; edge ``(i, j)`` carries the
        intersection polytope ``A``, ``b``, its counter-clockwise ``vertices``, and ``centre`` and
        ``radius`` of its Chebyshev disc.

    Examples
    --------
    >>> left = iris_region(np.zeros((0, 2, 2)), np.array([1.0, 1.0]), (0, 0, 3, 2))
    >>> right = iris_region(np.zeros((0, 2, 2)), np.array([3.0, 1.0]), (2, 0, 5, 2))
    >>> right = SafeRegion(1, right.A, right.b, right.vertices, right.area, right.seed, right.C, right.d)
    >>> graph = region_graph([left, right])
    >>> sorted(graph.edges), round(graph.edges[0, 1]["radius"], 6)
    ([(0, 1)], 0.5)
    """
    graph = nx.Graph()
    for region in regions:
        graph.add_node(region.id, region=region)
    polygons = [r.polygon for r in regions]
    tree = shapely.STRtree(polygons)
    left, right = tree.query(polygons, predicate="intersects")
    for i, j in zip(left.tolist(), right.tolist()):
        if i >= j:
            continue
        overlap = polygons[i].intersection(polygons[j])
        if not isinstance(overlap, Polygon) or overlap.area <= 0:
            continue
        vertices = _ccw_vertices(overlap)
        A, b = halfspaces(vertices)
        centre, radius = chebyshev_ball(A, b)
        if radius > min_radius:
            graph.add_edge(regions[i].id, regions[j].id, A=A, b=b, vertices=vertices,
                           centre=centre, radius=radius)
    return graph


def unreachable_targets(regions: Sequence[SafeRegion], targets: Sequence[Polygon], *,
                        min_area: float = 1e-4) -> tuple[int, ...]:
    """The indices of the ``targets`` (interest regions) that no safe region meets in at least
    ``min_area`` square metres: nowhere to stand in them safely.

    >>> square = iris_region(np.zeros((0, 2, 2)), np.array([1.0, 1.0]), (0, 0, 2, 2))
    >>> unreachable_targets([square], [shapely.box(1, 1, 3, 3), shapely.box(5, 5, 6, 6)])
    (1,)
    """
    if not regions:
        return tuple(range(len(targets)))
    tree = shapely.STRtree([r.polygon for r in regions])
    polygons = tree.geometries
    missing = []
    for index, target in enumerate(targets):
        near = tree.query(target, predicate="intersects")
        if not any(polygons[k].intersection(target).area >= min_area for k in near):
            missing.append(index)
    return tuple(missing)


# ---------------------------------------------------------------- the document and the cache


def to_json(cover: RegionCover, graph: nx.Graph | None = None, *, digits: int | None = 6) -> dict:
    """The regions document (docs/formats.md): regions, edges, covered_fraction, seconds.

    ``graph`` defaults to region_graph(cover.regions); ``digits`` rounds every number (None keeps
    full precision, as the cache does).
    """
    graph = region_graph(cover.regions) if graph is None else graph

    def _array(values) -> list | float:
        values = np.asarray(values, dtype=float)
        return (values if digits is None else np.round(values, digits)).tolist()

    return {
        "regions": [{"id": r.id, "A": _array(r.A), "b": _array(r.b),
                     "vertices": _array(r.vertices), "area": _array(r.area),
                     "seed": _array(r.seed), "ellipse": {"C": _array(r.C), "d": _array(r.d)}}
                    for r in cover.regions],
        "edges": [{"regions": [int(i), int(j)], "A": _array(data["A"]), "b": _array(data["b"]),
                   "vertices": _array(data["vertices"]), "radius": _array(data["radius"])}
                  for i, j, data in sorted(graph.edges(data=True))],
        "covered_fraction": _array(cover.covered_fraction),
        "reachable_area": _array(cover.reachable_area),
        "bounds": _array(cover.bounds),
        "seconds": _array(cover.seconds),
    }


def cover_from_json(document: dict) -> RegionCover:
    """A RegionCover back from its regions document (the edges are recomputed by region_graph)."""
    regions = tuple(SafeRegion(int(r["id"]), np.array(r["A"], float).reshape(-1, 2),
                               np.array(r["b"], float), np.array(r["vertices"], float).reshape(-1, 2),
                               float(r["area"]), np.array(r["seed"], float),
                               np.array(r["ellipse"]["C"], float), np.array(r["ellipse"]["d"], float))
                    for r in document["regions"])
    return RegionCover(regions, float(document["covered_fraction"]),
                       float(document["reachable_area"]), float(document["seconds"]),
                       tuple(float(v) for v in document["bounds"]))


def cover_key(free, seeds: np.ndarray, bounds: Bounds, radius: float, **parameters) -> str:
    """A digest of everything a cover depends on: the free space, the seeds, the bounds, the
    vehicle's radius, the parameters and this module's source (as the world cache keys on the
    builder's)."""
    digest = hashlib.sha256()
    digest.update(shapely.to_wkb(shapely.normalize(free), hex=False))
    digest.update(np.ascontiguousarray(np.asarray(seeds, dtype=float)).tobytes())
    digest.update(np.asarray(bounds, dtype=float).tobytes())
    digest.update(repr(float(radius)).encode())
    digest.update(repr(sorted(parameters.items())).encode())
    digest.update(Path(__file__).read_bytes())
    return digest.hexdigest()[:16]


def cached_cover(folder: Path, free, seeds: np.ndarray, bounds: Bounds, radius: float,
                 **parameters) -> RegionCover:
    """cover(...) through a file ``regions-KEY.json`` in ``folder``: computed once per key.

    A damaged entry is recomputed; older entries for other keys are left for other vehicles.
    ``parameters`` are cover's keyword arguments.
    """
    path = Path(folder) / f"regions-{cover_key(free, seeds, bounds, radius, **parameters)}.json"
    if path.is_file():
        try:
            return cover_from_json(json.loads(path.read_text()))
        except (ValueError, KeyError, TypeError):
            path.unlink(missing_ok=True)
    result = cover(free, seeds, bounds, **parameters)
    document = to_json(result, graph=nx.Graph(), digits=None)
    write_atomic(path, json.dumps(document).encode())
    return result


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

"""The cover of a vehicle's reachable free space by IRIS regions, and the region graph.

Owns RegionCover, the greedy cover (seeded at the vehicle's start, then the scene graph's places,
then the centre of the largest uncovered disc), the region graph (Marcucci et al.'s graph of
convex sets, one edge per usable overlap), the regions JSON document (docs/formats.md) and its
on-disk cache. One region's growth is engine.motion.iris_region's. It takes shapely geometry
and numpy arrays already in configuration space (obstacles dilated by the vehicle's radius); it
knows nothing of scene graphs, vehicles files or missions.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import networkx as nx
import numpy as np
import shapely
import shapely.ops
from scipy import ndimage
from shapely.geometry import MultiPolygon, Polygon

import engine.motion.geometry
import engine.motion.iris_region
from engine.cache import (DamagedEntry, library_versions, read_document, rebuilt_note,
                          unwritable_note, write_document)
from engine.motion.geometry import ccw_vertices, polygons, visibility_graph
from engine.motion.iris_region import (Bounds, SafeRegion, SeedError, chebyshev_ball, halfspaces,
                                       iris_region, obstacle_edges)

__all__ = [
    "RegionCover",
    "cover",
    "region_graph",
    "unreachable_targets",
    "to_json",
    "cover_from_json",
    "cover_key",
    "cached_cover",
]

# The cover's count as it grows, for a face's progress line (engine.mission's logger).
_PROGRESS = logging.getLogger("groundplan.progress")


@dataclass(frozen=True, eq=False)
class RegionCover:
    """Safe regions covering a share of the reachable free space.

    ``covered_fraction`` is the covered share of ``reachable_area`` (the free space connected to
    the vehicle's start, or to at least one seed), computed exactly with shapely; ``seconds`` the
    wall time the cover took to compute (not to load); ``cache_note`` what the disk cache said
    while giving it (an entry rebuilt, a folder that cannot be written), or "".
    """

    regions: tuple[SafeRegion, ...]
    covered_fraction: float
    reachable_area: float
    seconds: float
    bounds: Bounds
    cache_note: str = ""


def _reachable(free, seeds: np.ndarray, origin: np.ndarray | None) -> Polygon | MultiPolygon:
    """The parts of ``free`` that hold ``origin``, or without one those that hold a seed.

    Raises SeedError when that is nothing.
    """
    parts = polygons(free, min_area=0.0)
    points = shapely.points(np.atleast_2d(seeds if origin is None else origin))
    kept = [p for p in parts if shapely.contains(p, points).any()]
    reachable = shapely.union_all(kept) if kept else Polygon()
    if origin is not None and reachable.area <= 0:
        raise SeedError(f"the start ({origin[0]:.3f}, {origin[1]:.3f}) is not in free space: "
                        f"the vehicle is inside or against an obstacle")
    if reachable.area <= 0:
        raise SeedError(f"none of the {len(seeds)} seeds lies in free space: nothing is reachable")
    return reachable


# ---------------------------------------------------------------- the cover


class _Uncovered:
    """The reachable free space sampled on a square grid, and each sample's gap: a lower bound on
    its distance to the nearest obstacle or region (so the largest uncovered disc is the sample
    with the largest gap).

    The gap starts as the Euclidean distance transform of the raster (distance to the nearest
    blocked sample, less half a cell) and shrinks with each region by ``max_i (a_i . x - b_i)``,
    which never exceeds the distance from x to the region (negative inside it). Each new region
    costs one vectorised pass over the samples instead of a polygon difference.
    """

    def __init__(self, reachable, resolution: float, max_cells: int) -> None:
        x0, y0, x1, y1 = reachable.bounds
        cell = max(resolution, math.sqrt((x1 - x0) * (y1 - y0) / max_cells))
        xs = np.arange(x0 + cell / 2, x1, cell)
        ys = np.arange(y0 + cell / 2, y1, cell)
        X, Y = np.meshgrid(xs, ys)
        shapely.prepare(reachable)
        inside = shapely.contains_xy(reachable, X, Y)
        distance = ndimage.distance_transform_edt(np.pad(inside, 1))[1:-1, 1:-1] * cell
        self.cell = cell
        self.x, self.y = X[inside], Y[inside]
        self.points = np.stack([self.x, self.y], axis=1)
        self.clearance = np.maximum(distance[inside] - cell / 2, 0.0)
        self.gap = self.clearance.copy()
        self.uncovered = np.ones(len(self.points), dtype=bool)

    @property
    def covered_share(self) -> float:
        return 1.0 - self.uncovered.sum() / max(len(self.points), 1)

    def add(self, region: SafeRegion) -> None:
        excess = _excess(self.x, self.y, region)
        self.uncovered &= excess > 0
        np.minimum(self.gap, excess, out=self.gap)

    def largest_gap(self) -> tuple[np.ndarray, float]:
        best = int(np.argmax(self.gap))
        return self.points[best], float(self.gap[best])

    def refuse(self, point: np.ndarray) -> None:
        """Never offer the sample at ``point`` again (IRIS could not grow from it)."""
        self.gap[np.linalg.norm(self.points - point, axis=1) < 1e-9] = -1.0


PLACE_SHARE = 0.99
"""A place seeds the next region when its disc is this share of the largest uncovered disc."""

NARROW_RADIUS = 1e-3
"""The least Chebyshev radius (m) of an overlap that joins two parts of the region graph no
wider overlap joins: the width of a gap the free space passes through and nothing else does."""


def _excess(x: np.ndarray, y: np.ndarray, region: SafeRegion) -> np.ndarray:
    """``max_i (a_i . p - b_i)`` for each point p = (x, y): one row at a time, which on tens
    of thousands of points is an order of magnitude faster than a matrix product and a
    reduction over its short axis."""
    excess = np.full(len(x), -np.inf)
    for (a1, a2), bound in zip(region.A, region.b):
        np.maximum(excess, x * a1 + y * a2 - bound, out=excess)
    return excess


def cover(free, seeds: np.ndarray, bounds: Bounds, *, origin: np.ndarray | None = None,
          target_fraction: float = 0.95, max_regions: int = 200, min_clearance: float = 0.05,
          min_radius: float = 0.05, tolerance: float = 1e-2, resolution: float = 0.1,
          max_cells: int = 250_000) -> RegionCover:
    """Cover the reachable free space with IRIS regions, greedily, until ``target_fraction``.

    The obstacles IRIS avoids are the boundary segments of ``free`` itself (the building minus
    the dilated obstacles), so every region lies in free space. The reachable free space is the
    part of ``free`` that holds ``origin`` (the vehicle's start), or without one the union of the
    parts that hold a seed. The first region is grown from ``origin``, so a region always holds
    the start. Each next seed is a place (of ``seeds``) or the centre of the largest uncovered
    disc (see _Growth.fill). Coverage is followed on a grid of samples (see ``resolution``) and
    checked exactly with shapely at the end; a shortfall found then resumes the greedy loop.
    Where the regions fall apart into pieces the region graph does not join, regions are added
    between them (seeded nearest both sides) until it is connected; a piece that leaves apart
    (behind a gap narrower than the overlap threshold) gets regions along the free space's
    shortest path to it (see _bridge). A region inside another is dropped (see _distinct).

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
    resolution, max_cells
        The spacing of the coverage samples in metres, coarsened so that the reachable space's
        bounding box holds at most ``max_cells`` of them.

    Returns
    -------
    RegionCover

    Raises
    ------
    SeedError
        When no seed lies in free space, or ``origin`` does not (or touches an obstacle).
    """
    started = time.perf_counter()
    seeds = np.atleast_2d(np.asarray(seeds, dtype=float)).reshape(-1, 2)
    origin = None if origin is None else np.asarray(origin, dtype=float).reshape(2)
    reachable = _reachable(free, seeds, origin)
    edges = obstacle_edges(free)
    samples = _Uncovered(reachable, resolution, max_cells)
    places = seeds[shapely.contains_xy(reachable, seeds[:, 0], seeds[:, 1])]
    growth = _Growth(edges, bounds, tolerance, reachable, samples, places)
    if origin is not None:
        growth.start(origin)
    goal = target_fraction
    graph = nx.Graph()
    while True:
        growth.fill(goal, max_regions, min_clearance)
        regions = growth.regions
        _extend_graph(graph, regions, min_radius)
        for region in _connect(regions, graph, edges, reachable, samples, places, bounds,
                               max_regions - len(regions), min_radius=min_radius,
                               min_clearance=min_clearance, tolerance=tolerance):
            growth.add(region)
        _extend_graph(graph, regions, min_radius)
        covered = _covered_fraction(reachable, regions)
        stuck = samples.largest_gap()[1] < min_clearance or len(regions) >= max_regions
        if covered >= target_fraction or stuck or samples.covered_share >= 1.0:
            break
        # The samples overrate the coverage (uncovered slivers along walls fall between them).
        goal = min(1.0, goal + (target_fraction - covered) + 1e-3)
    regions = _distinct(regions + _bridge(regions, edges, reachable, bounds, min_radius=min_radius,
                                          tolerance=tolerance))
    return RegionCover(tuple(regions), _covered_fraction(reachable, regions),
                       float(reachable.area), time.perf_counter() - started,
                       tuple(float(v) for v in bounds))


def _distinct(regions: Sequence[SafeRegion], tolerance: float = 1e-6) -> list[SafeRegion]:
    """The regions less every one contained in another to ``tolerance`` metres (of two that
    hold each other, the first stays), numbered again by position. The first, grown from the
    start, always stays."""
    polygons_ = [r.polygon for r in regions]
    tree = shapely.STRtree(polygons_)
    shrunk = [p.buffer(-tolerance) if p.area > tolerance ** 2 else p for p in polygons_]
    dropped: set[int] = set()
    for i in range(1, len(regions)):
        for j in tree.query(shrunk[i], predicate="within").tolist():
            if j == i or j in dropped:
                continue
            # Two regions equal to the tolerance hold each other: the later one goes.
            if j < i or not shrunk[j].within(polygons_[i]):
                dropped.add(i)
                break
    kept = [r for i, r in enumerate(regions) if i not in dropped]
    return [dataclasses.replace(r, id=k) for k, r in enumerate(kept)]


def _bridge(regions: list[SafeRegion], edges: np.ndarray, reachable, bounds: Bounds, *,
            min_radius: float, tolerance: float, step: float = 0.1, narrow_step: float = 0.02,
            budget: int = 60) -> list[SafeRegion]:
    """Regions along the free space's shortest path from the start's part of the region graph
    to each part it does not reach, until the region graph joins them.

    The reachable free space is connected, so every part of the graph is joined to the start's
    by a free path; where that path squeezes through a gap or a channel narrower than the
    regions reach, the seeds are the middles of the path's cross-sections there, whose regions
    are the strips through the gap; elsewhere the path's points outside every region, every
    ``step`` metres. In a gap the path is walked every ``narrow_step`` metres, skipping points
    whose free surroundings (that far) the regions already hold: a strip through a pinch a few centimetres wide is
    hardly longer than it is wide, and strips seeded further apart touch without overlapping.
    """
    added: list[SafeRegion] = []
    failed: set[int] = set()
    graph_of_free = None
    wide = reachable.buffer(-min_radius)
    while len(added) < budget:
        everything = regions + added
        graph = region_graph(everything, min_radius=min_radius)
        components = sorted(nx.connected_components(graph), key=min)
        apart = [c for c in components[1:] if min(c) not in failed]
        if not apart:
            break
        target = max(apart, key=lambda c: sum(everything[i].area for i in c))
        failed.add(min(target))
        if graph_of_free is None:
            graph_of_free = visibility_graph(reachable)
        lengths, paths = graph_of_free.shortest_paths(
            np.array([everything[min(components[0])].seed, everything[min(target)].seed]))
        if not np.isfinite(lengths[0, 1]):
            continue
        line = shapely.LineString(paths[0][1])
        union = shapely.union_all([r.polygon for r in everything])
        along = step / 2
        while along < line.length and len(added) < budget:
            here = along
            point = line.interpolate(here)
            # In a gap narrower than an overlap needs, the free space shrunk by that much is
            # farther away than it is from a wall the path runs along.
            narrow = shapely.distance(point, wide) > min_radius + 5e-3
            along += narrow_step if narrow else step
            if not narrow and union.contains(point):
                continue
            if narrow:
                # Seeded unless the regions already hold the free space around the point.
                around = reachable.intersection(point.buffer(narrow_step))
                if around.difference(union).area <= 0.05 * around.area:
                    continue
            seed = _across(reachable, line, here) if narrow else None
            if seed is None:
                # The path runs along the boundary here (it bends round a corner): a free point
                # beside it.
                seed = np.asarray(reachable.intersection(point.buffer(narrow_step))
                                  .representative_point().coords[0]) if narrow else \
                    np.asarray(point.coords[0])
            if any(np.linalg.norm(seed - r.seed) < 1e-4 for r in added):
                continue
            try:
                region = iris_region(edges, seed, bounds, region_id=len(regions) + len(added),
                                     tolerance=tolerance)
            except SeedError:
                continue
            added.append(region)
            union = union.union(region.polygon)
        if nx.has_path(region_graph(regions + added, min_radius=min_radius),
                       min(components[0]), min(target)):
            failed.discard(min(target))
    return added


def _across(free, line: shapely.LineString, along: float, reach: float = 0.5,
            eps: float = 1e-3) -> np.ndarray | None:
    """The middle of the cross-section of ``free`` square to ``line`` at ``along`` metres on it
    (the middle of a gap or channel the line runs through), or None when there is none."""
    before = np.asarray(line.interpolate(max(along - eps, 0.0)).coords[0])
    after = np.asarray(line.interpolate(min(along + eps, line.length)).coords[0])
    here = np.asarray(line.interpolate(along).coords[0])
    tangent = after - before
    if not np.linalg.norm(tangent) > 0:
        return None
    normal = np.array([-tangent[1], tangent[0]]) / np.linalg.norm(tangent)
    cut = shapely.LineString([here - reach * normal, here + reach * normal]).intersection(free)
    where = shapely.Point(*here)
    for piece in getattr(cut, "geoms", [cut]):
        if isinstance(piece, shapely.LineString) and not piece.is_empty and \
                piece.distance(where) < 1e-7 and piece.length > 1e-6:
            ends = np.asarray(piece.coords)
            middle = (ends[0] + ends[-1]) / 2
            return middle if shapely.contains_xy(free, *middle) else None
    return None


class _Growth:
    """The regions of a cover as it grows by area, and how far each place is from them.

    A place's gap starts as its distance to the reachable space's boundary and shrinks with each
    region as the samples' gaps do (see _Uncovered).
    """

    def __init__(self, edges: np.ndarray, bounds: Bounds, tolerance: float, reachable,
                 samples: _Uncovered, places: np.ndarray) -> None:
        self.edges, self.bounds, self.tolerance = edges, bounds, tolerance
        self.samples, self.places = samples, places
        self.place_gap = shapely.distance(shapely.points(places), reachable.boundary)
        self.regions: list[SafeRegion] = []

    def add(self, region: SafeRegion) -> None:
        self.regions.append(region)
        self.samples.add(region)
        _PROGRESS.info("safe regions: %d, %.0f%% of the free space covered", len(self.regions),
                       100 * self.samples.covered_share)
        self.place_gap = np.minimum(self.place_gap,
                                    _excess(self.places[:, 0], self.places[:, 1], region))

    def start(self, origin: np.ndarray) -> None:
        """The first region, grown from the vehicle's start; SeedError when none can be."""
        try:
            self.grow(origin)
        except SeedError as error:
            raise SeedError(f"the start ({origin[0]:.3f}, {origin[1]:.3f}) is where no safe "
                            f"region can grow: {error}") from None

    def grow(self, seed: np.ndarray) -> None:
        """Add the region IRIS grows from ``seed``; SeedError when it cannot."""
        self.add(iris_region(self.edges, seed, self.bounds, region_id=len(self.regions),
                             tolerance=self.tolerance))

    def fill(self, goal: float, max_regions: int, min_clearance: float) -> None:
        """Grow regions until the samples say ``goal`` is covered, ``max_regions`` are grown or
        no uncovered disc is wider than ``min_clearance``.

        Each seed is the place farthest from what is covered or blocked when its disc is at
        least PLACE_SHARE of the largest uncovered disc, else that disc's centre. A seed IRIS
        cannot grow from is not offered again.
        """
        while len(self.regions) < max_regions and self.samples.covered_share < goal:
            centre, widest = self.samples.largest_gap()
            if widest < min_clearance:
                break
            best = int(np.argmax(self.place_gap)) if len(self.places) else -1
            use_place = best >= 0 and self.place_gap[best] >= max(min_clearance,
                                                                  PLACE_SHARE * widest)
            seed = self.places[best] if use_place else centre
            try:
                self.grow(seed)
            except SeedError:
                if use_place:
                    self.place_gap[best] = -1.0
                else:
                    self.samples.refuse(centre)


def _covered_fraction(reachable, regions: Sequence[SafeRegion]) -> float:
    if not regions:
        return 0.0
    union = shapely.union_all([r.polygon for r in regions])
    return float(1.0 - reachable.difference(union).area / reachable.area)


def _connect(regions: list[SafeRegion], graph: nx.Graph, edges: np.ndarray, reachable,
             samples: _Uncovered, places: np.ndarray, bounds: Bounds, budget: int, *,
             min_radius: float, min_clearance: float, tolerance: float, attempts: int = 2,
             tries: int = 4, reach: float = 2.0) -> list[SafeRegion]:
    """Regions that join the region graph's components, where a cover by area left gaps.

    Each round takes the largest component apart from the first region's (the start's) and
    grows a region from the free point between both: among the samples and places within
    ``reach`` of the component, more than ``min_radius`` from obstacles (nearer, the way is too
    narrow for a usable overlap) and in neither part, those whose distances to the two add up
    least (to two samples' spacing), and of these the one most nearly as far from one part as
    from the other: the middle of the doorway, typically; up to ``tries`` of them, nearest that
    first, until one joins the part. A component that ``attempts`` rounds did not join (a
    pocket behind a passage narrower than the overlap threshold) is left. ``graph`` is the
    region graph of ``regions`` and grows with the regions added.
    """
    added: list[SafeRegion] = []
    failures: dict[int, int] = {}
    free_points = np.vstack([samples.points, places])
    # Seeds lie outside every region: the uncovered samples, and the places; a seed tried once
    # is not offered again.
    offered = np.concatenate([samples.uncovered, np.ones(len(places), dtype=bool)])
    walls = shapely.STRtree(shapely.linestrings(edges))
    while budget > len(added):
        everything = regions + added
        components = sorted(nx.connected_components(graph), key=min)
        apart = [c for c in components[1:] if failures.get(min(c), 0) < attempts]
        if not apart:
            break
        target = max(apart, key=lambda c: sum(everything[i].area for i in c))
        failures[min(target)] = failures.get(min(target), 0) + 1
        side = shapely.union_all([everything[i].polygon for i in target])
        x0, y0, x1, y1 = side.bounds
        near = free_points[offered & (free_points[:, 0] >= x0 - reach)
                           & (free_points[:, 0] <= x1 + reach) & (free_points[:, 1] >= y0 - reach)
                           & (free_points[:, 1] <= y1 + reach)]
        points = shapely.points(near)
        wide = _distance(walls, points) > min_radius
        near, points = near[wide], points[wide]
        to_main = _distance(shapely.STRtree([everything[i].polygon for i in components[0]]),
                            points)
        to_side = _distance(shapely.STRtree([everything[i].polygon for i in target]), points)
        # Every free point on the straight way through a doorway scores alike; the one halfway
        # between the two parts is in the doorway itself, where a region grows through it.
        between = (to_main > 0) & (to_side > 0)
        if not between.any():
            continue
        score = np.where(between, to_main + to_side, np.inf)
        ties = np.flatnonzero(score <= score.min() + 2 * samples.cell)
        tried: list[np.ndarray] = []
        # IRIS grows through a narrow doorway only from near its middle: the likeliest seeds
        # first, a few of them, until the part is joined.
        for index in ties[np.argsort(np.abs(to_main - to_side)[ties])]:
            if len(tried) == tries or budget <= len(added):
                break
            seed = near[index]
            if any(np.linalg.norm(seed - t) < 1.5 * samples.cell for t in tried):
                continue
            tried.append(seed)
            try:
                added.append(iris_region(edges, _waist(reachable, seed), bounds,
                                         region_id=len(everything), tolerance=tolerance))
            except SeedError:
                continue
            everything = regions + added
            _extend_graph(graph, everything, min_radius)
            if nx.has_path(graph, min(components[0]), min(target)):
                break
        for seed in tried:
            offered &= np.linalg.norm(free_points - seed, axis=1) > 1e-9
    return added


def _distance(tree: shapely.STRtree, points: np.ndarray) -> np.ndarray:
    """Each point's distance to the nearest geometry of ``tree`` (0 inside one)."""
    found = np.full(len(points), np.inf)
    if len(points):
        (which, _), distance = tree.query_nearest(points, return_distance=True)
        np.minimum.at(found, which, distance)
    return found


def _waist(free, point: np.ndarray, reach: float = 0.4, step: float = 0.01) -> np.ndarray:
    """The middle of the narrowest cross-section of the passage ``point`` is in.

    A region grows through a doorway of the configuration space (an hourglass between the
    dilated door jambs) only from within a few centimetres of its waist; a sample seldom falls
    there. The cross-section through ``point`` runs from its nearest obstacle point across;
    sliding it along the passage by up to ``reach`` finds the narrowest.
    """
    where = shapely.Point(float(point[0]), float(point[1]))
    nearest = np.asarray(shapely.ops.nearest_points(free.boundary, where)[0].coords[0])
    across = point - nearest
    if not np.linalg.norm(across) > 1e-9:
        return point
    across /= np.linalg.norm(across)
    along = np.array([-across[1], across[0]])
    offsets = np.arange(-reach, reach + step / 2, step)
    centres = point + offsets[:, None] * along
    lines = shapely.linestrings(np.stack([centres - 2 * reach * across,
                                          centres + 2 * reach * across], axis=1))
    best, width = point, np.inf
    for centre, cut in zip(centres, shapely.intersection(lines, free)):
        for piece in getattr(cut, "geoms", [cut]):
            if isinstance(piece, shapely.LineString) and not piece.is_empty and \
                    piece.distance(shapely.Point(*centre)) < 1e-9 and piece.length < width:
                ends = np.asarray(piece.coords)
                best, width = (ends[0] + ends[-1]) / 2, piece.length
    return best


# ---------------------------------------------------------------- the region graph


def _overlap(first: SafeRegion, second: SafeRegion, min_radius: float) -> dict | None:
    """The edge between two regions: their intersection and its Chebyshev disc, or None when
    that disc is not wider than ``min_radius``."""
    overlap = first.polygon.intersection(second.polygon)
    if not isinstance(overlap, Polygon) or overlap.area <= 0:
        return None
    # A convex polygon's inradius is at most twice its area over its perimeter.
    if 2 * overlap.area / overlap.length <= min_radius:
        return None
    vertices = ccw_vertices(overlap)
    A, b = halfspaces(vertices)
    centre, radius = chebyshev_ball(A, b)
    if radius <= min_radius:
        return None
    return {"A": A, "b": b, "vertices": vertices, "centre": centre, "radius": radius}


def _extend_graph(graph: nx.Graph, regions: Sequence[SafeRegion], min_radius: float) -> None:
    """Add to ``graph`` the regions it lacks (nodes are positions in ``regions``, which are the
    regions' ids in a cover) and their edges to every region."""
    known = graph.number_of_nodes()
    if known == len(regions):
        return
    boxes = np.array([np.r_[r.vertices.min(axis=0), r.vertices.max(axis=0)] for r in regions])
    for k in range(known, len(regions)):
        graph.add_node(regions[k].id, region=regions[k])
        low, high = boxes[k, :2], boxes[k, 2:]
        near = np.flatnonzero((boxes[:k, :2] <= high).all(axis=1)
                              & (boxes[:k, 2:] >= low).all(axis=1))
        for j in near:
            data = _overlap(regions[j], regions[k], min_radius)
            if data is not None:
                graph.add_edge(regions[j].id, regions[k].id, **data)


def region_graph(regions: Sequence[SafeRegion], *, min_radius: float = 0.05) -> nx.Graph:
    """The graph of convex sets: one node per region, one edge per usable overlap.

    Two regions are joined when their intersection holds a disc of radius above ``min_radius``
    (its Chebyshev radius): a narrower overlap is no place to change regions in, unless it is
    the only way between two parts that no wider overlap joins (a gap the free space passes
    through and nothing else does): then it is an edge if its disc is above NARROW_RADIUS, the
    widest such overlaps first. Candidate pairs come from an STRtree of the regions.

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
    narrow = []
    for i, j in zip(left.tolist(), right.tolist()):
        if i < j:
            data = _overlap(regions[i], regions[j], min(min_radius, NARROW_RADIUS))
            if data is None:
                continue
            if data["radius"] > min_radius:
                graph.add_edge(regions[i].id, regions[j].id, **data)
            else:
                narrow.append((data["radius"], regions[i].id, regions[j].id, data))
    # A narrow overlap is an edge only where no wide one joins its two regions: the gap it
    # crosses is the free space's only way there (Kruskal's order: widest first).
    parts = nx.utils.UnionFind(graph.nodes)
    for i, j in graph.edges:
        parts.union(i, j)
    for _, i, j, data in sorted(narrow, key=lambda e: (-e[0], e[1], e[2])):
        if parts[i] != parts[j]:
            parts.union(i, j)
            graph.add_edge(i, j, **data)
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
    """A digest of everything a cover depends on: the free space exactly as cover() reads it
    (its WKB, vertex order and ring order included), the seeds, the bounds, the vehicle's
    radius, the parameters, the versions of numpy, scipy and shapely (with GEOS) and the source
    of this module, of engine.motion.iris_region and of the polygon helpers of
    engine.motion.geometry (as the world cache keys on the builder's)."""
    digest = hashlib.sha256()
    digest.update(shapely.to_wkb(free, hex=False))
    digest.update(np.ascontiguousarray(np.asarray(seeds, dtype=float)).tobytes())
    digest.update(np.asarray(bounds, dtype=float).tobytes())
    digest.update(repr(float(radius)).encode())
    digest.update(repr(sorted(parameters.items())).encode())
    digest.update(library_versions("numpy", "scipy", "shapely").encode())
    for source in (__file__, engine.motion.iris_region.__file__, engine.motion.geometry.__file__):
        digest.update(Path(source).read_bytes())
    return digest.hexdigest()


def cached_cover(folder: Path, free, seeds: np.ndarray, bounds: Bounds, radius: float,
                 **parameters) -> RegionCover:
    """cover(...) through a checked entry ``regions-KEY.json`` in ``folder`` (engine.cache):
    computed once per key.

    A damaged entry (unreadable, another key's, not matching its digest) is recomputed and
    replaced, and a folder that cannot be written leaves the cover computed but not kept: the
    cover's ``cache_note`` says either. Entries for other keys are left for other vehicles.
    ``parameters`` are cover's keyword arguments.
    """
    key = cover_key(free, seeds, bounds, radius, **parameters)
    path = Path(folder) / f"regions-{key[:16]}.json"
    note = ""
    try:
        document = read_document(path, key)
        if document is not None:
            return cover_from_json(document)
    except DamagedEntry as damage:
        note = rebuilt_note(damage)
    except (KeyError, ValueError, TypeError, IndexError):
        note = rebuilt_note(DamagedEntry(path, "its content is not a cover"))
    result = cover(free, seeds, bounds, **parameters)
    try:
        write_document(path, key, to_json(result, graph=nx.Graph(), digits=None))
    except OSError as error:
        note = unwritable_note(path, error) or note
    return dataclasses.replace(result, cache_note=note) if note else result

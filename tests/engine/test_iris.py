"""IRIS regions, the cover and the region graph, checked with shapely and cvxpy as oracles."""

from __future__ import annotations

import json

import cvxpy as cp
import networkx as nx
import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import Point, Polygon

from engine.motion import iris
from engine.motion.iris_region import (SafeRegion, SeedError, chebyshev_ball, draw_regions,
                                       halfspaces, inscribed_ellipse, iris_region, obstacle_edges)

BOUNDS = (0.0, 0.0, 10.0, 8.0)


def _assert_safe(region: SafeRegion, obstacles) -> None:
    """The region is convex, counter-clockwise, matches A x <= b, and holds no obstacle point."""
    polygon = region.polygon
    assert polygon.is_valid and polygon.area == pytest.approx(region.area)
    assert shapely.geometry.polygon.orient(polygon, 1.0).equals_exact(polygon, 1e-12)
    assert polygon.convex_hull.area == pytest.approx(polygon.area, rel=1e-9)
    assert region.contains(region.vertices, tolerance=1e-7).all()
    assert np.allclose(np.linalg.norm(region.A, axis=1), 1.0)
    for obstacle in obstacles:
        assert polygon.intersection(obstacle).area < 1e-9
    assert polygon.buffer(-1e-6).disjoint(shapely.union_all(list(obstacles)))


def _obstacles(rng: np.random.Generator, n: int) -> list[Polygon]:
    shapes = []
    for _ in range(n):
        centre = rng.uniform([1, 1], [9, 7])
        corners = centre + rng.normal(scale=0.6, size=(5, 2))
        hull = shapely.MultiPoint(corners).convex_hull
        if isinstance(hull, Polygon) and hull.area > 1e-3:
            shapes.append(hull)
    return shapes


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10_000), st.integers(1, 12))
def test_random_regions_hold_their_seed_and_no_obstacle(seed: int, count: int) -> None:
    rng = np.random.default_rng(seed)
    obstacles = _obstacles(rng, count)
    union = shapely.union_all(obstacles) if obstacles else Polygon()
    free = shapely.box(*BOUNDS).difference(union)
    start = np.asarray(free.representative_point().coords[0])
    region = iris_region(obstacles, start, BOUNDS)
    _assert_safe(region, obstacles)
    assert region.contains(start).all()
    # The ellipse lies inside the polygon: points on its rim satisfy every row.
    angles = np.linspace(0, 2 * np.pi, 64)
    rim = (region.C @ np.stack([np.cos(angles), np.sin(angles)])).T + region.d
    assert region.contains(rim, tolerance=1e-6).all()


def test_inscribed_ellipse_agrees_with_a_log_det_cone_program() -> None:
    rng = np.random.default_rng(7)
    for _ in range(5):
        angles = np.sort(rng.uniform(0, 2 * np.pi, 9))
        points = np.stack([3 * np.cos(angles), np.sin(angles)], axis=1) * rng.uniform(1, 2, (9, 1))
        hull = shapely.geometry.polygon.orient(shapely.MultiPoint(points).convex_hull, 1.0)
        A, b = halfspaces(np.asarray(hull.exterior.coords)[:-1])
        C, d = inscribed_ellipse(A, b, 0.05 * np.eye(2), np.asarray(hull.centroid.coords[0]))
        Cv, dv = cp.Variable((2, 2), PSD=True), cp.Variable(2)
        problem = cp.Problem(cp.Maximize(cp.log_det(Cv)),
                             [cp.norm(Cv @ A[i]) + A[i] @ dv <= b[i] for i in range(len(b))])
        problem.solve(solver=cp.CLARABEL)
        assert np.log(np.linalg.det(C)) == pytest.approx(problem.value, abs=1e-4)
        assert np.allclose(d, dv.value, atol=1e-3)


def test_inscribed_ellipse_of_a_fixed_polygon_matches_log_det_to_1e6() -> None:
    corners = np.array([[0.0, 0.0], [4.0, -0.5], [5.5, 1.5], [4.5, 3.2], [1.0, 3.0], [-0.8, 1.4]])
    A, b = halfspaces(corners)
    C, d = inscribed_ellipse(A, b, 0.05 * np.eye(2), np.array([2.0, 1.0]), gap=1e-9)
    Cv, dv = cp.Variable((2, 2), PSD=True), cp.Variable(2)
    problem = cp.Problem(cp.Maximize(cp.log_det(Cv)),
                         [cp.norm(Cv @ A[i]) + A[i] @ dv <= b[i] for i in range(len(b))])
    problem.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    assert np.log(np.linalg.det(C)) == pytest.approx(problem.value, abs=1e-6)
    assert np.abs(C - Cv.value).max() < 1e-6 and np.abs(d - dv.value).max() < 1e-6


def _tangent_step(segments: np.ndarray, C: np.ndarray, d: np.ndarray, bounds) -> Polygon:
    """One separating-hyperplane step written from its definition, in world coordinates: the
    segments by distance to the ellipse (the metric |C^-1 (x - d)|), a tangent half-plane for
    each one that still meets the closed polygon so far (shapely distance), none for the rest."""
    metric = np.linalg.inv(C @ C)
    start, step = segments[:, 0], segments[:, 1] - segments[:, 0]
    along = np.einsum("ij,jk,ik->i", step, metric, step)
    t = np.clip(-np.einsum("ij,jk,ik->i", start - d, metric, step)
                / np.where(along > 0, along, 1.0), 0, 1)
    nearest = start + t[:, None] * step
    distance = np.einsum("ij,jk,ik->i", nearest - d, metric, nearest - d)
    polygon = shapely.box(*bounds)
    far = 1e3
    for i in np.argsort(distance, kind="stable"):
        segment = shapely.LineString(segments[i]) if along[i] > 0 else Point(segments[i, 0])
        if polygon.distance(segment) > 1e-9:
            continue
        normal = metric @ (nearest[i] - d)
        normal /= np.linalg.norm(normal)
        side = np.array([-normal[1], normal[0]])
        # The half-plane normal . x <= normal . nearest, as a large rectangle.
        half = Polygon([nearest[i] + far * side, nearest[i] - far * side,
                        nearest[i] - far * side - far * normal, nearest[i] + far * side - far * normal])
        polygon = polygon.intersection(half)
    return polygon


def _round_obstacles(rng: np.random.Generator, n: int) -> list[Polygon]:
    """Buffered hulls, like the configuration space's dilated obstacles: arcs of many segments."""
    return [shape.buffer(rng.uniform(0.1, 0.6), quad_segs=int(rng.integers(2, 12)))
            for shape in _obstacles(rng, n)]


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10_000), st.integers(1, 8))
def test_the_first_two_rounds_match_iris_written_from_its_definition(seed: int, count: int
                                                                     ) -> None:
    rng = np.random.default_rng(seed)
    union = shapely.union_all(_round_obstacles(rng, count))
    free = shapely.box(*BOUNDS).difference(union)
    start = np.asarray(free.representative_point().coords[0])
    segments = obstacle_edges(union)
    first = _tangent_step(segments, np.eye(2), start, BOUNDS)
    one = iris_region(segments, start, BOUNDS, max_iterations=1)
    assert one.polygon.symmetric_difference(first).area < 1e-9 * first.area
    # Its ellipse is the largest in it (a cone program's log det, to the solver's gap)...
    A, b = halfspaces(one.vertices)
    Cv, dv = cp.Variable((2, 2), PSD=True), cp.Variable(2)
    problem = cp.Problem(cp.Maximize(cp.log_det(Cv)),
                         [cp.norm(Cv @ A[i]) + A[i] @ dv <= b[i] for i in range(len(b))])
    problem.solve(solver=cp.CLARABEL)
    assert np.log(np.linalg.det(one.C)) == pytest.approx(problem.value, abs=1e-4)
    # ...and the second round's polygon is the step from that ellipse, or the first polygon when
    # that step cuts the seed off.
    second = _tangent_step(segments, one.C, one.d, BOUNDS)
    region = iris_region(segments, start, BOUNDS, max_iterations=2)
    expected = second if second.covers(Point(start)) else first
    assert region.polygon.symmetric_difference(expected).area < 1e-9 * expected.area
    _assert_safe(region, [union])


def test_a_segment_touching_the_polygon_gets_its_own_tangent() -> None:
    # A regular 24-gon over the seed with a horizontal bottom side: the tangent at that side's
    # middle contains the side, its neighbours touch the polygon at the side's ends and each
    # gives a tangent there (Drake's rule); the paper's vertex test would drop them, leaving the
    # ends inside one straight edge.
    angles = -np.pi / 2 + np.pi / 24 + 2 * np.pi * np.arange(24) / 24
    gon = Polygon(np.stack([5 + np.cos(angles), 6 + np.sin(angles)], axis=1))
    seed = np.array([5.0, 3.0])
    region = iris_region([gon], seed, BOUNDS, max_iterations=1)
    ends = np.array([[5 + np.sin(np.pi / 24), 6 - np.cos(np.pi / 24)],
                     [5 - np.sin(np.pi / 24), 6 - np.cos(np.pi / 24)]])
    for end in ends:
        assert np.linalg.norm(region.vertices - end, axis=1).min() < 1e-9
        # The edge leaving the end is perpendicular to the ray from the seed.
        k = np.linalg.norm(region.vertices - end, axis=1).argmin()
        neighbours = region.vertices[[k - 1, (k + 1) % len(region.vertices)]] - end
        cosines = np.abs(neighbours @ (end - seed)) / (np.linalg.norm(neighbours, axis=1)
                                                      * np.linalg.norm(end - seed))
        assert cosines.min() < 1e-9
    _assert_safe(region, [gon])


def test_an_obstacle_outside_the_bounds_cuts_nothing() -> None:
    # Just beyond the right side, near the bottom corner: a tangent there, seen from the upper
    # left, would cut the corner (10, 0) off; Drake skips obstacles outside its domain.
    outside = shapely.box(10.05, 0.2, 10.6, 0.6)
    region = iris_region([outside], np.array([5.0, 7.5]), BOUNDS)
    assert region.polygon.symmetric_difference(shapely.box(*BOUNDS)).area < 1e-9


def test_the_stopping_rule_is_drakes() -> None:
    # The region is the polygon of the first round whose ellipse grew by at most 2e-2 m2 or by at
    # most 1e-3 of itself; each round's ellipse is read off the region cut short at that round.
    walls, _ = _two_rooms()
    seed = np.array([1.0, 1.0])
    rounds = [iris_region([walls], seed, BOUNDS, max_iterations=k) for k in range(1, 30)]
    areas = [np.pi * 1e-4] + [np.pi * np.linalg.det(r.C) for r in rounds]
    stop = next(k for k in range(1, len(areas))
                if areas[k] - areas[k - 1] <= 2e-2 or areas[k] / areas[k - 1] - 1 <= 1e-3)
    assert stop >= 2
    region = iris_region([walls], seed, BOUNDS)
    assert region.polygon.symmetric_difference(rounds[stop - 1].polygon).area < 1e-12
    assert iris_region([walls], seed, BOUNDS, absolute_tolerance=np.inf).polygon.equals(
        rounds[0].polygon)


def test_thousands_of_tiny_edges_and_slivers() -> None:
    """A wall made of 20,000 short segments, zero-length ones and needle slivers among them."""
    xs = np.linspace(0, 10, 20_001)
    wall = np.stack([np.stack([xs[:-1], np.full(20_000, 4.0)], axis=1),
                     np.stack([xs[1:], np.full(20_000, 4.0)], axis=1)], axis=1)
    degenerate = np.array([[[3.0, 6.0], [3.0, 6.0]], [[7.0, 1.0], [7.0 + 1e-9, 1.0]]])
    edges = np.concatenate([wall, degenerate])
    region = iris_region(edges, np.array([5.0, 2.0]), BOUNDS)
    assert region.vertices[:, 1].max() <= 4.0 + 1e-9
    assert not region.polygon.buffer(-1e-9).contains(Point(7.0, 1.0))
    assert region.contains(np.array([5.0, 2.0])).all()


def test_a_seed_in_an_obstacle_or_outside_the_map_is_refused() -> None:
    block = shapely.box(4, 4, 6, 6)
    with pytest.raises(SeedError, match="inside an obstacle"):
        iris_region([block], np.array([5.0, 5.0]), BOUNDS)
    with pytest.raises(SeedError, match="outside the map bounds"):
        iris_region([block], np.array([50.0, 5.0]), BOUNDS)
    with pytest.raises(SeedError, match="boundary"):
        iris_region(obstacle_edges(block), np.array([4.0, 5.0]), BOUNDS)


def _two_rooms() -> tuple[Polygon, Polygon]:
    """Two rooms joined by a door, with a pillar in the left one."""
    walls = shapely.union_all([shapely.box(4.8, 0, 5.2, 3.5), shapely.box(4.8, 4.5, 5.2, 8),
                               shapely.box(2, 2, 3, 3)])
    return walls, shapely.box(*BOUNDS).difference(walls)


def test_cover_reaches_the_fraction_inside_free_space_and_is_connected() -> None:
    walls, free = _two_rooms()
    seeds = np.array([[1.0, 1.0], [7.0, 6.0], [2.5, 2.5]])   # the last is inside the pillar
    result = iris.cover(free, seeds, BOUNDS, target_fraction=0.9)
    union = shapely.union_all([r.polygon for r in result.regions])
    assert union.intersection(free).area / free.area == pytest.approx(result.covered_fraction,
                                                                      abs=1e-6)
    assert result.covered_fraction >= 0.9
    for region in result.regions:
        _assert_safe(region, [walls])
    assert [r.id for r in result.regions] == list(range(len(result.regions)))
    graph = iris.region_graph(result.regions)
    assert nx.is_connected(graph)


def test_cover_only_covers_what_the_origin_reaches() -> None:
    closed = shapely.box(4.8, 0, 5.2, 8)
    free = shapely.box(*BOUNDS).difference(closed)
    result = iris.cover(free, np.array([[7.0, 4.0]]), BOUNDS, origin=np.array([1.0, 1.0]))
    assert result.reachable_area == pytest.approx(4.8 * 8)
    assert all(r.vertices[:, 0].max() <= 4.8 + 1e-9 for r in result.regions)
    with pytest.raises(SeedError, match="not in free space"):
        iris.cover(free, np.zeros((0, 2)), BOUNDS, origin=np.array([5.0, 4.0]))


@pytest.mark.parametrize("start", [(0.02, 0.02), (4.77, 6.0), (2.5, 3.03), (9.0, 7.0)])
def test_a_region_holds_the_start_even_against_a_wall(start) -> None:
    # Starts a few centimetres from a wall or a corner: narrower than any seed the cover would
    # pick by clearance, so only the explicit seeding at the start covers them.
    walls, free = _two_rooms()
    origin = np.array(start)
    result = iris.cover(free, np.array([[7.0, 6.0]]), BOUNDS, origin=origin,
                        target_fraction=0.5)
    assert np.array_equal(result.regions[0].seed, origin)
    assert any(r.contains(origin).all() for r in result.regions)
    assert any(r.polygon.buffer(1e-9).contains(Point(origin)) for r in result.regions)
    for region in result.regions:
        _assert_safe(region, [walls])


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 100_000), st.integers(3, 30), st.booleans())
def test_chebyshev_ball_agrees_with_a_linear_program(seed: int, corners: int, redundant: bool
                                                     ) -> None:
    from scipy.optimize import linprog

    rng = np.random.default_rng(seed)
    hull = shapely.MultiPoint(rng.normal(size=(corners, 2)) * rng.uniform(0.05, 5, 2)).convex_hull
    if not isinstance(hull, Polygon):
        return
    A, b = halfspaces(np.asarray(shapely.geometry.polygon.orient(hull, 1.0).exterior.coords)[:-1])
    if redundant:   # unnormalised copies, one of them loose
        A, b = np.vstack([A, 3 * A[:2]]), np.concatenate([b, 3 * b[:2] + [0.0, 1.0]])
    centre, radius = chebyshev_ball(A, b)
    norms = np.linalg.norm(A, axis=1)
    oracle = linprog([0, 0, -1], A_ub=np.hstack([A, norms[:, None]]), b_ub=b,
                     bounds=[(None, None)] * 3, method="highs")
    assert radius == pytest.approx(oracle.x[2], abs=1e-9)
    assert hull.contains(Point(centre))
    assert hull.exterior.distance(Point(centre)) == pytest.approx(radius, abs=1e-7)


def test_region_graph_edges_are_the_usable_intersections() -> None:
    walls, free = _two_rooms()
    result = iris.cover(free, np.array([[1.0, 1.0], [7.0, 6.0]]), BOUNDS, target_fraction=0.9)
    graph = iris.region_graph(result.regions, min_radius=0.05)
    polygons = [r.polygon for r in result.regions]
    for i in range(len(polygons)):
        for j in range(i + 1, len(polygons)):
            overlap = polygons[i].intersection(polygons[j])
            usable = (overlap.area > 0 and shapely.maximum_inscribed_circle(overlap, 1e-4).length
                      > 0.05 + 1e-3)
            if graph.has_edge(i, j):
                data = graph.edges[i, j]
                assert Polygon(data["vertices"]).symmetric_difference(overlap).area < 1e-9
                assert (data["vertices"] @ data["A"].T <= data["b"] + 1e-9).all()
                assert data["radius"] > 0.05
            else:
                assert not usable


def test_regions_document_round_trips_and_the_cache_is_used(tmp_path, monkeypatch) -> None:
    _, free = _two_rooms()
    seeds = np.array([[1.0, 1.0], [7.0, 6.0]])
    first = iris.cached_cover(tmp_path, free, seeds, BOUNDS, 0.45, target_fraction=0.9)
    (entry,) = tmp_path.glob("regions-*.json")
    document = json.loads(entry.read_text())["content"]
    assert {"regions", "edges", "covered_fraction", "seconds"} <= document.keys()

    def never(*args, **kwargs):
        raise AssertionError("the cover was recomputed")

    monkeypatch.setattr(iris, "cover", never)
    second = iris.cached_cover(tmp_path, free, seeds, BOUNDS, 0.45, target_fraction=0.9)
    assert [r.area for r in second.regions] == [r.area for r in first.regions]
    assert np.array_equal(second.regions[0].A, first.regions[0].A)
    assert iris.cover_key(free, seeds, BOUNDS, 0.5, target_fraction=0.9) != entry.stem[8:]

    entry.write_text("{not json")
    monkeypatch.undo()
    third = iris.cached_cover(tmp_path, free, seeds, BOUNDS, 0.45, target_fraction=0.9)
    assert len(third.regions) == len(first.regions)

    shown = iris.to_json(first)
    assert [r["id"] for r in shown["regions"]] == [r.id for r in first.regions]
    assert all(len(edge["regions"]) == 2 for edge in shown["edges"])
    json.dumps(shown)


def test_targets_no_region_meets_are_named() -> None:
    walls, free = _two_rooms()
    result = iris.cover(free, np.array([[1.0, 1.0]]), BOUNDS, origin=np.array([1.0, 1.0]))
    targets = [shapely.box(0.5, 0.5, 1.5, 1.5), shapely.box(2.2, 2.2, 2.8, 2.8),
               shapely.box(20, 20, 21, 21), shapely.box(7, 6, 8, 7)]
    missing = iris.unreachable_targets(result.regions, targets)
    union = shapely.union_all([r.polygon for r in result.regions])
    assert missing == tuple(k for k, t in enumerate(targets) if t.intersection(union).area < 1e-4)
    assert 1 in missing and 2 in missing and 0 not in missing


def test_regions_are_drawn_as_blue_patches() -> None:
    from matplotlib.figure import Figure

    _, free = _two_rooms()
    result = iris.cover(free, np.array([[1.0, 1.0]]), BOUNDS, target_fraction=0.5)
    axes = Figure().add_subplot()
    patches = draw_regions(axes, result.regions)
    assert len(patches) == len(result.regions) == len(axes.patches)
    assert np.allclose(patches[0].get_xy()[:-1], result.regions[0].vertices)


@pytest.mark.slow
def test_office_cover(office_space) -> None:
    free, dilated, bounds, seeds, start, _ = office_space
    result = iris.cover(free, seeds, bounds, origin=start)
    assert result.covered_fraction >= 0.95
    assert result.regions[0].contains(start).all()
    for region in result.regions:
        assert region.polygon.intersection(dilated).area < 1e-7
        assert region.contains(region.seed).all()
    one = iris_region(obstacle_edges(free), start, bounds)
    assert one.contains(start).all() and one.polygon.intersection(dilated).area < 1e-7


@pytest.fixture(scope="module")
def office_space():
    from bench.regions import office_configuration_space

    return office_configuration_space()

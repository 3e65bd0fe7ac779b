"""Safe-region benchmarks on the office: one IRIS region, the whole cover cold, the region graph.

Targets (issue 11): one region under 0.1 s (the IRIS row grows one region from each of six seeds:
divide by six), the cover under 10 s, and at least 10x faster than Drake's ``Iris`` with a region
area within 2% of its. When pydrake is importable (the ``bench`` extra), Drake's ``Iris`` on the
same obstacle segments, seeds and bounds is the baseline, and the size column gives the area ratio
of our region to Drake's for each seed: the chosen seeds, and six random ones (timed once).
"""

from __future__ import annotations

import functools

import numpy as np
import shapely

from bench.harness import Case, register
from engine.motion import iris
from engine.motion.iris_region import iris_region, obstacle_edges
from engine.scene import worlds
from engine.scene.dsg import Layer
from engine.motion.geometry import fill_narrow_holes, obstacle_polygons, project_triangles, relevant_faces

__all__ = ["office_configuration_space", "OFFICE_RADIUS", "OFFICE_SEEDS"]

OFFICE_RADIUS = 0.45
"""The office robot's radius (engine/scene/worlds/office/vehicles.yaml)."""

OFFICE_SEEDS = np.array([[10.0, 8.2], [2.5, 15.0], [13.0, 15.0], [20.0, 22.0], [38.7, 15.0],
                         [25.0, 8.2]])
"""Seeds in the hallways (among door notches and plants), the lobby and the conference room."""


@functools.cache
def office_configuration_space(radius: float = OFFICE_RADIUS, height: float = 1.0):
    """The office's configuration space for a round robot, as engine.grounding.model builds it.

    Returns
    -------
    free, dilated, bounds, seeds, start, obstacles
        The free space (the building minus the dilated obstacles), the dilated obstacles, the
        map bounds, the scene graph's places (n x 2), the robot's start (the lobby) and the
        undilated obstacles.
    """
    scene = worlds.load_world("office")
    mesh = scene.mesh
    kept = relevant_faces(mesh.vertices, mesh.faces, height)
    obstacles = fill_narrow_holes(obstacle_polygons(
        project_triangles(mesh.vertices, mesh.faces[kept])), radius)
    dilated = shapely.union_all([o.buffer(radius) for o in obstacles])
    x0, y0, x1, y1 = shapely.union_all(obstacles).bounds
    free = shapely.box(x0, y0, x1, y1).difference(dilated)
    seeds = np.array([n.position[:2] for n in scene.layer(Layer.PLACES)], dtype=float)
    return (free, dilated, (x0 - 1, y0 - 1, x1 + 1, y1 + 1), seeds, np.array([2.5, 15.0]),
            obstacles)


def _drake_iris(edges: np.ndarray, bounds, seeds: np.ndarray):
    """Drake's Iris from each seed on the same segments and bounds, or None without pydrake.

    Default IrisOptions (the stopping rule engine.motion.iris_region copies) except that the region must
    hold its seed, as ours does.
    """
    try:
        from pydrake.geometry.optimization import HPolyhedron, Iris, IrisOptions, VPolytope
    except ImportError:
        return None
    x0, y0, x1, y1 = bounds
    domain = HPolyhedron.MakeBox([x0, y0], [x1, y1])
    options = IrisOptions()
    options.require_sample_point_is_contained = True
    obstacles = [VPolytope(segment.T) for segment in edges]   # each a 2 x 2 vertex matrix

    def run() -> list[float]:
        areas = []
        for seed in seeds:
            region = Iris(obstacles, seed, domain, options)
            corners = VPolytope(region).vertices().T
            areas.append(shapely.MultiPoint(corners).convex_hull.area)
        return areas

    return run


def _random_free_seeds(free, count: int, clearance: float = 0.05) -> np.ndarray:
    """``count`` points of ``free`` at least ``clearance`` from its boundary, drawn with a fixed
    generator so that the row is the same on every run."""
    rng = np.random.default_rng(0)
    x0, y0, x1, y1 = free.bounds
    boundary = free.boundary
    seeds = []
    while len(seeds) < count:
        point = shapely.Point(rng.uniform([x0, y0], [x1, y1]))
        if free.contains(point) and boundary.distance(point) > clearance:
            seeds.append(point.coords[0])
    return np.array(seeds)


def _against_drake(edges: np.ndarray, bounds, seeds: np.ndarray, label: str) -> Case:
    def run() -> list[float]:
        return [iris_region(edges, seed, bounds).area for seed in seeds]

    ours = np.array(run())
    size = f"{len(edges):,} obstacle segments, {len(seeds)} {label} (one region each)"
    drake = _drake_iris(edges, bounds, seeds)
    if drake is not None:
        ratios = ours / np.array(drake())
        size += (f", area ratio to Drake's per seed "
                 f"{' '.join(f'{r:.3f}' for r in ratios)}")
    return Case(size=size, run=run, baseline_name="Drake Iris, same seeds" if drake else None,
                baseline=drake)


@register("regions-iris-office", repeat=3)
def one_region() -> Case:
    free, _, bounds, _, _, _ = office_configuration_space()
    return _against_drake(obstacle_edges(free), bounds, OFFICE_SEEDS, "seeds")


@register("regions-iris-office-random", repeat=1)
def random_regions() -> Case:
    """The area check on seeds nobody chose: six random points of the office's free space."""
    free, _, bounds, _, _, _ = office_configuration_space()
    return _against_drake(obstacle_edges(free), bounds, _random_free_seeds(free, 6),
                          "random seeds")


@register("regions-cover-office", repeat=3)
def whole_cover() -> Case:
    free, _, bounds, seeds, start, _ = office_configuration_space()
    result = iris.cover(free, seeds, bounds, origin=start)
    graph = iris.region_graph(result.regions)
    return Case(size=(f"{len(seeds):,} places, {len(result.regions)} regions, "
                      f"{graph.number_of_edges()} edges, {result.covered_fraction:.1%} covered"),
                run=lambda: iris.cover(free, seeds, bounds, origin=start))


@register("regions-graph-office", repeat=5)
def graph() -> Case:
    free, _, bounds, seeds, start, _ = office_configuration_space()
    result = iris.cover(free, seeds, bounds, origin=start)
    return Case(size=f"{len(result.regions)} regions",
                run=lambda: iris.region_graph(result.regions))

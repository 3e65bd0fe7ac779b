"""Safe-region benchmarks on the office: one IRIS region, the whole cover cold, the region graph.

Targets (issue 11): one region under 0.1 s, the cover under 10 s. When pydrake is importable (the
``bench`` extra), Drake's ``Iris`` on the same obstacles, seed and bounds is the baseline, and the
size column gives the area ratio of our region to Drake's.
"""

from __future__ import annotations

import functools

import numpy as np
import shapely

from bench.harness import Case, register
from engine import iris, worlds
from engine.dsg import Layer
from engine.geometry import fill_narrow_holes, obstacle_polygons, project_triangles, relevant_faces

__all__ = ["office_configuration_space", "OFFICE_RADIUS", "OFFICE_SEED"]

OFFICE_RADIUS = 0.45
"""The office robot's radius (engine/worlds/office/vehicles.yaml)."""

OFFICE_SEED = np.array([10.0, 8.2])
"""A seed in the south hallway, among door notches and plants."""


@functools.cache
def office_configuration_space(radius: float = OFFICE_RADIUS, height: float = 1.0):
    """The office's configuration space for a round robot, as engine.executive_model builds it.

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


def _drake_iris():
    """Drake's Iris on the same segments as a baseline, or None without pydrake."""
    try:
        from pydrake.geometry.optimization import HPolyhedron, Iris, IrisOptions
    except ImportError:
        return None
    free, _, bounds, _, _, _ = office_configuration_space()
    edges = iris.obstacle_edges(free)
    x0, y0, x1, y1 = bounds
    domain = HPolyhedron.MakeBox([x0, y0], [x1, y1])
    options = IrisOptions()
    options.require_sample_point_is_contained = True
    options.termination_threshold = 1e-2
    obstacles = [segment.T for segment in edges]   # Iris takes each obstacle as 2 x k vertices
    from pydrake.geometry.optimization import VPolytope

    polytopes = [VPolytope(points) for points in obstacles]

    def run():
        return Iris(polytopes, OFFICE_SEED, domain, options)

    return run


@register("regions-iris-one-office", repeat=10)
def one_region() -> Case:
    free, _, bounds, _, _, _ = office_configuration_space()
    edges = iris.obstacle_edges(free)
    ours = iris.iris_region(edges, OFFICE_SEED, bounds)
    drake = _drake_iris()
    size = f"{len(edges):,} obstacle segments, region {ours.area:.2f} m2"
    if drake is not None:
        theirs = drake()
        from pydrake.geometry.optimization import VPolytope

        area = shapely.MultiPoint(VPolytope(theirs).vertices().T).convex_hull.area
        size += f", Drake's {area:.2f} m2 (area ratio {ours.area / area:.3f})"
    return Case(size=size, run=lambda: iris.iris_region(edges, OFFICE_SEED, bounds),
                baseline_name="Drake Iris" if drake else None, baseline=drake)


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

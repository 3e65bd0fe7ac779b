"""Trajectory benchmarks on the office: the six hallway plants by the region-graph planner, and
the thesis' MILP on one leg of at most 10 regions and 30 steps.

Targets (issue 11): the tour under 3 s; the MILP's time and gap are reported. When pydrake is
importable (the ``bench`` extra), Drake's ``GcsTrajectoryOptimization`` over the same regions and
region graph, from each leg's start to the point our trajectory arrives at, is the tour's
baseline, and the size column gives the ratio of our path length to Drake's.
"""

from __future__ import annotations

import functools

import numpy as np

from bench.harness import Case, register
from bench.regions import office_configuration_space
from engine.motion import iris
from engine.motion import trajectory as tr
import engine.motion.legs
from engine.motion.legs import ConvexLeg, LegSolution, State
from engine.motion.geometry import interest_region
from engine.scene.query import SceneIndex, ask
from engine.motion.vehicles import load_vehicles
from engine.scene.worlds import load_world, vehicles_path


@functools.cache
def _office_tour():
    free, _, bounds, seeds, start, _ = office_configuration_space()
    cover = iris.cover(free, seeds, bounds, origin=start)
    graph = iris.region_graph(cover.regions)
    scene = load_world("office")
    plants = ask(SceneIndex(scene), "plants in hallway?").objects
    waypoints = []
    for plant in plants:
        box = scene.nodes[plant.id].box
        waypoints.append(tr.Waypoint(plant.name, interest_region(np.array(box.min),
                                                                 np.array(box.max), 0.5),
                                     0.0, 3600.0, 10.0))
    vehicle = load_vehicles(vehicles_path("office"))[0]
    return cover.regions, graph, State(start), tuple(waypoints), vehicle, bounds


def _legs(trajectory: tr.Trajectory) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Each leg's start, arrival point and sampled path length."""
    legs, begin = [], 0.0
    for arrive, leave in zip(trajectory.arrivals, trajectory.departures):
        inside = (trajectory.times >= begin - 1e-9) & (trajectory.times <= arrive + 1e-9)
        points = trajectory.positions[inside]
        legs.append((points[0], points[-1],
                     float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())))
        begin = leave
    return legs


def _drake_tour(regions, graph, legs, vehicle):
    """GcsTrajectoryOptimization per leg over the same regions, or None without pydrake."""
    try:
        from pydrake.geometry.optimization import GraphOfConvexSetsOptions, HPolyhedron, Point
        from pydrake.planning import GcsTrajectoryOptimization
    except ImportError:
        return None
    sets = [HPolyhedron(r.A, r.b) for r in regions]
    index = {r.id: k for k, r in enumerate(regions)}
    pairs = [(index[i], index[j]) for i, j in graph.edges] + [
        (index[j], index[i]) for i, j in graph.edges]

    def run() -> list[float]:
        lengths = []
        for begin, end, _ in legs:
            gcs = GcsTrajectoryOptimization(2)
            main = gcs.AddRegions(sets, pairs, order=3, h_min=1e-3, h_max=60.0)
            source = gcs.AddRegions([Point(begin)], order=0)
            target = gcs.AddRegions([Point(end)], order=0)
            gcs.AddEdges(source, main)
            gcs.AddEdges(main, target)
            gcs.AddPathLengthCost()
            gcs.AddTimeCost()
            gcs.AddVelocityBounds(vehicle.velocity_bounds[:, 0], vehicle.velocity_bounds[:, 1])
            options = GraphOfConvexSetsOptions()
            options.max_rounded_paths = 5
            path, result = gcs.SolvePath(source, target, options)
            if not result.is_success():
                lengths.append(float("nan"))
                continue
            times = np.linspace(path.start_time(), path.end_time(), 400)
            points = np.array([path.value(t).ravel() for t in times])
            lengths.append(float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum()))
        return lengths

    return run


@register("trajectory-office-region-graph", repeat=3)
def office_tour() -> Case:
    regions, graph, start, waypoints, vehicle, bounds = _office_tour()

    def run() -> tr.TrajectoryResult:
        return tr.plan_trajectory(regions, graph, start, waypoints, vehicle, bounds=bounds,
                                  end_window=(0.0, 3600.0))

    result = run()
    legs = _legs(result.trajectory)
    ours = sum(length for _, _, length in legs)
    size = (f"{len(waypoints)} legs, {len(regions)} regions, {result.status.value}, "
            f"{result.trajectory.times[-1]:.1f} s mission, {ours:.1f} m path")
    drake = _drake_tour(regions, graph, legs, vehicle)
    if drake is not None:
        theirs = float(np.nansum(drake()))
        size += f", Drake GCS {theirs:.1f} m (length ratio {ours / theirs:.3f})"
    return Case(size=size, run=run, baseline_name="Drake GcsTrajectoryOptimization"
                if drake else None, baseline=drake)


@register("trajectory-milp-leg-office", repeat=1)
def milp_leg() -> Case:
    regions, graph, start, waypoints, vehicle, bounds = _office_tour()
    target = waypoints[0].target
    sequence, lengths, _ = tr.region_path(regions, graph, start.position, target)
    chosen = tr.milp_regions(regions, graph, sequence, 10)
    convex = tr.plan_trajectory(regions, graph, start, waypoints[:1], vehicle, bounds=bounds)
    duration = convex.legs[0].duration * 1.1
    steps = 30

    def run() -> LegSolution:
        return engine.motion.legs.milp_leg(chosen, graph, start, target, steps, duration / steps,
                                           vehicle, bounds, time_limit=10.0)

    solution = run()
    # Under the time limit on a loaded machine the MILP may stop with no incumbent: no objective.
    objective = "none" if solution.objective is None else f"{solution.objective:.3f}"
    gap = "n/a" if solution.mip_gap is None else f"{solution.mip_gap:.2%}"
    size = (f"{len(chosen)} regions, {steps} steps, {duration:.1f} s leg, "
            f"{solution.status.value}, objective {objective}, MIP gap {gap}")
    leg = ConvexLeg(regions, sequence, start, target, steps, vehicle, bounds)
    return Case(size=size, run=run, baseline_name="region-graph LP, same leg",
                baseline=lambda: leg.best(duration, leg.allocation(lengths)))

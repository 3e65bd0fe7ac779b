"""Trajectories through safe regions, checked against the geometry with shapely and against
the dynamics from the samples themselves."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point

from engine.motion import iris
from engine.motion import trajectory as tr
from engine.motion.iris_region import iris_region
from engine.motion.legs import State, Status, convex_leg, milp_leg
from engine.motion.trajectory import Method, Waypoint
from engine.motion.vehicles import Vehicle
from engine.planning.tpn import Fluent

RADIUS = 0.2
VEHICLE = Vehicle("robot", np.array([[-2.0, 2.0], [-1.5, 1.5]]), np.array([[-1.0, 1.0], [-0.8, 0.8]]),
                  RADIUS, 1.0, (Fluent("location", "robot"),))


def _check(result: tr.TrajectoryResult, regions, obstacles, vehicle: Vehicle = VEHICLE,
           radius: float = RADIUS, slack: float = 1e-6) -> tr.Trajectory:
    """Every sample, straight segment and parabola is in a safe region, far enough from every
    undilated obstacle; the samples obey the dynamics and the bounds."""
    assert result.status.solved, result.message
    t = result.trajectory
    by_id = {r.id: r for r in regions}
    union = shapely.union_all([r.polygon for r in regions]).buffer(1e-7)
    walls = shapely.union_all(list(obstacles))
    steps = np.diff(t.times)
    assert (steps > 0).all()
    for i in range(len(t.times) - 1):
        segment = LineString(t.positions[i:i + 2]) if steps[i] and not np.allclose(
            t.positions[i], t.positions[i + 1]) else Point(t.positions[i])
        assert union.covers(segment)
        # The fixtures' free space is shapely's buffer of the walls, whose arcs are chords (16
        # a quarter circle): at a corner it lies up to radius * (1 - cos(pi / 64)) too close.
        assert segment.distance(walls) >= radius * math.cos(math.pi / 64) - slack
        tau = np.linspace(0, steps[i], 9)[:, None]
        arc = t.positions[i] + t.velocities[i] * tau + t.accelerations[i] * tau ** 2 / 2
        assert by_id[t.regions[i]].contains(arc, tolerance=1e-6).all()
        # the samples follow the double integrator with the held acceleration
        assert np.allclose(arc[-1], t.positions[i + 1], atol=1e-5)
        assert np.allclose(t.velocities[i] + t.accelerations[i] * steps[i], t.velocities[i + 1],
                           atol=1e-5)
        if t.regions[i] != t.regions[i + 1]:   # a change of region happens in the intersection
            assert by_id[t.regions[i]].contains(t.positions[i + 1], tolerance=1e-6).all()
            assert by_id[t.regions[i + 1]].contains(t.positions[i + 1], tolerance=1e-6).all()
    # Each step's middle Bezier control point: with the step's two samples it spans a triangle
    # that holds the whole parabola.
    middles = t.positions[:-1] + t.velocities[:-1] * steps[:, None] / 2
    for i, middle in enumerate(middles):   # the parabola's hull: both samples and this point
        assert by_id[t.regions[i]].contains(middle, tolerance=1e-6).all()
    assert (t.velocities >= vehicle.velocity_bounds[:, 0] - 1e-6).all()
    assert (t.velocities <= vehicle.velocity_bounds[:, 1] + 1e-6).all()
    assert (t.accelerations >= vehicle.accel_bounds[:, 0] - 1e-6).all()
    assert (t.accelerations <= vehicle.accel_bounds[:, 1] + 1e-6).all()
    return t


def _at(t: tr.Trajectory, when: float) -> np.ndarray:
    return np.array([np.interp(when, t.times, t.positions[:, k]) for k in (0, 1)])


def _check_visits(t: tr.Trajectory, waypoints) -> None:
    for k, waypoint in enumerate(waypoints):
        arrive, leave = t.arrivals[k], t.departures[k]
        assert waypoint.earliest - 1e-6 <= arrive <= waypoint.latest + 1e-6
        assert leave - arrive == pytest.approx(waypoint.dwell)
        inside = (t.times >= arrive - 1e-9) & (t.times <= leave + 1e-9)
        assert inside.any()
        for when in (arrive, leave, *t.times[inside]):
            assert waypoint.target.buffer(1e-6).covers(Point(_at(t, when)))
        assert np.allclose(t.velocities[inside], 0, atol=1e-6)


@pytest.fixture(scope="module")
def two_rooms():
    """Two rooms joined by a door, with a pillar; the regions cover the configuration space."""
    walls = [shapely.box(4.8, 0, 5.2, 3.5), shapely.box(4.8, 4.5, 5.2, 8), shapely.box(2, 2, 3, 3)]
    bounds = (0.0, 0.0, 10.0, 8.0)
    dilated = shapely.union_all([w.buffer(RADIUS) for w in walls])
    room = shapely.box(*bounds).buffer(-RADIUS, join_style="mitre")
    free = room.difference(dilated)
    cover = iris.cover(free, np.array([[1.0, 1.0], [7.0, 6.0], [5.0, 4.0]]), bounds,
                       target_fraction=0.9)
    return cover.regions, iris.region_graph(cover.regions), walls, bounds


def test_two_rooms_tour_is_safe_and_on_time(two_rooms) -> None:
    regions, graph, walls, bounds = two_rooms
    waypoints = [Waypoint("far", shapely.box(8, 6, 9, 7), 5, 60, 3.0),
                 Waypoint("back", shapely.box(1, 5, 2, 6), 0, 120, 2.0)]
    result = tr.plan_trajectory(regions, graph, State(np.array([1.0, 1.0])), waypoints, VEHICLE,
                                bounds=bounds)
    assert result.method is Method.REGION_GRAPH and result.status is Status.OPTIMAL
    t = _check(result, regions, walls)
    _check_visits(t, waypoints)
    assert len(result.legs) == 2 and all(leg.status is Status.OPTIMAL for leg in result.legs)


def test_a_leg_solved_again_is_the_leg_a_fresh_solve_gives(two_rooms, monkeypatch) -> None:
    """The memo of solved legs answers only the problem it solved: the same tour under another
    deadline, answered from it, equals a solve from nothing; another vehicle is solved anew."""
    regions, graph, walls, bounds = two_rooms
    waypoints = [Waypoint("far", shapely.box(8, 6, 9, 7), 5, 60, 3.0),
                 Waypoint("back", shapely.box(1, 5, 2, 6), 0, 120, 2.0)]
    start = State(np.array([1.0, 1.0]))
    monkeypatch.setattr(tr, "_SOLVED_LEGS", type(tr._SOLVED_LEGS)())
    fresh = tr.plan_trajectory(regions, graph, start, waypoints, VEHICLE, bounds=bounds)
    assert len(tr._SOLVED_LEGS) == 2
    again = tr.plan_trajectory(regions, graph, start, waypoints, VEHICLE, bounds=bounds,
                               end_window=(0, 500))
    assert len(tr._SOLVED_LEGS) == 2   # both legs answered from the memo
    assert [leg.duration for leg in again.legs] == [leg.duration for leg in fresh.legs]
    assert np.array_equal(again.trajectory.positions, fresh.trajectory.positions)
    assert np.array_equal(again.trajectory.times, fresh.trajectory.times)
    _check(again, regions, walls)
    slower = Vehicle("robot", VEHICLE.accel_bounds / 2, VEHICLE.velocity_bounds, RADIUS, 1.0,
                     VEHICLE.rmpl_vars)
    slow = tr.plan_trajectory(regions, graph, start, waypoints, slower, bounds=bounds)
    assert len(tr._SOLVED_LEGS) == 4 and slow.legs[0].duration > fresh.legs[0].duration
    _check(slow, regions, walls, vehicle=slower)


def test_a_late_window_makes_the_vehicle_wait_and_arrive_when_it_opens(two_rooms) -> None:
    regions, graph, walls, bounds = two_rooms
    waypoints = [Waypoint("later", shapely.box(1, 5, 2, 6), 40, 60, 1.0)]
    result = tr.plan_trajectory(regions, graph, State(np.array([1.0, 1.0])), waypoints, VEHICLE,
                                bounds=bounds, end_window=(50, 100))
    t = _check(result, regions, walls)
    _check_visits(t, waypoints)
    assert t.arrivals[0] == pytest.approx(40)
    assert t.times[-1] == pytest.approx(50)
    assert np.allclose(t.positions[t.times <= 40 - result.legs[0].duration], [1.0, 1.0])


def test_an_impossible_window_names_the_leg_and_the_shortfall(two_rooms) -> None:
    regions, graph, _, bounds = two_rooms
    start = State(np.array([1.0, 1.0]))
    near = Waypoint("near", shapely.box(1, 5, 2, 6), 0, 100, 4.0)
    relaxed = tr.plan_trajectory(regions, graph, start,
                                 [near, Waypoint("far", shapely.box(8, 6, 9, 7), 0, 1000, 0)],
                                 VEHICLE, bounds=bounds)
    needed = relaxed.trajectory.arrivals[1]
    result = tr.plan_trajectory(regions, graph, start,
                                [near, Waypoint("far", shapely.box(8, 6, 9, 7), 0, 10, 0)],
                                VEHICLE, bounds=bounds)
    assert result.status is Status.INFEASIBLE and result.trajectory is None
    assert result.infeasible_leg == 1
    assert result.shortfall == pytest.approx(needed - 10)
    assert "leg 2 to far" in result.message and f"{needed - 10:.1f} s" in result.message

    late = tr.plan_trajectory(regions, graph, start, [near], VEHICLE, bounds=bounds,
                              end_window=(0, 3))
    assert late.status is Status.INFEASIBLE and "latest end" in late.message


def test_an_unreachable_target_is_no_path(two_rooms) -> None:
    regions, graph, _, bounds = two_rooms
    result = tr.plan_trajectory(regions, graph, State(np.array([1.0, 1.0])),
                                [Waypoint("inside the pillar", shapely.box(2.3, 2.3, 2.7, 2.7),
                                          0, 100)], VEHICLE, bounds=bounds)
    assert result.status is Status.NO_PATH and result.infeasible_leg == 0


def test_both_formulations_agree_on_a_leg_of_the_same_duration(two_rooms) -> None:
    regions, graph, walls, bounds = two_rooms
    start, target = State(np.array([1.0, 1.0])), shapely.box(8, 6, 9, 7)
    sequence, lengths, _ = tr.region_path(regions, graph, start.position, target)
    convex = convex_leg(regions, sequence, lengths, start, target, 20, 1.1, VEHICLE, bounds)
    # The MILP gets the shortest path's regions only (the convex leg's), a problem HiGHS solves
    # to optimality in well under a second, and no time limit: its verdict is the optimum's on
    # any machine, however loaded. The whole cover's MILP hit 10 s on a busy machine.
    milp = milp_leg(tr.milp_regions(regions, graph, sequence, len(sequence)), graph, start,
                       target, 20, 1.1, VEHICLE, bounds, time_limit=math.inf)
    assert convex.status is Status.OPTIMAL and milp.status is Status.OPTIMAL
    assert milp.mip_gap is not None and milp.mip_gap <= 1e-3
    # The MILP also chooses the regions and the switching steps, so it is never worse.
    assert milp.objective <= convex.objective + 1e-6
    assert convex.objective == pytest.approx(milp.objective, rel=0.03)
    for solution in (convex, milp):
        assert np.allclose(solution.positions[0], start.position)
        assert target.buffer(1e-6).covers(Point(solution.positions[-1]))
        ends = np.linalg.norm(np.diff(solution.positions, axis=0), axis=1).sum()
        assert ends == pytest.approx(np.linalg.norm(np.diff(convex.positions, axis=0),
                                                    axis=1).sum(), rel=0.05)


def test_both_formulations_plan_the_same_tour_round_a_corner(corner) -> None:
    regions, graph, wall = corner
    waypoints = [Waypoint("top", shapely.box(3.2, 3.2, 3.8, 3.8), 0, 60, 2.0)]
    results = [tr.plan_trajectory(regions, graph, State(np.array([0.5, 0.5])), waypoints, VEHICLE,
                                  bounds=(0, 0, 4, 4), method=method, time_limit=math.inf)
               for method in Method]
    undilated = wall.buffer(-RADIUS, join_style="mitre")   # the wall the robot's disc grew
    for result, method in zip(results, Method):
        assert result.method is method and result.trajectory.method is method
        _check(result, regions, [undilated])
        _check_visits(result.trajectory, waypoints)
    convex, milp = results[1], results[0]
    assert milp.legs[0].mip_gap is not None
    assert milp.trajectory.arrivals[0] == pytest.approx(convex.trajectory.arrivals[0], rel=0.1)


@pytest.fixture(scope="module")
def corner():
    """An L-shaped corridor round a wall corner at (3, 1): regions are its two arms."""
    arms = [iris_region(np.zeros((0, 2, 2)), np.array([1.0, 0.5]), (0, 0, 4, 1)),
            iris_region(np.zeros((0, 2, 2)), np.array([3.5, 2.0]), (3, 0, 4, 4),
                        region_id=1)]
    return arms, iris.region_graph(arms), shapely.box(0, 1, 3, 4)


def test_the_corner_rule_forbids_cutting_the_corner(corner) -> None:
    """Thesis figures 5.1 and 5.2: in 6 s with 5 steps, only cutting the corner is fast enough."""
    regions, graph, wall = corner
    start, target = State(np.array([0.5, 0.5])), shapely.box(3.2, 3.2, 3.8, 3.8)
    args = (regions, graph, start, target, 5, 6.0 / 5, VEHICLE, (0, 0, 4, 4))
    loose = milp_leg(*args, corner_rule=False, time_limit=math.inf)
    assert loose.status is Status.OPTIMAL
    assert all(any(r.contains(p, 1e-7).all() for r in regions)
               for p in loose.positions)              # every sample is in a region ...
    crossings = [LineString(loose.positions[i:i + 2]).intersection(wall).length
                 for i in range(5)]
    assert max(crossings) > 0.05                          # ... but a segment crosses the wall
    assert milp_leg(*args, time_limit=math.inf).status is Status.INFEASIBLE

    slower = milp_leg(regions, graph, start, target, 8, 8.0 / 8, VEHICLE, (0, 0, 4, 4),
                         time_limit=math.inf)
    assert slower.status is Status.OPTIMAL
    for i in range(8):
        assert LineString(slower.positions[i:i + 2]).intersection(wall).length < 1e-7


def test_csv(two_rooms, tmp_path) -> None:
    regions, graph, _, bounds = two_rooms
    waypoints = [Waypoint("far", shapely.box(8, 6, 9, 7), 0, 60, 3.0)]
    t = tr.plan_trajectory(regions, graph, State(np.array([1.0, 1.0])), waypoints, VEHICLE,
                           bounds=bounds).trajectory
    path = tr.write_csv(t, tmp_path / "trajectory.csv")
    with path.open() as handle:
        rows = list(csv.DictReader(handle))
    assert list(rows[0]) == ["t", "x", "y", "vx", "vy", "ax", "ay", "region"]
    assert len(rows) == len(t.times)
    assert np.allclose([float(r["x"]) for r in rows], t.positions[:, 0], atol=1e-4)
    assert [int(r["region"]) for r in rows] == t.regions.tolist()


@pytest.fixture(scope="module")
def office():
    from bench.regions import office_configuration_space
    from engine.motion.geometry import interest_region
    from engine.scene.query import SceneIndex, ask
    from engine.motion.vehicles import load_vehicles
    from engine.scene.worlds import load_world, vehicles_path

    free, dilated, bounds, seeds, start, obstacles = office_configuration_space()
    cover = iris.cover(free, seeds, bounds, origin=start)
    scene = load_world("office")
    plants = ask(SceneIndex(scene), "plants in hallway?").objects
    boxes = [scene.nodes[p.id].box for p in plants]
    waypoints = [Waypoint(p.name, interest_region(np.array(b.min), np.array(b.max), 0.5),
                          0, 3600, 10.0) for p, b in zip(plants, boxes)]
    vehicle = load_vehicles(vehicles_path("office"))[0]
    return cover.regions, iris.region_graph(cover.regions), obstacles, bounds, start, waypoints, \
        vehicle


@pytest.mark.slow
def test_office_tour_of_the_six_hallway_plants(office) -> None:
    regions, graph, obstacles, bounds, start, waypoints, vehicle = office
    assert len(waypoints) == 6
    result = tr.plan_trajectory(regions, graph, State(start), waypoints, vehicle, bounds=bounds,
                                end_window=(0, 3600))
    assert result.status is Status.OPTIMAL, result.message
    # buffer() draws the robot's disc as a 32-gon: the dilated walls sit up to 2.2 mm closer
    from bench.regions import OFFICE_RADIUS

    t = _check(result, regions, obstacles, vehicle, OFFICE_RADIUS, slack=3e-3)
    _check_visits(t, waypoints)


def test_bad_tours_are_refused_with_the_waypoint_named(two_rooms) -> None:
    regions, graph, _, bounds = two_rooms
    start = State(np.array([1.0, 1.0]))
    box = shapely.box(8, 6, 9, 7)
    cases = [([Waypoint("w", box, 10, 5)], {}, "waypoint 1 \\(w\\): its window \\[10, 5\\]"),
             ([Waypoint("w", box, 0, 5, -1)], {}, "dwell must not be negative"),
             ([Waypoint("w", shapely.Polygon(), 0, 5)], {}, "no area"),
             ([], {"end_window": (5, 1)}, "end window")]
    for waypoints, extra, message in cases:
        with pytest.raises(tr.TrajectoryInputError, match=message):
            tr.plan_trajectory(regions, graph, start, waypoints, VEHICLE, bounds=bounds, **extra)
    with pytest.raises(tr.TrajectoryInputError, match="no safe regions"):
        tr.plan_trajectory([], graph, start, [], VEHICLE)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(st.floats(0.5, 9.0), st.floats(0.5, 7.0), st.floats(0.0, 40.0), st.floats(0.0, 5.0))
def test_random_targets_are_reached_safely_or_refused_for_a_reason(two_rooms, x, y, opens,
                                                                   dwell) -> None:
    regions, graph, walls, bounds = two_rooms
    target = shapely.box(x - 0.4, y - 0.4, x + 0.4, y + 0.4)
    waypoints = [Waypoint("random", target, opens, opens + 30, dwell)]
    result = tr.plan_trajectory(regions, graph, State(np.array([1.0, 1.0])), waypoints, VEHICLE,
                                bounds=bounds)
    reachable = shapely.union_all([r.polygon for r in regions])
    if result.status is Status.NO_PATH:
        # only a target the regions barely touch may be unreachable
        assert target.intersection(reachable).area < 1e-3
        return
    t = _check(result, regions, walls)
    _check_visits(t, waypoints)


def test_solving_a_milp_prints_nothing() -> None:
    """HiGHS' banner would corrupt `--json` output on stdout; the engine keeps stdout clean."""
    import subprocess
    import sys

    program = """
import numpy as np, shapely
from engine.motion import iris
from engine.motion.iris_region import iris_region
from engine.motion.legs import State, Status, milp_leg
from engine.motion.vehicles import Vehicle
from engine.planning.tpn import Fluent
vehicle = Vehicle("r", np.array([[-2, 2], [-2, 2.0]]), np.array([[-1, 1], [-1, 1.0]]), 0.2, 1.0, ())
region = iris_region(np.zeros((0, 2, 2)), np.array([1.0, 1.0]), (0, 0, 4, 4))
solution = milp_leg([region], iris.region_graph([region]), State(np.array([1.0, 1.0])),
                    shapely.box(3, 3, 3.5, 3.5), 10, 0.6, vehicle, (0, 0, 4, 4))
assert solution.status is Status.OPTIMAL, solution.status
"""
    done = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout == ""


def test_the_milp_time_limit_is_reported_not_raised(two_rooms) -> None:
    regions, graph, _, bounds = two_rooms
    start, target = State(np.array([1.0, 1.0])), shapely.box(8, 6, 9, 7)
    # No time at all: HiGHS stops before it can prove an optimum on any machine (0.01 s was
    # enough for a fast one to finish).
    solution = milp_leg(regions, graph, start, target, 30, 0.8, VEHICLE, bounds,
                           time_limit=0.0)
    assert solution.status in (Status.TIMEOUT, Status.FEASIBLE)
    if solution.status is Status.TIMEOUT:
        assert solution.positions is None
    else:
        assert solution.mip_gap is not None and solution.mip_gap > 1e-3

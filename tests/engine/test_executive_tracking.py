"""Tracking a planned trajectory through safe regions, the regions a closed door cuts, and the
planner's schedule replans, each checked by shapely, plain arithmetic or the QSP's own numbers."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, box

from grammar.parse import parse, parse_file

from engine.scene import worlds
from engine.planning.domain import build_domain
from engine.motion.iris import region_graph
from engine.motion.iris_region import SafeRegion, halfspaces
from engine.motion.mpc import Tracker
from engine.planning.kinds import PlanStatus
from engine.execution.monitoring import Concern, Monitor
from engine.execution.replanning import RemainingStep, reschedule
from engine.execution.simulation import SimulatedVehicle
from engine.execution.tracking import Leg, MoveTarget, RegionMap, cut_legs, replan_legs
from engine.motion.trajectory import region_path
from engine.planning.values import Symbol
from engine.motion.vehicles import load_vehicles

BOUNDS = np.array([[-2.0, 2.0], [-2.0, 2.0]])
(ROBOT,) = load_vehicles(worlds.vehicles_path())


def _region(region_id: int, polygon) -> SafeRegion:
    vertices = np.asarray(shapely.geometry.polygon.orient(polygon, 1.0).exterior.coords)[:-1]
    A, b = halfspaces(vertices)
    centre = np.asarray(polygon.centroid.coords[0])
    return SafeRegion(region_id, A, b, vertices, float(polygon.area), centre, np.eye(2) * 0.1,
                      centre)


# An L-shaped corridor: east along y in [0, 1], then north along x in [5, 6]; the block
# x < 5, y > 1 is the obstacle a corner cut would cross.
CORRIDOR = [_region(0, box(0, 0, 6, 1)), _region(1, box(5, 0, 6, 6))]
BLOCK = box(-1, 1, 5, 7)


def _corner_leg():
    regions = RegionMap(CORRIDOR, region_graph(CORRIDOR), clearance=0.0)
    result = replan_legs(regions, np.array([0.5, 0.5]), np.zeros(2),
                         [MoveTarget("north end", box(5.2, 5.0, 5.8, 5.8))], ROBOT,
                         (0, 0, 6, 6), step=0.5)
    assert result.status.solved, result.message
    (leg,) = cut_legs(result.trajectory)
    return regions, leg


def test_a_leg_is_the_trajectory_between_samples_exactly():
    _, leg = _corner_leg()
    positions, velocities, owners = leg.at(leg.times)
    assert np.allclose(positions, leg.positions) and np.allclose(velocities, leg.velocities)
    # Independent: integrate the velocities finely (trapezoid) and land on the same positions.
    t = np.linspace(0, leg.duration, 4001)
    p, v, _ = leg.at(t)
    integrated = p[0] + np.concatenate([[0.0 * v[0]], np.cumsum(
        (v[1:] + v[:-1]) / 2 * np.diff(t)[:, None], axis=0)])
    assert np.abs(integrated - p).max() < 1e-3
    assert np.allclose(leg.goal, leg.positions[-1]) and np.allclose(velocities[-1], 0)
    assert set(owners.tolist()) <= {0, 1}


def test_the_tracker_follows_the_leg_round_the_corner_inside_the_regions():
    regions, leg = _corner_leg()
    n, dt = 15, 0.1
    tracker = Tracker(BOUNDS, BOUNDS, dt, n, rows=2 * (regions.max_rows + 2))
    vehicle = SimulatedVehicle(leg.start, BOUNDS, BOUNDS)
    path = [vehicle.state.position]
    for k in range(int(leg.duration / dt) + 40):
        s = vehicle.state
        positions, velocities, owners = leg.at(k * dt + dt * np.arange(n + 1))
        normals, offsets = regions.rows(owners, tracker.rows)
        command = tracker.solve(s.position, s.velocity, positions[1:], velocities[1:], normals,
                                offsets)
        assert command is not None
        predicted = tracker.predicted()[1:]
        # Each predicted position keeps to the half-planes it was given.
        excess = np.einsum("nrk,nk->nr", normals, predicted) - offsets
        assert excess.max() < 1e-5 and tracker.outside() < 1e-5
        path.append(vehicle.advance(command, dt).position)
    assert np.linalg.norm(vehicle.state.position - leg.goal) < 0.05
    # Independent: the whole driven path stays in the corridor, never across the block.
    line = LineString(np.array(path))
    assert not line.intersects(BLOCK.buffer(-0.01))
    assert line.within(shapely.union_all([box(0, 0, 6, 1), box(5, 0, 6, 6)]).buffer(0.01))


def test_the_tracker_still_answers_outside_every_region_and_steers_back():
    regions, leg = _corner_leg()
    tracker = Tracker(BOUNDS, BOUNDS, 0.1, 15, rows=2 * (regions.max_rows + 2))
    positions, velocities, owners = leg.at(0.1 * np.arange(16))
    normals, offsets = regions.rows(owners, tracker.rows)
    pushed = np.array([0.5, 1.3])      # inside the block, outside both regions
    command = tracker.solve(pushed, np.zeros(2), positions[1:], velocities[1:], normals, offsets)
    assert command is not None and command[1] < 0 and tracker.outside() > 0


def test_a_closed_door_cuts_the_regions_it_meets_and_the_graph_follows():
    hall = [_region(0, box(0, 0, 10, 2)), _region(1, box(8, 0, 10, 8))]
    regions = RegionMap(hall, region_graph(hall), clearance=0.3)
    door = box(4.0, 1.5, 5.0, 2.5)              # pokes into the hall from its north wall
    changed = regions.close(door)
    assert changed == (0,)
    blocked = door.buffer(0.3)
    for region in regions.regions:
        assert region.polygon.intersection(blocked).area < 1e-9
        assert (region.contains(region.vertices, 1e-7)).all()
    # The hall still runs past the door, below it.
    target = box(9.0, 6.0, 9.8, 7.5)
    assert region_path(regions.regions, regions.graph, np.array([1.0, 0.5]), target) is not None
    for i, j in regions.graph.edges:
        overlap = regions.by_id[i].polygon.intersection(regions.by_id[j].polygon)
        assert overlap.area > 0.01
    # A door across the whole hall cuts it in two.
    regions.close(box(4.0, -1.0, 5.0, 3.0))
    assert region_path(regions.regions, regions.graph, np.array([1.0, 0.5]), target) is None
    assert np.array_equal(regions.holding(np.array([9.0, 1.0])),
                          [r.id for r in regions.regions if r.contains(np.array([9.0, 1.0]))[0]])


@pytest.fixture(scope="module")
def office_domain():
    programs = [parse_file(worlds.domain_path())]
    state = parse("(define-initial-state s () (:objects (plant-1 (make-instance 'plant "
                  ":location 11)) (robot1 (make-instance 'robot :id 1 :location 10))))", "s.rmpl")
    return programs, build_domain([*programs, state])


def test_a_schedule_replan_plans_what_is_left_from_the_world_now(office_domain):
    programs, domain = office_domain
    world = {"plant-1": {"location": 11, "watered": False}, "robot1": {"id": 1, "location": 10}}
    steps = [RemainingStep("move", (Symbol("robot1"), 11), 5.0),
             RemainingStep("water", (Symbol("robot1"), Symbol("plant-1")))]
    outcome = reschedule(programs, domain, world, steps, 100.0, "replan-1.rmpl")
    assert outcome.result.status is PlanStatus.OK, outcome.result.conflict
    qsp = outcome.result.qsp
    move, water = sorted(qsp.episodes, key=lambda e: e.activity)
    assert (move.activity, water.activity) == ("move", "water")
    windows = {e.id: e for e in qsp.events}
    assert windows[move.end].earliest >= 5.0 - 1e-9                 # the leg's time
    assert windows[water.start].earliest >= windows[move.end].earliest - 1e-9
    assert windows[qsp.end].latest <= 100.0 + 1e-9
    assert "(robot1 (make-instance 'robot :id 1 :location 10))" in outcome.text


def test_a_schedule_replan_with_too_little_time_left_fails_with_the_planners_reason(
        office_domain):
    programs, domain = office_domain
    world = {"plant-1": {"location": 11, "watered": False}, "robot1": {"id": 1, "location": 10}}
    steps = [RemainingStep("move", (Symbol("robot1"), 11), 5.0,
                           "the new 5.00 m leg to plant-1 at 1.00 m/s"),
             RemainingStep("water", (Symbol("robot1"), Symbol("plant-1")))]
    outcome = reschedule(programs, domain, world, steps, 6.0, "replan-1.rmpl")
    assert outcome.result.status is PlanStatus.INFEASIBLE
    explanation = outcome.result.conflict.explanation
    assert "at most 6 s" in explanation
    # The move is named as the move, its bound by its reason (as a mission's legs are), not as
    # a bound of main.
    assert "the move needs at least 5 s" in explanation and "main needs" not in explanation
    sources = {item.source for item in outcome.result.conflict.items}
    assert "the new 5.00 m leg to plant-1 at 1.00 m/s" in sources, sources


def test_the_monitor_finds_a_drift_a_weaker_actuator_and_a_late_move_and_sees_a_door_once():
    # A straight leg east at 1 m/s: 4 m in 4 s.
    times = np.arange(5.0)
    leg = Leg(times, np.column_stack([times, np.zeros(5)]),
              np.array([[1.0, 0.0]] * 4 + [[0.0, 0.0]]), np.zeros((5, 2)), np.zeros(5, dtype=int))
    monitor = Monitor(0.5, 3.0, 2.0, 2.0, {"a/b": box(10, -1, 11, 1)})
    on_time = (1.0, 10.0)
    assert monitor.check(leg, "(move)", np.array([1.0, 0.2]), *on_time) is None
    off = monitor.check(leg, "(move)", np.array([1.0, 0.8]), *on_time)
    assert off.concern is Concern.OFF_PATH and off.reason.startswith("0.80 m off the path of")
    # At 1 s with 3 s of leg left, a window that closes at 3.5 s is overrun.
    late = monitor.check(leg, "(move)", np.array([1.0, 0.0]), 1.0, 3.5)
    assert late.concern is Concern.LATE and "needs 3.0 s more" in late.reason
    for _ in range(5):
        monitor.observe_actuator(np.array([1.0, 0.0]), np.array([0.5, 0.0]), np.zeros(2))
    weaker = monitor.check(leg, "(move)", np.array([1.0, 0.0]), *on_time)
    assert weaker.concern is Concern.WEAKER_ACTUATOR and monitor.believed_fraction == 0.5
    assert monitor.check(leg, "(move)", np.array([1.0, 0.0]), *on_time) is None
    assert monitor.closed_text() == ""
    assert monitor.door_in_sight(np.zeros(2)) is None
    assert monitor.door_in_sight(np.array([8.0, 0.0])).name == "a/b"
    assert monitor.door_in_sight(np.array([8.0, 0.0])) is None
    assert monitor.closed_text() == " (closed: the door a/b)"

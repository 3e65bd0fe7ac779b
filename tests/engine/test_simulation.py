"""The simulated world and the tracker: disturbances, free space and routes, the vehicle, the
objects' state, the safe polygon and the MPC, each checked against shapely or plain arithmetic."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Polygon, box

from engine.mpc import Tracker, safe_polygon
from engine.simulation import (Disturbance, DisturbanceError, DisturbanceKind, FreeSpace,
                               NoRouteError, SimulatedVehicle, WorldState, door_blocker,
                               effect_target, parse_disturbance)

BOUNDS = np.array([[-2.0, 2.0], [-2.0, 2.0]])


# ------------------------------------------------------------------ disturbances


@pytest.mark.parametrize("text, expected", [
    ("noise:0.05", Disturbance(DisturbanceKind.NOISE, 0.05)),
    ("push", Disturbance(DisturbanceKind.PUSH)),
    ("slow:0.5", Disturbance(DisturbanceKind.SLOW, 0.5)),
    ("block:lobby/hallway-south", Disturbance(DisturbanceKind.BLOCK, rooms=("lobby",
                                                                            "hallway-south"))),
])
def test_disturbances_parse_and_print_back(text, expected):
    assert parse_disturbance(text) == expected
    assert str(expected) == text


@pytest.mark.parametrize("text, message", [
    ("wind:3", "unknown disturbance 'wind:3'"),
    ("slow:2", r"fraction must be in \(0, 1\]"),
    ("slow:fast", "slow needs a number"),
    ("noise:-1", "sigma is in metres"),
    ("push:3", "'push' takes no value"),
    ("block:lobby", "block:ROOM/ROOM"),
])
def test_bad_disturbances_are_bad_input_with_a_hint(text, message):
    with pytest.raises(DisturbanceError, match=message):
        parse_disturbance(text)


# ------------------------------------------------------------------ free space


def _walls() -> list[Polygon]:
    """A 10 m square room with a wall across it, a 1.6 m gap at its north end."""
    return [box(-0.2, -0.2, 10.2, 0.0), box(-0.2, 10.0, 10.2, 10.2), box(-0.2, 0.0, 0.0, 10.0),
            box(10.0, 0.0, 10.2, 10.0), box(4.9, 0.0, 5.1, 8.4)]


def test_routes_stay_clear_of_obstacles_by_the_clearance():
    walls = _walls()
    free = FreeSpace(walls, (-1.0, -1.0, 11.0, 11.0), clearance=0.5)
    route = free.route(np.array([2.0, 2.0]), np.array([8.0, 2.0]))
    line = LineString(route)
    assert np.allclose(route[0], [2, 2]) and np.allclose(route[-1], [8, 2])
    assert min(w.distance(line) for w in walls) >= 0.5
    # Through the gap, not through the wall: longer than the straight 6 m, few segments.
    assert line.length > 2 * (8.4 - 2.0) and len(route) <= 6
    assert line.intersects(box(4.9, 8.4, 5.1, 10.0))


def test_no_route_when_the_gap_closes():
    free = FreeSpace(_walls(), (-1.0, -1.0, 11.0, 11.0), clearance=0.5)
    free.close(box(4.9, 8.4, 5.1, 10.0))
    with pytest.raises(NoRouteError):
        free.route(np.array([2.0, 2.0]), np.array([8.0, 2.0]))
    copy = FreeSpace(_walls(), (-1.0, -1.0, 11.0, 11.0), clearance=0.5).copy()
    assert len(copy.route(np.array([2.0, 2.0]), np.array([8.0, 2.0]))) > 2


def test_free_cells_are_clear_of_grown_obstacles():
    walls = _walls()
    free = FreeSpace(walls, (-1.0, -1.0, 11.0, 11.0), clearance=0.5)
    points = np.random.default_rng(0).uniform(-1, 11, (4000, 2))
    ok = free.is_free(points)
    union = shapely.union_all(walls)
    clearance = shapely.distance(shapely.points(points[ok]), union)
    assert (clearance >= 0.5).all()
    assert ok.sum() > 1000


def test_a_goal_inside_a_region_is_found_inside_it():
    free = FreeSpace(_walls(), (-1.0, -1.0, 11.0, 11.0), clearance=0.5)
    region = box(0.0, 4.0, 1.2, 5.0)      # touches the west wall: only its east part is free
    goal = free.nearest_free(np.array([0.1, 4.5]), region)
    assert region.contains(shapely.Point(*goal)) and free.is_free(goal)[0]


def test_a_door_blocker_covers_the_crossing_between_two_rooms(coarse_office):
    door = door_blocker(coarse_office, "lobby", "hallway-south")
    # The lobby's south door is at x = 4 on y = 9.5 (the office floor plan).
    assert door.contains(shapely.Point(4.0, 9.5)) or door.distance(shapely.Point(4.0, 9.5)) < 0.5
    with pytest.raises(DisturbanceError, match="lobby has doors to"):
        door_blocker(coarse_office, "lobby", "office-3")


# ------------------------------------------------------------------ the vehicle


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(-10, 10), st.floats(-10, 10)), min_size=1, max_size=40),
       st.floats(0.1, 1.0))
def test_the_vehicle_keeps_to_its_bounds_whatever_it_is_told(commands, fraction):
    vehicle = SimulatedVehicle(np.zeros(2), BOUNDS, BOUNDS, fraction=fraction)
    for command in commands:
        before = vehicle.state
        after = vehicle.advance(np.array(command), 0.1)
        assert (np.abs(after.velocity) <= 2 * fraction + 1e-9).all()
        assert (np.abs(after.acceleration) <= 2 * fraction + 1e-9).all()
        # Double integrator: position moves by the mean velocity over the step.
        assert np.allclose(after.position - before.position,
                           0.1 * (before.velocity + after.velocity) / 2)
        assert after.time == pytest.approx(before.time + 0.1)


def test_noise_is_seeded():
    def path(seed):
        v = SimulatedVehicle(np.zeros(2), BOUNDS, BOUNDS, noise=0.1,
                             rng=np.random.default_rng(seed))
        return np.array([v.advance(np.zeros(2), 0.1).position for _ in range(20)])
    assert np.array_equal(path(1), path(1))
    assert not np.array_equal(path(1), path(2))
    assert 0 < np.abs(path(1)).max() < 1.0


# ------------------------------------------------------------------ the objects


def test_effects_change_the_world_when_they_happen():
    world = WorldState({"plant-1": {"watered": False}, "robot1": {"location": 5}})
    assert not world.apply("(at :end (= (watered plant-1) t))", "start")
    assert world.get("plant-1", "watered") is False
    assert world.apply("(at :end (= (watered plant-1) t))", "end")
    assert world.apply("(at :end (= (location robot1) 8070450532247929064))", "end")
    assert world.apply("(at :end (= (arrangement chair-1) :tidy))", "end")
    assert world.to_json() == {"chair-1": {"arrangement": ":tidy"},
                               "plant-1": {"watered": True},
                               "robot1": {"location": 8070450532247929064}}
    assert effect_target("(at :end (= (watered plant-1) nil))") == ("plant-1", "watered", False)
    assert effect_target("not an effect") is None


# ------------------------------------------------------------------ tracking


def test_the_safe_polygon_holds_the_vehicle_and_no_blocked_cell():
    walls = _walls()
    free = FreeSpace(walls, (-1.0, -1.0, 11.0, 11.0), clearance=0.5)
    for position in ([2.0, 2.0], [4.2, 9.2], [8.5, 8.5], [1.0, 1.0]):
        p = np.array(position)
        region = safe_polygon(free, p, reach=3.5)
        assert region.contains(p)[0]
        # Independent: the polygon as shapely geometry misses every blocked cell.
        halfplanes = [(n, b) for n, b in zip(region.normals, region.offsets) if np.any(n)]
        corners = np.array(box(p[0] - 10, p[1] - 10, p[0] + 10, p[1] + 10).exterior.coords)[:-1]
        for n, b in halfplanes:
            corners = _clip(corners, n, b)
        polygon = shapely.Polygon(corners)
        assert polygon.area > 0.5
        cells = np.argwhere(free.blocked)
        low = free.origin + cells[:, ::-1] * free.cell
        squares = shapely.box(low[:, 0], low[:, 1], low[:, 0] + free.cell, low[:, 1] + free.cell)
        overlap = shapely.area(shapely.intersection(squares, polygon))
        assert overlap.max() < 1e-9


def _clip(polygon: np.ndarray, n: np.ndarray, b: float) -> np.ndarray:
    """Sutherland-Hodgman: the part of a convex polygon with n.x <= b."""
    out = []
    for i in range(len(polygon)):
        a, c = polygon[i], polygon[(i + 1) % len(polygon)]
        inside_a, inside_c = a @ n <= b, c @ n <= b
        if inside_a:
            out.append(a)
        if inside_a != inside_c:
            t = (b - a @ n) / ((c - a) @ n)
            out.append(a + t * (c - a))
    return np.array(out)


def test_the_tracker_drives_to_a_goal_inside_its_region_and_bounds():
    walls = _walls()
    free = FreeSpace(walls, (-1.0, -1.0, 11.0, 11.0), clearance=0.5)
    tracker = Tracker(BOUNDS, BOUNDS, dt=0.1, horizon=15)
    vehicle = SimulatedVehicle(np.array([2.0, 2.0]), BOUNDS, BOUNDS)
    goal = np.array([3.5, 6.0])
    for _ in range(80):
        s = vehicle.state
        region = safe_polygon(free, s.position, 3.5)
        reference = np.repeat(goal[None, :], 15, axis=0)
        command = tracker.solve(s.position, s.velocity, reference, np.zeros((15, 2)), region)
        assert command is not None
        assert region.contains(tracker.predicted()[1:], slack=1e-5).all()
        vehicle.advance(command, 0.1)
    assert np.linalg.norm(vehicle.state.position - goal) < 0.05
    assert np.linalg.norm(vehicle.state.velocity) < 0.05


def test_the_tracker_refuses_malformed_bounds():
    with pytest.raises(ValueError, match=r"velocity_bounds must be a \(2, 2\) array"):
        Tracker(np.zeros((3, 2)), BOUNDS, dt=0.1)
    with pytest.raises(ValueError, match="positive"):
        Tracker(BOUNDS, BOUNDS, dt=0.0)

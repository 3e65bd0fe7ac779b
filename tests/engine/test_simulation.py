"""The simulated world: disturbances, closed doors, the vehicle, the objects' state, each checked
against shapely or plain arithmetic (the tracker and the safe regions: test_executive_tracking)."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from engine.execution.simulation import (Disturbance, DisturbanceError, DisturbanceKind,
                                         EffectError, SimulatedVehicle, WorldState, door_blocker,
                                         parse_disturbance)
from engine.planning.tpn import Effect, Fluent
from engine.planning.values import Symbol
from grammar import ast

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


# ------------------------------------------------------------------ doors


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


def _at_end(accessor, obj, value):
    return Effect(ast.When.AT_END, Fluent(accessor, obj), value, ast.NO_SPAN)


def test_effects_change_the_world_when_they_happen():
    world = WorldState({"plant-1": {"watered": False}, "robot1": {"location": 5}})
    assert not world.apply(_at_end("watered", "plant-1", True), ast.When.AT_START)
    assert world.get("plant-1", "watered") is False
    assert world.apply(_at_end("watered", "plant-1", True), ast.When.AT_END)
    assert world.apply(_at_end("location", "robot1", 8070450532247929064), ast.When.AT_END)
    assert world.apply(_at_end("arrangement", "chair-1", Symbol(":tidy")), ast.When.AT_END)
    assert world.to_json() == {"chair-1": {"arrangement": ":tidy"},
                               "plant-1": {"watered": True},
                               "robot1": {"location": 8070450532247929064}}
    # What the planner prints is what the world applies.
    assert str(_at_end("watered", "plant-1", False)) == "(at :end (= (watered plant-1) nil))"
    # An effect that is not at an instant is a typed error, not an effect quietly skipped.
    lasting = Effect(ast.When.OVER_ALL, Fluent("watered", "plant-1"), False, ast.NO_SPAN)
    with pytest.raises(EffectError, match="not over :all"):
        world.apply(lasting, ast.When.AT_END)
    assert world.get("plant-1", "watered") is True

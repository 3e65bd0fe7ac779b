"""The vehicles file: the office's own, its round trip, and every way a file can be wrong."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from engine.motion.vehicles import VehiclesError, load_vehicles, vehicles_to_data
from engine.planning.tpn import Fluent

OFFICE = Path(__file__).parents[2] / "engine/scene/worlds/office/vehicles.yaml"


def test_the_office_ships_the_thesis_robot():
    (robot,) = load_vehicles(OFFICE)
    assert robot.name == "robot1" and robot.rmpl_vars == (Fluent("location", "robot1"),)
    np.testing.assert_array_equal(robot.velocity_bounds, [[-2, 2], [-2, 2]])
    assert robot.radius == 0.45 and robot.height == 1.0
    assert robot.top_speed == pytest.approx(2 * math.sqrt(2))


def test_a_vehicles_file_round_trips_through_its_data(tmp_path):
    vehicles = load_vehicles(OFFICE)
    path = tmp_path / "v.yaml"
    path.write_text(yaml.safe_dump(vehicles_to_data(vehicles)))
    (again,) = load_vehicles(path)
    (robot,) = vehicles
    assert again.name == robot.name and again.height == robot.height
    assert again.rmpl_vars == robot.rmpl_vars
    np.testing.assert_array_equal(again.accel_bounds, robot.accel_bounds)


@pytest.mark.parametrize("text, complaint", [
    ("vehicles: [", "v.yaml:1:12: not valid YAML"),
    ("robots: {}", "expected a 'vehicles:' mapping"),
    ("vehicles: {}", "mapping is empty"),
    ("vehicles: {r: 3}", "vehicle r must be a mapping"),
    ("vehicles: {r: {bounding_box: 1}}", "lacks accel_bounds, velocity_bounds, height"),
    ("vehicles: {r: {accel_bounds: [[-1, 1]], velocity_bounds: [[-1, 1], [-1, 1]], "
     "bounding_box: 1, height: 1}}", "accel_bounds must be two [lower, upper] pairs"),
    ("vehicles: {r: {accel_bounds: [[1, -1], [-1, 1]], velocity_bounds: [[-1, 1], [-1, 1]], "
     "bounding_box: 1, height: 1}}", "each lower bound below its upper bound"),
    ("vehicles: {r: {accel_bounds: [[-1, 1], [-1, 1]], velocity_bounds: [[0, 0], [0, 0]], "
     "bounding_box: 1, height: 1}}", "velocity_bounds needs each lower bound below"),
    ("vehicles: {r: {accel_bounds: [[-1, 1], [-1, 1]], velocity_bounds: [[2, -2], [-2, 2]], "
     "bounding_box: 1, height: 1}}", "velocity_bounds needs each lower bound below"),
    ("vehicles: {r: {accel_bounds: [[-1, 1], [-1, 1]], velocity_bounds: [[-1, 1], [-1, 1]], "
     "bounding_box: 1, height: 0.01}}", "height is 0.01 m: below the obstacle filter"),
    ("vehicles: {r: {accel_bounds: [[-1, 1], [-1, 1]], velocity_bounds: [['a', 1], [-1, 1]], "
     "bounding_box: 1, height: 1}}", "velocity_bounds must be two [lower, upper] pairs"),
    ("vehicles: {r: {accel_bounds: [[-1, 1], [-1, 1]], velocity_bounds: [[-1, 1], [-1, 1]], "
     "bounding_box: -1, height: 1}}", "bounding_box must be a positive number"),
    ("vehicles: {r: {accel_bounds: [[-1, 1], [-1, 1]], velocity_bounds: [[-1, 1], [-1, 1]], "
     "bounding_box: 1, height: 1, rmpl_vars: location}}",
     "vehicle r: rmpl_vars names an attribute as OBJECT.ATTRIBUTE"),
])
def test_a_bad_vehicles_file_says_what_is_wrong(tmp_path, text, complaint):
    path = tmp_path / "v.yaml"
    path.write_text(text)
    with pytest.raises(VehiclesError, match=complaint.replace("[", r"\[")):
        load_vehicles(path)

"""The trajectory stage: through the safe regions, in every target's region within its window."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from grammar.command import parse_mission
from grammar.parse import parse_file
from engine import worlds
from engine.mission import MissionSetup, Stage, run_mission
from engine.vehicles import load_vehicles

DOMAIN = (parse_file(worlds.domain_path()),)
(ROBOT,) = load_vehicles(worlds.vehicles_path())


def mission(index, out, upper: float):
    command = parse_mission(f'["robot", "move-and-water", "plant", "hallway", (0,{upper})]')
    return run_mission(MissionSetup(command, DOMAIN, index, (ROBOT,), out), Stage.TRAJECTORY)


@pytest.fixture(scope="module")
def flown(coarse_office_index, tmp_path_factory):
    return mission(coarse_office_index, tmp_path_factory.mktemp("trajectory"), 3600)


def test_the_trajectory_stays_in_each_plants_region_in_its_window_for_its_dwell(flown):
    assert flown.feasible and flown.trajectory.status.solved
    trajectory, qsp = flown.trajectory.trajectory, flown.plan.qsp
    window = {e.id: e for e in qsp.events}
    ordered = sorted(qsp.episodes, key=lambda e: (window[e.start].earliest, window[e.end].earliest))
    moves = [k for k, e in enumerate(ordered) if e.activity == "move"]
    regions = {r.object_id: r.polygon for r in flown.model.interest_regions}
    assert len(trajectory.arrivals) == len(flown.problem.targets) == len(moves)
    for target, k, arrive, leave in zip(flown.problem.targets, moves, trajectory.arrivals,
                                        trajectory.departures):
        end = window[ordered[k].end]
        assert end.earliest - 1e-6 <= arrive <= end.latest + 1e-6
        assert leave - arrive >= float(ordered[k + 1].lb) - 1e-6
        held = (trajectory.times >= arrive - 1e-9) & (trajectory.times <= leave + 1e-9)
        assert held.any()
        inside = shapely.contains_xy(regions[target.id].buffer(1e-4),
                                     trajectory.positions[held, 0], trajectory.positions[held, 1])
        assert inside.all(), target.name
    assert trajectory.times[-1] <= flown.command.upper


def test_the_trajectory_never_meets_an_obstacle(flown):
    positions = flown.trajectory.trajectory.positions
    obstacles = shapely.union_all(np.array(flown.model.obstacles, dtype=object))
    distances = shapely.distance(obstacles, shapely.points(positions))
    assert distances.min() >= ROBOT.radius * 0.99


def test_the_trajectory_is_written_and_drawn(flown):
    rows = np.loadtxt(flown.files["trajectory.csv"], delimiter=",", skiprows=1)
    samples = flown.trajectory.trajectory
    assert rows.shape == (len(samples.times), 8)
    np.testing.assert_allclose(rows[:, 1:3], samples.positions, atol=1e-4)
    document = flown.to_json()["trajectory"]
    assert document["status"] == "optimal" and document["method"] == "region-graph"
    assert document["duration"] == pytest.approx(samples.times[-1], abs=1e-3)


def test_a_deadline_the_plan_meets_and_the_trajectory_does_not_is_infeasible(
        coarse_office_index, flown, tmp_path):
    # The plan's moves assume top speed from the start; the double integrator must accelerate.
    upper = round(flown.least_duration + 1, 2)
    assert flown.trajectory.trajectory.times[-1] > upper
    late = mission(coarse_office_index, tmp_path, upper)
    assert late.planned and not late.feasible
    result = late.trajectory
    assert not result.status.solved and result.infeasible_leg is not None
    assert result.shortfall > 0 and f"leg {result.infeasible_leg + 1}" in result.message
    assert "trajectory.csv" not in late.files
    assert late.to_json()["status"] == "infeasible"

"""The trajectory stage: through the safe regions, in every target's region within its window."""

from __future__ import annotations

import json
import math
from fractions import Fraction

import numpy as np
import pytest
import shapely

from grammar.parse import parse_file
from engine.scene import worlds
from engine.mission import MissionSetup, run_mission
from engine.stage import Stage
from engine.planning.qsp import QSP, EventWindow, PlannedConstraint, tighten
from engine.planning.kinds import ConstraintKind
from engine.motion.vehicles import load_vehicles
from office_case import mission as office_mission

DOMAIN = (parse_file(worlds.domain_path()),)
(ROBOT,) = load_vehicles(worlds.vehicles_path())


def mission(index, out, upper: float):
    return run_mission(MissionSetup(office_mission(upper=upper), DOMAIN, index, (ROBOT,), out),
                       Stage.TRAJECTORY)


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
        # Not on the edge: a vehicle stopping near the goal, or drifting there, stays inside.
        depth = shapely.distance(regions[target.id].boundary,
                                 shapely.points(trajectory.positions[held]))
        assert depth.min() >= 0.1, (target.name, depth.min())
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


@pytest.fixture(scope="module")
def planned(coarse_office_index, tmp_path_factory):
    """The same mission stopped before the trajectory: the plan as the planner made it."""
    return run_mission(MissionSetup(office_mission(), DOMAIN, coarse_office_index, (ROBOT,),
                                    tmp_path_factory.mktemp("regions")), Stage.REGIONS)


def _bounds_matrix(qsp) -> np.ndarray:
    """All-pairs tightest bounds of a QSP's constraints (an oracle apart from engine.planning.stn)."""
    index = {e.id: k for k, e in enumerate(qsp.events)}
    matrix = np.full((len(index), len(index)), np.inf)
    np.fill_diagonal(matrix, 0.0)
    for c in qsp.constraints:
        i, j = index[c.source_event], index[c.target_event]
        matrix[i, j] = min(matrix[i, j], float(c.ub))
        matrix[j, i] = min(matrix[j, i], -float(c.lb))
    for k in range(len(index)):
        matrix = np.minimum(matrix, matrix[:, k, None] + matrix[None, k, :])
    return matrix


def test_the_plan_is_tightened_by_the_trajectorys_timing(flown, planned):
    tight, original = flown.plan.qsp, planned.plan.qsp
    trajectory, legs = flown.trajectory.trajectory, flown.trajectory.legs
    before = {e.id: e for e in original.events}
    window = {e.id: e for e in tight.events}
    for e in tight.events:   # windows only shrink, and none is empty
        assert before[e.id].earliest - 1e-9 <= e.earliest <= e.latest + 1e-9
        assert e.latest <= before[e.id].latest + 1e-9
    assert sum(w.earliest for w in tight.events) > sum(w.earliest for w in original.events)
    matrix = _bounds_matrix(tight)
    assert (np.diag(matrix) >= -1e-9).all()   # consistent: no negative cycle
    moves = sorted((e for e in tight.episodes if e.activity == "move"),
                   key=lambda e: window[e.start].earliest)
    activities = sorted((e for e in tight.episodes if e.activity != "move"),
                        key=lambda e: window[e.start].earliest)
    schedule = {}
    for move, activity, leg, arrive, leave in zip(moves, activities, legs, trajectory.arrivals,
                                                  trajectory.departures):
        schedule[move.start] = arrive - leg.duration
        schedule[move.end] = arrive
        schedule[activity.end] = leave
    for event, when in schedule.items():
        assert window[event].earliest - 1e-6 <= when <= window[event].latest + 1e-6
    added = [c for c in tight.constraints if c.source.startswith("trajectory leg")]
    assert [float(c.lb) for c in added] == pytest.approx([leg.duration for leg in legs])
    written = json.loads(flown.files["qsp.json"].read_text())
    assert [e["earliest"] for e in written["events"]] == pytest.approx(
        [e.earliest for e in tight.events], abs=1e-9)


def test_legs_that_fit_alone_but_not_together_name_the_leg_and_the_shortfall():
    # start -> move 1 -> move 2 -> end within 10 s; each move may take up to 10 s alone.
    events = tuple(EventWindow(k, f"e{k}", 0.0, 10.0) for k in range(3))
    moves = (PlannedConstraint(0, 1, Fraction(1), 10, ConstraintKind.EPISODE, "m:1", "move 1"),
             PlannedConstraint(1, 2, Fraction(1), 10, ConstraintKind.EPISODE, "m:2", "move 2"),
             PlannedConstraint(0, 2, Fraction(0), 10, ConstraintKind.PROGRAM, "m:3", "main"))
    plan = QSP("main", 0, 2, events, (), moves, (), (), 0.0)
    legs = [PlannedConstraint(0, 1, Fraction(6), math.inf, ConstraintKind.EPISODE, "leg 1", ""),
            PlannedConstraint(1, 2, Fraction(7), math.inf, ConstraintKind.EPISODE, "leg 2", "")]
    assert tighten(plan, legs[:1]).qsp is not None and tighten(plan, legs[1:]).qsp is not None
    failed = tighten(plan, legs)
    assert failed.qsp is None and failed.failed is legs[1]
    assert failed.shortfall == pytest.approx(3.0)
    fits = tighten(plan, [legs[0], PlannedConstraint(1, 2, Fraction(3), math.inf,
                                                     ConstraintKind.EPISODE, "leg 2", "")])
    assert [(e.earliest, e.latest) for e in fits.qsp.events] == [(0, 0), (6, 7), (9, 10)]

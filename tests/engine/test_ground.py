"""Algorithm 2: targets in the office, their tour, the generated initial state and main."""

from __future__ import annotations

import dataclasses
import itertools
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from grammar.ast import Program
from grammar.emit import emit
from grammar.parse import parse
from engine.planning.domain import build_domain
from engine.scene.dsg import Layer
from engine.planning.planner import plan
from engine.planning.kinds import PlanStatus, ConstraintKind
from engine.scene.query import SceneIndex
from engine.planning.tpn import expand
from engine.grounding.ground import (GroundingError, MoveBounds, MoveLeg, _tour, generated_comments,
                                     ground_mission, move_bounds)
from engine.grounding.kinds import TourOrder
from engine.mission import MissionSetup, run_mission
from engine.stage import Stage
from engine.grounding.verify import (
    NoTargetsError, verify)
from office_case import DOMAIN, DOMAIN_PROGRAM, ROBOT, mission


@pytest.fixture(scope="module")
def index(coarse_office_index) -> SceneIndex:
    return coarse_office_index


def test_the_targets_are_what_an_independent_scan_finds(index):
    scene = index.scene
    problem = ground_mission(verify(mission(), DOMAIN), index, DOMAIN, ROBOT)
    hallways = {r for r, c in index.classification.items() if c.type == "hallway"}
    expected = set()
    for node in scene.layer(Layer.OBJECTS):
        room = node.id
        while room is not None and scene.nodes[room].layer is not Layer.ROOMS:
            parents = list(scene.containment.predecessors(room))
            room = parents[0] if parents else None
        if scene.class_name(node.id) == "plant" and room in hallways:
            expected.add(node.id)
    assert {t.id for t in problem.targets} == expected and len(expected) == 6
    for target in problem.targets:
        assert scene.place_of(target.id) == target.place


def test_the_generated_rmpl_parses_and_plans(index):
    problem = ground_mission(verify(mission(), DOMAIN), index, DOMAIN, ROBOT)
    state_comment, main_comment = generated_comments(problem, ROBOT)
    state = parse(state_comment + emit(Program((problem.initial_state,))), "initial-state.rmpl")
    main = parse(main_comment + emit(Program((problem.main,))), "main.rmpl")
    assert state.initial_states[0] == problem.initial_state
    assert main.control_programs[0] == problem.main
    result = plan(expand(build_domain([DOMAIN_PROGRAM, state, main])))
    assert result.status is PlanStatus.OK
    assert "shortest tour" in main_comment and f"{problem.tour_length:.1f} m" in main_comment


def test_each_move_is_bounded_below_by_its_free_path_at_top_speed(index):
    problem = ground_mission(verify(mission(), DOMAIN), index, DOMAIN, ROBOT)
    # main calls the action once per target (thesis listing 3.5); the bounds are not in it.
    calls = problem.main.body.body.steps
    assert [(c.program, c.arguments[1].name) for c in calls] == [
        ("move-and-water", t.name) for t in problem.targets]
    assert (problem.main.body.lower, problem.main.body.upper) == (0, 3600)
    for leg, move in zip(problem.legs, problem.move_seconds):
        assert move == pytest.approx(leg / ROBOT.top_speed, abs=0.011)
        assert move <= leg / ROBOT.top_speed   # rounded down: still a lower bound
    # Through the TPN hook, each move episode gets its own leg's bound, named by its reason.
    tpn = expand(build_domain([DOMAIN_PROGRAM, problem.program]),
                 episode_bounds=move_bounds(problem, ROBOT))
    moves = [e for e in tpn.episodes if e.activity == "move"]
    assert [e.args[1] for e in moves] == [t.place for t in problem.targets]
    assert [float(e.lb) for e in moves] == list(problem.move_seconds)
    reasons = [c.lower_reason for c in tpn.constraints
               if c.kind is ConstraintKind.EPISODE and c.episode in {e.id for e in moves}]
    assert reasons == list(move_bounds(problem, ROBOT).reasons)
    assert reasons[0] == (f"the {problem.legs[0]:.2f} m free path from the start to "
                          f"{problem.targets[0].name} at {ROBOT.top_speed:.2f} m/s")
    # Other activities keep the domain's bounds.
    assert all(e.lb == 2 for e in tpn.episodes if e.activity == "water")


def test_in_the_missions_qsp_every_move_lasts_at_least_its_leg(index, tmp_path):
    command = mission()
    run = run_mission(MissionSetup(command, (DOMAIN_PROGRAM,), index, (ROBOT,), tmp_path),
                      Stage.PLAN)
    document = json.loads((tmp_path / "qsp.json").read_text())
    earliest = {e["id"]: e["earliest"] for e in document["events"]}
    episodes = sorted(document["episodes"], key=lambda e: earliest[e["start"]])
    moves = [e for e in episodes if e["activity"] == "move"]
    assert [m["lb"] for m in moves] == list(run.problem.move_seconds)
    previous_end = 0.0
    for episode, following in zip(episodes, episodes[1:] + [None]):
        if episode["activity"] == "move":
            # Its window ends no earlier than its lower bound after the activity before it.
            assert earliest[episode["end"]] >= previous_end + episode["lb"] - 1e-9
        previous_end = earliest[episode["end"]]
    # main.rmpl bounds only the mission; the legs are in its comment, for the operator.
    main = (tmp_path / "main.rmpl").read_text()
    assert main.count("(with-temporal-constraint") == 1
    assert all(f"{reason}: at least" in main for reason in run.leg_sources)


@pytest.mark.parametrize("moves, expected", [
    # One move a leg: each takes its own leg, even where two legs end at one place.
    ("(move robot1 7) (move robot1 8) (move robot1 7)",
     [(5.0, "far"), (1.0, "near"), (2.0, "back")]),
    # More moves than legs: each takes the least bound of the legs to its place.
    ("(move robot1 7) (move robot1 8) (move robot1 7) (move robot1 9)",
     [(2.0, "back"), (1.0, "near"), (2.0, "back"), (0.0, "")]),
])
def test_each_move_takes_its_legs_bound(moves, expected):
    bounds = MoveBounds("robot1", (MoveLeg(7, 5.0, "far"), MoveLeg(8, 1.0, "near"),
                                   MoveLeg(7, 2.0, "back")))
    tpn = expand(build_domain([DOMAIN_PROGRAM, parse(
        "(define-initial-state s () (:objects (robot1 (make-instance 'robot :id 1 :location 1))))"
        f"(define-control-program main (robot1) (sequence {moves}))", "m.rmpl")]),
        episode_bounds=bounds)
    assert [(float(e.lb), c.lower_reason) for e, c in zip(tpn.episodes, [
        c for c in tpn.constraints if c.kind is ConstraintKind.EPISODE])] == expected


def test_the_shortest_order_is_no_longer_than_the_order_found(index):
    verified = verify(mission(), DOMAIN)
    shortest = ground_mission(verified, index, DOMAIN, ROBOT)
    found = ground_mission(verified, index, DOMAIN, ROBOT, order=TourOrder.AS_FOUND)
    assert shortest.tour_length <= found.tour_length
    assert [t.id for t in found.targets] == sorted(t.id for t in found.targets)
    assert {t.id for t in shortest.targets} == {t.id for t in found.targets}


def _length(order, d):
    return sum(d[a, b] for a, b in zip(order, order[1:]))


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 7), st.integers(0, 10**6))
def test_the_tour_is_a_two_opt_local_optimum_no_worse_than_nearest_neighbour(count, seed):
    points = np.random.default_rng(seed).uniform(0, 50, size=(count, 2))
    d = np.linalg.norm(points[:, None] - points[None], axis=2)
    order = _tour(d)
    assert order[0] == 0 and sorted(order) == list(range(count))
    best = min(_length((0, *p), d) for p in itertools.permutations(range(1, count)))
    assert _length(order, d) <= 1.5 * best + 1e-9
    for i, j in itertools.combinations(range(1, count), 2):
        swapped = order[:i] + order[i:j + 1][::-1] + order[j + 1:]
        assert _length(order, d) <= _length(swapped, d) + 1e-9


def test_a_deadline_no_robot_can_meet_fails_in_the_planner_in_seconds(index):
    problem = ground_mission(verify(mission(upper=20), DOMAIN), index, DOMAIN, ROBOT)
    result = plan(expand(build_domain([DOMAIN_PROGRAM, problem.program]),
                         episode_bounds=move_bounds(problem, ROBOT)))
    assert result.status is PlanStatus.INFEASIBLE
    assert "main allows at most 20 s" in result.conflict.explanation
    # Each leg's least time, and each later move strictly (1 ms) after the watering before it.
    need = sum(problem.move_lower_bounds) + 0.001 * (len(problem.targets) - 1)
    assert result.conflict.relaxation.text.endswith(f"to {need:.3f}")
    # The conflict names every leg by its free path, as the hook gave it.
    sources = {item.source: item.bound for item in result.conflict.items}
    for leg in move_bounds(problem, ROBOT).legs:
        assert sources[leg.reason] == f">= {leg.seconds:g}"


def test_no_target_says_which_rooms_exist_and_where_the_objects_are(index):
    with pytest.raises(NoTargetsError) as caught:
        ground_mission(verify(mission(room="bathroom"), DOMAIN), index, DOMAIN, ROBOT)
    assert caught.value.message == "no plant in any bathroom in this scene"
    assert caught.value.hint.startswith("bathrooms: R(")
    assert "plants are in: " in caught.value.hint and "hallway (6)" in caught.value.hint
    with pytest.raises(NoTargetsError, match="no room of type garage"):
        ground_mission(verify(mission(room="garage"), DOMAIN), index, DOMAIN, ROBOT)


def test_any_room_takes_every_object_of_the_class(index):
    problem = ground_mission(verify(mission(room="any"), DOMAIN), index, DOMAIN, ROBOT)
    assert len(problem.targets) == len(index.by_class["plant"]) == 12


def test_a_vehicle_without_a_start_cannot_be_grounded(index):
    with pytest.raises(GroundingError, match="has no start"):
        ground_mission(verify(mission(), DOMAIN), index, DOMAIN,
                       dataclasses.replace(ROBOT, start=None))


# ---------------------------------------------------------------- algorithm 3

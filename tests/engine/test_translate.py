"""Algorithms 1-3: verification failures, grounding in the office, the executive model."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from grammar.ast import Program
from grammar.command import parse_mission
from grammar.emit import emit
from grammar.parse import parse, parse_file
from engine import worlds
from engine.domain import build_domain
from engine.dsg import Layer
from engine.planner import plan
from engine.qsp import PlanStatus
from engine.query import SceneIndex
from engine.tpn import expand
from engine.translate import (
    ActionNotApplicableError, AgentCannotActError, GroundingError, NoTargetsError, TourOrder,
    TypingRule, UnknownActionError, UnknownAgentTypeError, UnknownObjectTypeError, _tour,
    executive_domain, parameter_types, planner_domain, problem_comments, verify)
from engine.vehicles import load_vehicles
from engine.worlds import builder

DOMAIN_PROGRAM = parse_file(worlds.domain_path())
DOMAIN = build_domain([DOMAIN_PROGRAM])
(ROBOT,) = load_vehicles(worlds.vehicles_path())


def mission(target="plant", room="hallway", action="move-and-water", agent="robot", upper=3600):
    return parse_mission(f'["{agent}", "{action}", "{target}", "{room}", (0,{upper})]')


@pytest.fixture(scope="module")
def index() -> SceneIndex:
    plan_ = builder.read_floor_plan(worlds.floor_plan_path("office"))
    return SceneIndex(builder.build(plan_.coarser(floor_cell=1.0, wall_cell=1.0)))


# ---------------------------------------------------------------- algorithm 1


@pytest.mark.parametrize("command, error, message, column", [
    (mission(action="move-and-watr"), UnknownActionError,
     "the action move-and-watr is not defined", 11),
    (mission(agent="drone"), UnknownAgentTypeError, "the agent type drone does not exist", 2),
    (mission(target="plnt"), UnknownObjectTypeError, "the object type plnt does not exist", 29),
    (mission(agent="chair"), AgentCannotActError,
     "a chair cannot carry out move-and-water: move-and-water (robot plant) takes a robot and "
     "a plant", 2),
    (mission(agent="plant"), AgentCannotActError,
     "a plant cannot carry out move-and-water: its agent parameter robot takes a robot", 2),
    (mission(target="trashcan"), ActionNotApplicableError,
     "a trashcan cannot be watered: move-and-water takes a plant", 29),
    (mission(action="move"), ActionNotApplicableError,
     "a plant cannot be moved: move takes a value, not an object", 11 + len('move", "')),
])
def test_every_verification_failure_is_its_own_error(command, error, message, column):
    with pytest.raises(error) as caught:
        verify(command, DOMAIN)
    assert caught.value.message.startswith(message)
    assert caught.value.column == column


def test_a_failure_says_which_rule_decided():
    with pytest.raises(ActionNotApplicableError) as caught:
        verify(mission(target="trashcan"), DOMAIN)
    assert caught.value.hint == "decided because plant: its name is the class (the RMPL convention)"
    with pytest.raises(UnknownActionError) as caught:
        verify(mission(action="move-and-watr"), DOMAIN)
    assert caught.value.hint == "did you mean move-and-water?"


def test_the_thesis_mission_verifies():
    verified = verify(mission(), DOMAIN)
    assert verified.program.name == "move-and-water"
    assert (verified.agent_parameter, verified.target_parameter) == (0, 1)


TYPING = build_domain([parse("""
(defclass robot () ((location :initarg :location :type integer :accessor location)))
(defclass plant () ((location :initarg :location :type integer :accessor location)
                    (watered :initform nil :type boolean :accessor watered)))
(defclass can () ((location :initarg :location :type integer :accessor location)))
(define-control-program spray (who what)
  (declare (primitive)
    (requires (over :all (= (location who) (location what))))
    (effect (at :end (= (watered what) t)))))
(define-control-program water (robot plant) (declare (primitive)))
(define-control-program go (r thing) (sequence (spray r thing)))
(define-control-program pass (x y) (water x y))
(define-control-program drive (robot goal)
  (declare (primitive) (effect (at :end (= (location robot) goal)))))
(define-control-program wait (a b) (delay (simple :lower-bound 1)))""")])


@pytest.mark.parametrize("program, expected", [
    ("water", [("robot", ("robot",), TypingRule.NAMED), ("plant", ("plant",), TypingRule.NAMED)]),
    ("pass", [("x", ("robot",), TypingRule.PASSED), ("y", ("plant",), TypingRule.PASSED)]),
    ("go", [("r", ("can", "plant", "robot"), TypingRule.ACCESSORS),
            ("thing", ("plant",), TypingRule.ACCESSORS)]),
    ("drive", [("robot", ("robot",), TypingRule.NAMED), ("goal", (), TypingRule.VALUE)]),
    ("wait", [("a", ("can", "plant", "robot"), TypingRule.UNCONSTRAINED),
              ("b", ("can", "plant", "robot"), TypingRule.UNCONSTRAINED)]),
])
def test_the_class_a_parameter_takes_follows_the_rules_in_order(program, expected):
    types = parameter_types(TYPING, TYPING.programs[program])
    assert [(t.parameter, t.classes, t.rule) for t in types] == expected


def test_accessors_reached_through_calls_decide_the_target():
    with pytest.raises(ActionNotApplicableError, match="a can cannot be goed: go takes a plant"):
        verify(parse_mission('["robot", "go", "can", "any", (0,10)]'), TYPING)


# ---------------------------------------------------------------- algorithm 2


def test_the_targets_are_what_an_independent_scan_finds(index):
    scene = index.scene
    problem = planner_domain(verify(mission(), DOMAIN), index, DOMAIN, ROBOT)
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
    problem = planner_domain(verify(mission(), DOMAIN), index, DOMAIN, ROBOT)
    state_comment, main_comment = problem_comments(problem, ROBOT)
    state = parse(state_comment + emit(Program((problem.initial_state,))), "initial-state.rmpl")
    main = parse(main_comment + emit(Program((problem.main,))), "main.rmpl")
    assert state.initial_states[0] == problem.initial_state and main.control_programs[0] == problem.main
    result = plan(expand(build_domain([DOMAIN_PROGRAM, state, main])))
    assert result.status is PlanStatus.OK
    assert "shortest tour" in main_comment and f"{problem.tour_length:.1f} m" in main_comment


def test_each_call_is_bounded_below_by_its_move_at_top_speed_and_its_water(index):
    problem = planner_domain(verify(mission(), DOMAIN), index, DOMAIN, ROBOT)
    steps = problem.main.body.body.steps
    for step, leg, lower in zip(steps, problem.legs, problem.move_lower_bounds):
        assert step.lower == lower == pytest.approx(leg / ROBOT.top_speed + 2, abs=0.011)
        assert step.body.program == "move-and-water"
    assert (problem.main.body.lower, problem.main.body.upper) == (0, 3600)


def test_the_shortest_order_is_no_longer_than_the_order_found(index):
    verified = verify(mission(), DOMAIN)
    shortest = planner_domain(verified, index, DOMAIN, ROBOT)
    found = planner_domain(verified, index, DOMAIN, ROBOT, order=TourOrder.AS_FOUND)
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
    problem = planner_domain(verify(mission(upper=20), DOMAIN), index, DOMAIN, ROBOT)
    result = plan(expand(build_domain([DOMAIN_PROGRAM, problem.program])))
    assert result.status is PlanStatus.INFEASIBLE
    assert "main allows at most 20 s" in result.conflict.explanation
    assert result.conflict.relaxation.text.endswith(f"to {sum(problem.move_lower_bounds):g}")


def test_no_target_says_which_rooms_exist_and_where_the_objects_are(index):
    with pytest.raises(NoTargetsError) as caught:
        planner_domain(verify(mission(room="bathroom"), DOMAIN), index, DOMAIN, ROBOT)
    assert caught.value.message == "no plant in any bathroom in this scene"
    assert caught.value.hint.startswith("bathrooms: R(")
    assert "plants are in: " in caught.value.hint and "hallway (6)" in caught.value.hint
    with pytest.raises(NoTargetsError, match="no room of type garage"):
        planner_domain(verify(mission(room="garage"), DOMAIN), index, DOMAIN, ROBOT)


def test_any_room_takes_every_object_of_the_class(index):
    problem = planner_domain(verify(mission(room="any"), DOMAIN), index, DOMAIN, ROBOT)
    assert len(problem.targets) == len(index.by_class["plant"]) == 12


def test_a_vehicle_without_a_start_cannot_be_grounded(index):
    with pytest.raises(GroundingError, match="has no start"):
        planner_domain(verify(mission(), DOMAIN), index, DOMAIN,
                       dataclasses.replace(ROBOT, start=None))


# ---------------------------------------------------------------- algorithm 3


def test_interest_regions_contain_their_objects_and_obstacles_come_from_the_mesh(index):
    verified = verify(mission(), DOMAIN)
    problem = planner_domain(verified, index, DOMAIN, ROBOT)
    model = executive_domain(verified, index, (ROBOT,), problem, delta=0.5)
    assert model.obstacle_source == "mesh" and model.obstacles
    assert 0 < model.filtered_faces < model.mesh_faces == len(index.scene.mesh.faces)
    for region, target in zip(model.interest_regions, problem.targets):
        box = index.scene.nodes[target.id].box
        assert region.polygon.contains(shapely.box(box.min[0], box.min[1], box.max[0], box.max[1]))
        assert region.object_id == target.id and region.standing_area > 0
    x0, y0, x1, y1 = model.bounds
    assert x0 < 0 and y0 < 0 and x1 > 40 and y1 > 30
    walls = shapely.union_all(model.obstacles)
    assert walls.intersects(shapely.LineString([(4, 0.5), (4, 6.5)])) is False
    assert walls.intersects(shapely.LineString([(7.5, 3), (8.5, 3)]))  # office-1 | office-2


def test_without_a_mesh_obstacles_come_from_boxes_with_a_warning(index):
    bare = SceneIndex(dataclasses.replace(index.scene, mesh=None))
    verified = verify(mission(), DOMAIN)
    problem = planner_domain(verified, bare, DOMAIN, ROBOT)
    model = executive_domain(verified, bare, (ROBOT,), problem)
    assert model.obstacle_source == "bounding boxes" and model.obstacles
    assert model.mesh_faces == 0
    assert any("no mesh" in w and "walls are missing" in w for w in model.warnings)


def test_a_region_with_no_room_to_stand_is_warned_about(index):
    verified = verify(mission(), DOMAIN)
    problem = planner_domain(verified, index, DOMAIN, ROBOT)
    model = executive_domain(verified, index, (ROBOT,), problem, delta=0.05)
    assert any("no free space" in w for w in model.warnings)

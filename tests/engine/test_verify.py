"""Algorithm 1: the mission against the domain, its typed failures, parameter classes."""

from __future__ import annotations

import pytest

from grammar.command import parse_mission
from grammar.parse import parse
from engine.planning.domain import build_domain
from engine.scene.query import SceneIndex
from engine.grounding.verify import (
    ActionNotApplicableError, AgentCannotActError, TypingRule, UnknownActionError, UnknownAgentTypeError,
    UnknownObjectTypeError, parameter_types, verify)
from office_case import DOMAIN, DOMAIN_PROGRAM, mission


@pytest.fixture(scope="module")
def index(coarse_office_index) -> SceneIndex:
    return coarse_office_index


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


def test_a_move_action_proper_skips_the_object_test_as_in_algorithm_1():
    verified = verify(mission(action="move"), DOMAIN)
    assert verified.by_location and verified.program.name == "move"
    assert verified.program.parameters[verified.target_parameter] == "destination"
    # Only a program that puts the agent somewhere: a name with "move" in it is not enough.
    fake = build_domain([DOMAIN_PROGRAM, parse(
        "(define-control-program move-nothing (robot thing) (declare (primitive) "
        "(effect (at :end (= (watered thing) t)))))", "fake.rmpl")])
    with pytest.raises(ActionNotApplicableError, match="a trashcan cannot be"):
        verify(mission(action="move-nothing", target="trashcan"), fake)


def test_the_scenes_words_name_domain_classes(index):
    verified = verify(mission(action="move-and-empty", target="trash"), DOMAIN, index.lexicon)
    assert verified.target_class == "trashcan"

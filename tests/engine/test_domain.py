"""The Domain from RMPL: inheritance, values, and every check with its file:line and hint."""

from __future__ import annotations

from pathlib import Path

import pytest

from engine.planning.domain import DomainError, build_domain
from engine.planning.values import Symbol, same_value
from grammar import ast
from grammar.parse import parse, parse_file

REPOSITORY = Path(__file__).resolve().parents[2]
OFFICE = REPOSITORY / "engine" / "scene" / "worlds" / "office" / "domain.rmpl"
THESIS = REPOSITORY / "tests" / "fixtures" / "thesis" / "corrected"

CLASSES = """
(defclass thing () ((location :initarg :location :type integer :accessor location)))
(defclass robot (thing) ((id :initarg :id :type integer :accessor id)))
(defclass plant (thing)
  ((watered :initform nil :initarg :watered :type boolean :accessor watered)))
(defclass chair (thing)
  ((arrangement :initform :scattered :initarg :arrangement :type (member :scattered :tidy)
    :accessor arrangement)))
"""


def domain_of(text: str, name: str = "d.rmpl"):
    return build_domain([parse(CLASSES, "classes.rmpl"), parse(text, name)])


def problem(text: str, name: str = "d.rmpl") -> str:
    with pytest.raises(DomainError) as caught:
        domain_of(text, name)
    return str(caught.value)


def test_office_domain_with_the_thesis_initial_state():
    domain = build_domain([parse_file(OFFICE), parse_file(THESIS / "listing-3.4.rmpl"),
                           parse_file(THESIS / "listing-3.5.rmpl")])
    assert set(domain.objects) == {"plant-1", "plant-2", "plant-3", "robot-1"}
    assert domain.objects["plant-1"].values == {"watered": False,
                                                "location": 8070450532247991688}
    assert domain.programs["move"].is_primitive
    assert not domain.programs["move-and-water"].is_primitive
    assert domain.accessors["location"] == ("robot", "plant", "trashcan", "painting", "chair")


def test_inheritance_and_initforms():
    domain = domain_of("(define-initial-state s () (:objects "
                       "(r (make-instance 'robot :location 3 :id 1)) (c (make-instance 'chair))))")
    robot = domain.classes["robot"]
    assert list(robot.slots) == ["location", "id"]
    assert robot.is_a("thing", domain.classes)
    assert domain.objects["c"].values["arrangement"] == Symbol(":scattered")
    assert domain.attribute("r", "location")[1] == 3
    assert domain.attribute("r", "watered") == (None, None)


def test_values_compare_as_rmpl_does():
    assert not same_value(True, 1)
    assert same_value(Symbol("a"), Symbol("a"))
    assert not same_value("a", Symbol("a"))


@pytest.mark.parametrize("text, line, message, hint", [
    ("(defclass thing () ())", 1, "class 'thing' is defined twice", "first definition"),
    ("(defclass x (thnig) ())", 1, "unknown superclass 'thnig'", "did you mean 'thing'?"),
    ("(defclass a (b) ())\n(defclass b (a) ())", 1, "inherits from itself", "remove"),
    ("(defclass x () ((s :accessor p) (t2 :accessor p)))", 1, "accessor 'p' reads two slots",
     "own accessor"),
    ("(defclass x () ((s :type colour)))", 1, "unknown type 'colour'", "member"),
    ("(defclass x () ((s :initform 3 :type boolean)))", 1, "initform 3 of slot 's' is not of "
     "type boolean", "change"),
    ("(define-initial-state s () (:objects\n (p (make-instance 'plnt))))", 2,
     "unknown class 'plnt'", "did you mean 'plant'?"),
    ("(define-initial-state s () (:objects (p (make-instance 'plant))))\n"
     "(define-initial-state s2 () (:objects (p (make-instance 'plant))))", 2,
     "object 'p' is defined twice", "first definition"),
    ("(define-initial-state s () (:objects\n (p (make-instance 'plant :locaton 3))))", 2,
     "has no initarg :locaton", "did you mean 'location'?"),
    ("(define-initial-state s () (:objects\n (p (make-instance 'plant :location t))))", 2,
     "t is not of type integer", "type"),
    ("(define-initial-state s () (:objects\n (c (make-instance 'chair :arrangement :neat))))", 2,
     ":neat is not of type (member :scattered :tidy)", "type"),
    ("(define-control-program go () (declare (primitive)))\n"
     "(define-control-program go () (declare (primitive)))", 2,
     "control program 'go' is defined twice", "first definition"),
    ("(define-control-program main ()\n  (mvoe))\n(define-control-program move () "
     "(declare (primitive)))", 2, "unknown control program 'mvoe'", "did you mean 'move'?"),
    ("(define-control-program go (robot) (declare (primitive)))\n"
     "(define-control-program main (robot)\n  (go robot robot))", 3,
     "'go' takes 1 argument (robot), given 2", "write (go robot)"),
    ("(define-control-program go (robot) (declare (primitive)\n"
     "  (requires (= (locaton robot) 1))))", 2, "unknown accessor 'locaton'",
     "did you mean 'location'?"),
    ("(define-control-program go (robot) (declare (primitive)\n"
     "  (requires (= (location robot robot) 1))))", 2, "takes 1 argument, not 2",
     "(location OBJECT)"),
    ("(define-control-program go (robot) (declare (primitive)\n"
     "  (requires (= (watered robot) t))))", 2, "class 'robot' has no attribute 'watered'",
     "classes with it: plant"),
    ("(define-control-program go (plant) (declare (primitive)\n"
     "  (requires (= (watered plant) 5))))", 2, "5 is not of type boolean", "compare"),
    ("(define-control-program go (plant) (declare (primitive)\n"
     "  (requires (or (= (watered plant) t) (= (watered plant) nil)))))", 2,
     "does not support (or ...)", "choose"),
    ("(define-control-program go (plant) (declare (primitive)\n"
     "  (effect (not (= (watered plant) t)))))", 2, "cannot assert a negation", "set the"),
    ("(define-control-program go (plant) (declare (primitive)\n"
     "  (effect (over :all (= (watered plant) t)))))", 2, "cannot hold (over :all", "at :end"),
    ("(define-control-program go (plant) (declare (primitive)\n"
     "  (effect (= t (watered plant)))))", 2, "must set an attribute", "left"),
    ("(define-control-program go (plant robot) (declare (primitive)\n"
     "  (effect (= (location plant) (location robot)))))", 2, "not to another attribute",
     "parameter"),
    ("(define-control-program go (plant) (declare (primitive)\n"
     "  (requires (= (watered plnt) t))))", 2, "'plnt' is neither a parameter", "plant"),
    ("(define-control-program go () (declare (primitive)\n"
     "  (duration (simple :lower-bound 5 :upper-bound 2))))", 2, "lower bound 5 above upper "
     "bound 2", "swap"),
    ("(define-control-program go () (declare (primitive)\n"
     "  (duration (simple :lower-bound -1 :upper-bound 2))))", 2, "negative lower bound",
     "at least 0"),
    ("(define-control-program go () (declare (primitive)\n"
     "  (duration (simple :lower-bound 1) :contingent t)))", 2, "contingent but has no upper",
     "finite"),
    ("(define-control-program go () (declare (primitive)))\n(define-control-program main ()\n"
     "  (with-temporal-constraint (simple-temporal :lower-bound 9 :upper-bound 2) (go)))", 3,
     "lower bound 9 above upper bound 2", "swap"),
])
def test_every_domain_error_names_file_line_and_hint(text, line, message, hint):
    text_of_error = problem(text)
    assert f"d.rmpl:{line}:" in text_of_error
    assert message in text_of_error
    assert hint in text_of_error


def test_all_problems_are_reported_together():
    with pytest.raises(DomainError) as caught:
        domain_of("(defclass x (nope) ())\n(define-initial-state s () (:objects "
                  "(p (make-instance 'nope2))))")
    assert len(caught.value.problems) == 2
    assert all(isinstance(p.span, ast.Span) for p in caught.value.problems)


def test_domain_error_is_a_value_error():
    with pytest.raises(ValueError):
        domain_of("(defclass thing () ())")


def test_duplicates_the_parser_cannot_see_in_built_ast():
    # The parser rejects these in text; an AST built in code (as translate does) gets the check.
    span = ast.Span("built.rmpl", 7, 1, 7, 9)
    slots = (ast.Slot("s", span=span), ast.Slot("s", span=span))
    program = ast.ControlProgram("go", ("a", "a"), ast.Primitive(), span=span)
    with pytest.raises(DomainError) as caught:
        build_domain([ast.Program((ast.DefClass("x", (), slots, span=span), program))])
    text = str(caught.value)
    assert "built.rmpl:7:1: error: slot 's' appears twice" in text
    assert "parameter 'a' appears twice" in text


def test_programs_that_call_themselves_are_rejected():
    text = problem("(define-control-program main () (tour))\n"
                   "(define-control-program tour () (sequence (main)))")
    assert "d.rmpl:2:43: error: 'main' calls itself through main -> tour -> main" in text
    assert "must not recurse" in text

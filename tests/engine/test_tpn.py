"""Expansion of control programs into TPNs: structure, bounds, bound arguments, spans, errors."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from engine.planning.domain import DomainError, build_domain
from engine.planning.values import Symbol
from engine.planning.tpn import Const, Fluent, expand
from engine.planning.kinds import ConstraintKind
from grammar import ast
from grammar.parse import parse, parse_file

REPOSITORY = Path(__file__).resolve().parents[2]
OFFICE = REPOSITORY / "engine" / "scene" / "worlds" / "office" / "domain.rmpl"
THESIS = REPOSITORY / "tests" / "fixtures" / "thesis" / "corrected"

STATE = """(define-initial-state s () (:objects
  (plant-1 (make-instance 'plant :location 11))
  (plant-2 (make-instance 'plant :location 22))
  (trash-1 (make-instance 'trashcan :location 33))
  (robot-1 (make-instance 'robot :id 1 :location 0))))
"""


def tpn_of(main: str, program: str = "main"):
    domain = build_domain([parse_file(OFFICE), parse(STATE, "state.rmpl"),
                           parse(main, "main.rmpl")])
    return expand(domain, program)


def test_thesis_mission_expands_with_bound_arguments_and_spans():
    domain = build_domain([parse_file(OFFICE), parse_file(THESIS / "listing-3.4.rmpl"),
                           parse_file(THESIS / "listing-3.5.rmpl")])
    tpn = expand(domain)
    assert [e.activity for e in tpn.episodes] == ["move", "water"] * 3
    move, water = tpn.episodes[0], tpn.episodes[1]
    # (move robot (location plant)): the expression argument is read in the initial state.
    assert move.args == (Symbol("robot-1"), 8070450532247991688)
    # The robot is in transit (location 0) from the move's start, at its place at its end.
    assert [(e.fluent, e.value, e.when) for e in move.effects] == [
        (Fluent("location", "robot-1"), 0, ast.When.AT_START),
        (Fluent("location", "robot-1"), 8070450532247991688, ast.When.AT_END)]
    assert (move.lb, move.ub, move.contingent) == (0.0, 3600.0, False)
    condition = water.requirements[0]
    assert condition.when is ast.When.OVER_ALL
    assert (condition.left, condition.right) == (Fluent("location", "robot-1"),
                                                Fluent("location", "plant-1"))
    assert move.span.file.endswith("domain.rmpl") and move.path == "main/move-and-water/move"
    # The plan names the place by what was read, not by its 64-bit id.
    assert (move.text, water.text) == ("(move robot-1 (location plant-1))",
                                       "(water robot-1 plant-1)")
    program = [c for c in tpn.constraints if c.kind is ConstraintKind.PROGRAM]
    assert [(c.lb, c.ub, c.span.line) for c in program] == [(5.0, 100.0, 2)]
    assert (program[0].start, program[0].end) == (tpn.start, tpn.end)
    assert tpn.initial[Fluent("watered", "plant-2")] is False


def test_sequence_slack_semantics():
    with_slack = tpn_of("(define-control-program main (robot-1 plant-1)\n"
                        "  (sequence (:slack t) (move robot-1 1) (move robot-1 2)))")
    links = [c for c in with_slack.constraints if c.kind is ConstraintKind.SEQUENCE]
    assert [(c.lb, c.ub) for c in links] == [(0.0, math.inf)]
    tight = tpn_of("(define-control-program main (robot-1)\n"
                   "  (sequence (:slack nil) (move robot-1 1) (move robot-1 2) (move robot-1 3)))")
    links = [c for c in tight.constraints if c.kind is ConstraintKind.SEQUENCE]
    assert [(c.lb, c.ub) for c in links] == [(0.0, 0.0)] * 2
    first, _, last = tight.episodes
    assert (tight.start, tight.end) == (first.start, last.end)


def test_parallel_forks_and_joins():
    tpn = tpn_of("(define-control-program main (robot-1)\n"
                 "  (parallel (:slack nil) (move robot-1 1) (move robot-1 2)))")
    fork, join = tpn.start, tpn.end
    parallel = [c for c in tpn.constraints if c.kind is ConstraintKind.PARALLEL]
    assert len(parallel) == 4 and all(c.ub == 0.0 for c in parallel)
    assert {c.start for c in parallel if c.end != join} == {fork}


def test_choose_delay_contingent_and_rewards():
    tpn = tpn_of("""(define-control-program wait-for (robot) (declare (primitive)
  (duration (simple :lower-bound 1 :upper-bound 9) :contingent t)))
(define-control-program main (robot-1)
  (choose (with-choice :reward 3 (wait-for robot-1))
          (sequence (delay (simple :lower-bound 2 :upper-bound 4)) (move robot-1 5))))""")
    (choice,) = tpn.choices
    assert [a.reward for a in choice.alternatives] == [3.0, 0.0]
    waiting = tpn.episodes[0]
    assert waiting.contingent and waiting.guard == frozenset({(0, 0)})
    assert tpn.episodes[1].guard == frozenset({(0, 1)})
    delay = [c for c in tpn.constraints if c.kind is ConstraintKind.DELAY]
    assert [(c.lb, c.ub) for c in delay] == [(2.0, 4.0)]
    assert (tpn.start, tpn.end) == (choice.decision, choice.merge)


def test_guards_on_alternatives_are_read_in_the_initial_state():
    tpn = tpn_of("""(define-control-program main (robot-1 plant-1)
  (choose (with-choice :guard (= (watered plant-1) t) (water robot-1 plant-1))
          (move-and-water robot-1 plant-1)))""")
    assert [a.allowed for a in tpn.choices[0].alternatives] == [False, True]


def test_negated_requirements_ground():
    tpn = tpn_of("""(define-control-program check (plant) (declare (primitive)
  (requires (at :start (not (= (watered plant) t))))))
(define-control-program main (plant-1) (check plant-1))""")
    (condition,) = tpn.episodes[0].requirements
    assert not condition.positive and condition.right == Const(True)
    assert condition.when is ast.When.AT_START


def test_any_program_can_be_expanded():
    tpn = tpn_of("(define-control-program main (robot-1) (move robot-1 1))\n"
                 "(define-control-program tour (robot-1 plant-2) (move-and-water robot-1 plant-2))",
                 "tour")
    assert [e.activity for e in tpn.episodes] == ["move", "water"]
    assert tpn.episodes[0].args[1] == 22


@pytest.mark.parametrize("main, message", [
    ("(define-control-program main (robot-9) (move robot-9 1))", "main.rmpl:1:1: error: "
     "parameter 'robot-9' of 'main' is not an object"),
    ("(define-control-program main (robot-1 trash-1)\n  (move-and-water robot-1 trash-1))",
     "trash-1 is a trashcan, which has no attribute 'watered'"),
    ("(define-control-program main (robot-1 plant-1)\n  (move robot-1 plant-1))",
     "(location robot-1) would be plant-1, not of type integer"),
    ("(define-control-program main (robot-1 plant-1)\n  (water plant-1 robot-1))",
     "robot-1 is a robot, which has no attribute 'watered'"),
    ("(define-control-program main (robot-1 trash-1)\n  (move-and-water robot-1 trash-1))",
     "called from main.rmpl:2"),
])
def test_grounding_errors_name_the_call(main, message):
    with pytest.raises(DomainError, match="error") as caught:
        tpn_of(main)
    assert message in str(caught.value)


def test_unknown_program_to_expand():
    with pytest.raises(DomainError, match="no control program named 'mian'"):
        tpn_of("(define-control-program main (robot-1) (move robot-1 1))", "mian")

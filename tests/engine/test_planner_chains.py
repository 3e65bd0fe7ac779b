"""Issue 18, section 4, point 3: conflict learning on chained choices.

Choice i (1..n) sets cell i to 1 (first alternative) or 2 (second) and requires cell i - 1 equal
to cell i; cell 0 is 2 in the initial state. By hand, only the all-second assignment is feasible,
and a candidate fails at the first i whose cell differs from cell i - 1: that failure depends on
choices i - 1 and i alone. The planner must find the plan with few candidates (counted, never
timed) and learn only conflicts that the brute-force oracle confirms.
"""

from __future__ import annotations

import itertools

import pytest

from engine.planning.domain import build_domain
from engine.planning.planner import plan
from engine.planning.qsp import PlanStatus
from engine.planning.tpn import expand
from engine.planning.validate import validate
from grammar.parse import parse


def chained(n: int) -> str:
    """The chained-choice RMPL of ``n`` binary choices, one choice per line."""
    objects = " ".join(f"(c{i} (make-instance 'cell :v {2 if i == 0 else 0}))"
                       for i in range(n + 1))
    choices = "\n".join(f"  (choose (sequence (put c{i} 1) (same c{i - 1} c{i}))"
                        f" (sequence (put c{i} 2) (same c{i - 1} c{i})))" for i in range(1, n + 1))
    return f"""(defclass cell () ((v :initarg :v :accessor v :type integer)))
(define-initial-state s () (:objects {objects}))
(define-control-program put (c x) (declare (primitive) (effect (at :end (= (v c) x)))
  (duration (simple :lower-bound 1 :upper-bound 1))))
(define-control-program same (a b) (declare (primitive) (requires (over :all (= (v a) (v b))))
  (duration (simple :lower-bound 1 :upper-bound 1))))
(define-control-program main () (sequence
{choices}))
"""


def feasible(assignment: dict[int, int]) -> bool:
    """The hand-derived oracle: every cell ends equal to cell 0's 2, i.e. every choice second."""
    values = [2] + [1 if assignment[i] == 0 else 2 for i in range(len(assignment))]
    return all(a == b for a, b in zip(values, values[1:]))


def _tpn(n: int):
    return expand(build_domain([parse(chained(n), "chain.rmpl")]))


def test_every_learned_conflict_is_one_the_brute_force_oracle_confirms():
    n = 6
    result = plan(_tpn(n))
    assert result.status is PlanStatus.OK
    assignments = [dict(enumerate(bits)) for bits in itertools.product((0, 1), repeat=n)]
    assert [a for a in assignments if feasible(a)] == [dict.fromkeys(range(n), 1)]
    for conflict in result.learned:
        assert conflict.choices
        containing = [a for a in assignments
                      if all(a[c] == alternative for c, alternative in conflict.choices)]
        assert not any(feasible(a) for a in containing), sorted(conflict.choices)


@pytest.mark.parametrize("n", [13, 20])
def test_chained_choices_are_planned_in_few_candidates(n):
    tpn = _tpn(n)
    result = plan(tpn)
    assert result.status is PlanStatus.OK
    assert result.candidates <= 30
    assert {c.choice: c.alternative for c in result.qsp.choices} == dict.fromkeys(range(n), 1)
    assert validate(tpn, result.qsp) == []
    # Each failure depends on two neighbouring choices at most (the first on choice 0 alone).
    assert all(len(conflict.choices) <= 2 for conflict in result.learned)
    for conflict in result.learned:
        assert not all(alternative == 1 for _, alternative in conflict.choices)


def test_giving_up_does_not_claim_nothing_in_the_sketch_makes_a_requirement_true():
    result = plan(_tpn(13), max_candidates=1)
    assert result.status is PlanStatus.GAVE_UP
    text = result.conflict.explanation
    assert "nothing in the sketch" not in text
    # The first candidate fails at cell 1 = 1 against cell 0 = 2; the other branch of choice 1,
    # which writes 2 into cell 1, is named by its line.
    line = next(number for number, row in enumerate(chained(13).splitlines(), 1)
                if "(put c1 2)" in row)
    assert f"chain.rmpl:{line}" in text

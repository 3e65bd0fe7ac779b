"""The choice search: optimal over nested choices of any reward sign, and conflict-directed.

Optimality is checked against brute-force enumeration of every complete assignment, each judged
by an exact Floyd-Warshall written here (the sketches are purely temporal).
"""

from __future__ import annotations

import math
from fractions import Fraction

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from engine.planning.domain import build_domain
from engine.planning.planner import plan
from engine.planning.kinds import PlanStatus
from engine.planning.tpn import expand
from engine.planning.validate import validate
from grammar.parse import parse

DELAY = "(delay (simple :lower-bound {} :upper-bound {}))"


def tpn_of(main: str, extra: str = ""):
    return expand(build_domain([parse(extra + main, "main.rmpl")]))


def test_a_nested_choice_counts_only_inside_its_branch():
    main = f"""(define-control-program main ()
  (choose (with-choice :reward 0 (choose (with-choice :reward 10 {DELAY.format(1, 1)})
                                         (with-choice :reward 10 {DELAY.format(2, 2)})))
          (with-choice :reward 5 {DELAY.format(3, 3)})))"""
    result = plan(tpn_of(main))
    assert result.status is PlanStatus.OK and result.qsp.reward == 10


def test_negative_rewards_are_bounded_too():
    main = f"""(define-control-program main ()
  (choose (with-choice :reward 3 (choose (with-choice :reward -10 {DELAY.format(1, 1)})
                                         (with-choice :reward -8 {DELAY.format(2, 2)})))
          (with-choice :reward -4 {DELAY.format(3, 3)})))"""
    result = plan(tpn_of(main))
    assert result.qsp.reward == -4 and result.candidates == 1


# ------------------------------------------------------------------ brute force


@st.composite
def choice_sketches(draw, depth=0):
    kind = draw(st.sampled_from(["delay", "seq", "choose", "choose", "deadline"]
                                if depth < 3 else ["delay"]))
    if kind == "delay":
        low = draw(st.integers(0, 6))
        return DELAY.format(low, low + draw(st.integers(0, 4)))
    if kind == "deadline":
        return (f"(with-temporal-constraint (simple-temporal :upper-bound "
                f"{draw(st.integers(0, 12))}) {draw(choice_sketches(depth + 1))})")
    parts = draw(st.lists(choice_sketches(depth + 1), min_size=1, max_size=3))
    if kind == "seq":
        return "(sequence " + " ".join(parts) + ")"
    rewards = draw(st.lists(st.integers(-9, 9), min_size=len(parts), max_size=len(parts)))
    return "(choose " + " ".join(f"(with-choice :reward {r} {p})"
                                 for r, p in zip(rewards, parts)) + ")"


def assignments(tpn, chosen=frozenset()):
    open_ = [c for c in tpn.choices if c.guard <= chosen and c.id not in {a for a, _ in chosen}]
    if not open_:
        yield chosen
        return
    for alternative in open_[0].alternatives:
        yield from assignments(tpn, chosen | {(open_[0].id, alternative.index)})


def consistent(tpn, chosen) -> bool:
    n = len(tpn.events)
    d = [[Fraction(0) if i == j else math.inf for j in range(n)] for i in range(n)]
    for c in tpn.constraints:
        if c.guard <= chosen:
            d[c.start][c.end] = min(d[c.start][c.end], c.ub)
            d[c.end][c.start] = min(d[c.end][c.start], -c.lb)
    for k in range(n):
        for i in range(n):
            for j in range(n):
                if d[i][k] + d[k][j] < d[i][j]:
                    d[i][j] = d[i][k] + d[k][j]
    return all(d[i][i] >= 0 for i in range(n))


def reward_of(tpn, chosen):
    return sum((tpn.choices[c].alternatives[a].reward for c, a in chosen), Fraction(0))


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(choice_sketches())
def test_the_best_feasible_assignment_is_returned(body):
    tpn = tpn_of(f"(define-control-program main () {body})")
    feasible = [reward_of(tpn, a) for a in assignments(tpn) if consistent(tpn, a)]
    result = plan(tpn)
    if not feasible:
        assert result.status is PlanStatus.INFEASIBLE
        return
    assert result.status is PlanStatus.OK
    assert result.qsp.reward == max(feasible)
    assert validate(tpn, result.qsp) == []


# ------------------------------------------------------------------ learning


THINGS = "".join(f"""(defclass thing-{i} () ((x :initarg :x :accessor x-{i} :type integer)))
(define-control-program need-{i} (o) (declare (primitive)
  (requires (at :start (= (x-{i} o) 1))) (duration (simple :lower-bound 1 :upper-bound 1))))
(define-control-program set-{i} (o) (declare (primitive)
  (effect (at :start (= (x-{i} o) 2))) (duration (simple :lower-bound 1 :upper-bound 1))))
""" for i in range(10))
OBJECTS = "(define-initial-state s () (:objects " + " ".join(
    f"(a-{i} (make-instance 'thing-{i} :x 1))" for i in range(10)) + "))"


def _ten_independent_choices():
    """The rewarding branch of each choice writes the value its own check needs at the check's
    instant (no ordering resolves that threat); only the all-zero-reward combination works."""
    branches = " ".join(
        f"(choose (with-choice :reward 10 (parallel (:slack nil) (need-{i} a-{i}) (set-{i} a-{i})))"
        f" (with-choice :reward 0 (need-{i} a-{i})))" for i in range(10))
    params = " ".join(f"a-{i}" for i in range(10))
    return tpn_of(f"(define-control-program main ({params}) (parallel {branches}))",
                  THINGS + OBJECTS)


def test_ten_independent_choices_learn_one_choice_each():
    tpn = _ten_independent_choices()
    result = plan(tpn)
    assert result.status is PlanStatus.OK and result.qsp.reward == 0
    assert result.candidates < 50
    assert all(len(conflict.choices) == 1 for conflict in result.learned)
    assert validate(tpn, result.qsp) == []


def test_giving_up_says_which_limit_and_claims_nothing():
    tpn = _ten_independent_choices()
    result = plan(tpn, max_candidates=3)
    assert result.status is PlanStatus.GAVE_UP
    assert result.conflict.explanation.startswith(
        "gave up before deciding: 3 choice assignments tried (max_candidates) ran out")
    assert "nothing in the sketch" not in result.conflict.explanation

"""The semantics of docs/rmpl.md, "What a plan means", on small hand-derived sketches.

Every plan returned is checked by engine.planning.validate, which shares no code with the planner.
"""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from engine.planning.domain import DomainError, build_domain
from engine.planning.planner import INSTANT, plan
from engine.planning.qsp import PlanResult
from engine.planning.kinds import PlanStatus, ConstraintKind
from engine.planning.tpn import EpisodeBounds, expand
from engine.planning.validate import validate
from grammar.errors import GroundplanError
from grammar.parse import parse

THINGS = """(defclass thing ()
  ((x :initarg :x :accessor x :type integer)
   (busy :initarg :busy :accessor busy :type boolean)
   (color :initarg :color :accessor color :type (member :red :blue :green))))
(define-initial-state s () (:objects
  (a (make-instance 'thing :x 1 :busy nil :color :red))))
(define-control-program need-one-at-start (o) (declare (primitive)
  (requires (at :start (= (x o) 1))) (duration (simple :lower-bound 1 :upper-bound 1))))
(define-control-program set-two-at-start (o) (declare (primitive)
  (effect (at :start (= (x o) 2))) (duration (simple :lower-bound 1 :upper-bound 1))))
(define-control-program use (o) (declare (primitive)
  (requires (at :start (= (busy o) nil)))
  (effect (and (at :start (= (busy o) t)) (at :end (= (busy o) nil))))
  (duration (simple :lower-bound 3 :upper-bound 3))))
(define-control-program look (o) (declare (primitive)
  (requires (over :all (not (= (color o) :red)))) (duration (simple :lower-bound 1 :upper-bound 1))))
(define-control-program paint (o c) (declare (primitive)
  (effect (at :end (= (color o) c))) (duration (simple :lower-bound 1 :upper-bound 1))))
(define-control-program wait (d) (declare (primitive)
  (duration (simple :lower-bound 0 :upper-bound 100))))
"""


def domain_of(main: str, extra: str = ""):
    return build_domain([parse(THINGS + extra, "things.rmpl"), parse(main, "main.rmpl")])


def run(main: str, extra: str = "", **options) -> PlanResult:
    tpn = expand(domain_of(main, extra))
    result = plan(tpn, **options)
    if result.status is PlanStatus.OK:
        assert validate(tpn, result.qsp) == []
    return result


# ------------------------------------------------------------------ instants


def test_a_write_at_the_instant_of_a_check_breaks_it():
    result = run("""(define-control-program main (a)
  (parallel (:slack nil) (need-one-at-start a) (set-two-at-start a)))""")
    assert result.status is PlanStatus.INFEASIBLE
    with_slack = run("""(define-control-program main (a)
  (parallel (need-one-at-start a) (set-two-at-start a)))""")
    assert with_slack.status is PlanStatus.OK
    times = {e.id: e.earliest for e in with_slack.qsp.events}
    need, setter = with_slack.qsp.episodes
    # The write is ordered strictly after the check it would break.
    assert times[setter.start] - times[need.start] >= float(INSTANT)


LOCK = """(define-control-program main (a)
  (with-temporal-constraint (simple-temporal :upper-bound {deadline})
    (parallel (use a) (use a) (use a))))"""


@pytest.mark.parametrize(("deadline", "status"), [
    ("8.999", PlanStatus.INFEASIBLE), ("9", PlanStatus.INFEASIBLE),
    ("9.001", PlanStatus.INFEASIBLE), ("9.002", PlanStatus.OK)])
def test_three_uses_of_a_lock_never_overlap(deadline, status):
    # Each use frees the lock at its end; the next takes it strictly later (two writes of
    # different values never share an instant): 3 + 3 + 3 s and two instants of 1 ms.
    result = run(LOCK.format(deadline=deadline))
    assert result.status is status
    if status is PlanStatus.OK:
        times = {e.id: e.earliest for e in result.qsp.events}
        spans = sorted((times[e.start], times[e.end]) for e in result.qsp.episodes)
        for (_, end), (start, _) in zip(spans, spans[1:]):
            assert start > end


def test_a_write_threatens_only_when_its_value_can_break_the_requirement():
    blue_first = """(define-control-program main (a)
  (sequence (paint a :blue) (parallel (look a) (paint a :green))))"""
    result = run(blue_first)
    assert result.status is PlanStatus.OK
    assert not [c for c in result.qsp.constraints if c.kind is ConstraintKind.THREAT
                and "green" in c.text]
    red_too = run("""(define-control-program main (a)
  (sequence (paint a :blue) (parallel (:slack nil) (look a) (paint a :red))))""")
    assert red_too.status is PlanStatus.INFEASIBLE


def test_an_activity_writing_two_values_at_one_instant_is_a_domain_error():
    extra = """(define-control-program flicker (o) (declare (primitive)
  (effect (and (at :end (= (x o) 3)) (at :end (= (x o) 4))))))"""
    with pytest.raises(DomainError) as caught:
        expand(domain_of("(define-control-program main (a) (flicker a))", extra))
    assert "things.rmpl:" in str(caught.value) and "both 3 and 4" in str(caught.value)


def test_an_activity_never_supports_its_own_requirement_at_one_instant():
    extra = """(define-control-program self-made (o) (declare (primitive)
  (requires (at :end (= (x o) 5))) (effect (at :end (= (x o) 5)))))
(define-control-program early-1 (o) (declare (primitive)
  (requires (at :end (= (x o) 6))) (effect (at :start (= (x o) 6)))
  (duration (simple :lower-bound 0 :upper-bound 1))))
(define-control-program early-0 (o) (declare (primitive)
  (requires (at :end (= (x o) 6))) (effect (at :start (= (x o) 6)))
  (duration (simple :lower-bound 0 :upper-bound 0))))"""
    assert run("(define-control-program main (a) (self-made a))", extra).status is \
        PlanStatus.INFEASIBLE
    # Its start effect does support its end requirement, once the two are apart.
    assert run("(define-control-program main (a) (early-1 a))", extra).status is PlanStatus.OK
    assert run("(define-control-program main (a) (early-0 a))", extra).status is \
        PlanStatus.INFEASIBLE


# ------------------------------------------------------------------ exact time


def steps(durations: list[str], deadline: str) -> str:
    calls = " ".join(f"(delay (simple :lower-bound {d} :upper-bound {d}))" for d in durations)
    return (f"(define-control-program main () (with-temporal-constraint (simple-temporal "
            f":upper-bound {deadline}) (sequence {calls})))")


@pytest.mark.parametrize(("durations", "deadline", "status"), [
    (["1.1", "2.2"], "3.3", PlanStatus.OK),
    (["0.7", "0.1"], "0.8", PlanStatus.OK),
    (["0.1"] * 10, "1", PlanStatus.OK),
    (["0.1"] * 10, "0.9999999", PlanStatus.INFEASIBLE),
    ([str(2 ** 53 + 1)], str(2 ** 53), PlanStatus.INFEASIBLE),
    ([str(2 ** 53 + 1)], str(2 ** 53 + 1), PlanStatus.OK),
])
def test_bounds_are_exact_decimals(durations, deadline, status):
    result = run(steps(durations, deadline))
    assert result.status is status
    if status is PlanStatus.INFEASIBLE:
        relaxation = result.conflict.relaxation
        assert relaxation.new == sum(Fraction(d) for d in durations)


def test_the_shortfall_of_a_huge_exact_bound_is_one_second():
    result = run(steps([str(2 ** 53 + 1)], str(2 ** 53)))
    assert result.conflict.explanation.endswith("(short by 1 s)")
    assert result.conflict.relaxation.text.endswith(f"from {2 ** 53} to {2 ** 53 + 1}")


@pytest.mark.parametrize("number", ["1e400", "1" + "0" * 400, "-1e400"])
def test_a_bound_beyond_a_float_is_bad_input_at_its_place(number):
    with pytest.raises(GroundplanError) as caught:
        domain_of(steps(["1"], number))
    assert "main.rmpl:1:" in str(caught.value)


@pytest.mark.parametrize("word", ["inf", "nan"])
def test_inf_and_nan_are_not_bounds(word):
    with pytest.raises(GroundplanError) as caught:
        domain_of(steps(["1"], word))
    assert "main.rmpl:1:" in str(caught.value)


def test_json_never_holds_nan_or_infinity():
    import json
    result = run("(define-control-program main (a) (parallel (use a) (look a)))")
    text = json.dumps(result.to_json(), allow_nan=False)
    assert "Infinity" not in text and "NaN" not in text


# ------------------------------------------------------------------ nesting


def test_five_hundred_nested_sequences_plan():
    text = "(define-control-program main () " + "(sequence " * 500 + \
        "(delay (simple :lower-bound 1 :upper-bound 2))" + ")" * 500 + ")"
    result = run(text)
    assert result.status is PlanStatus.OK
    assert max(e.earliest for e in result.qsp.events) == 1


@pytest.mark.parametrize("form", ["(sequence)", "(parallel)"])
def test_an_empty_form_is_one_instant(form):
    result = run(f"(define-control-program main () (sequence (delay (simple :lower-bound 2 "
                 f":upper-bound 2)) {form}))")
    assert result.status is PlanStatus.OK
    assert {e.earliest for e in result.qsp.events if e.id == result.qsp.end} == {2}


# ------------------------------------------------------------------ the geometry hook


def test_episode_bounds_from_a_hook_are_intersected_and_named():
    main = """(define-control-program main (a)
  (with-temporal-constraint (simple-temporal :upper-bound 10)
    (sequence (wait 1) (wait 2))))"""
    seen = []

    def geometry(tpn, episode):
        seen.append(len(tpn.constraints))
        if episode.args == (2,):
            return EpisodeBounds(12.4, None, "the 12.4 m free path from p(1) to p(7) at 1.0 m/s")
        return EpisodeBounds(0.5, 200.0, "a short hop")

    tpn = expand(domain_of(main), episode_bounds=geometry)
    assert len(set(seen)) == 1 and seen[0] == len(tpn.constraints)  # called on the whole TPN
    first, second = tpn.episodes
    assert (first.lb, first.ub) == (Fraction(1, 2), 100)
    assert (second.lb, second.ub) == (Fraction("12.4"), 100)
    result = plan(tpn)
    assert result.status is PlanStatus.INFEASIBLE
    sources = [item.source for item in result.conflict.items]
    assert "the 12.4 m free path from p(1) to p(7) at 1.0 m/s" in sources
    assert result.conflict.relaxation.new == Fraction("12.9")


# ------------------------------------------------------------------ the validator


def test_the_validator_rejects_a_plan_without_its_threat_orderings():
    tpn = expand(domain_of(LOCK.format(deadline=20)))
    result = plan(tpn)
    assert validate(tpn, result.qsp) == []
    threats = [c for c in result.qsp.constraints if c.kind is ConstraintKind.THREAT]
    assert threats
    bare = dataclasses.replace(result.qsp, constraints=tuple(
        c for c in result.qsp.constraints if c.kind is not ConstraintKind.THREAT))
    problems = validate(tpn, bare)
    assert any("requires" in p or "one instant" in p for p in problems)


def test_a_plan_result_checks_its_own_invariant():
    result = run("(define-control-program main (a) (paint a :blue))")
    with pytest.raises(ValueError, match="OK exactly when there is a QSP"):
        PlanResult(PlanStatus.INFEASIBLE, result.qsp, None)
    with pytest.raises(ValueError):
        PlanResult(PlanStatus.OK, None, None)


def test_windows_are_exact_to_the_millisecond():
    result = run(LOCK.format(deadline="9.002"))
    assert result.qsp.events[-1].latest in (9.002, math.inf) or \
        max(e.latest for e in result.qsp.events) == 9.002


# ------------------------------------------------------------------ relaxations


TWO_DEADLINES = """(define-control-program main () (sequence
  (with-temporal-constraint (simple-temporal :upper-bound {first})
    (delay (simple :lower-bound 6 :upper-bound 7)))
  (with-temporal-constraint (simple-temporal :upper-bound {second})
    (delay (simple :lower-bound 3.5 :upper-bound 7)))))"""


def test_a_conflict_that_needs_two_bounds_loosened_gets_both():
    result = run(TWO_DEADLINES.format(first=5, second=2))
    assert result.status is PlanStatus.INFEASIBLE
    assert result.conflict.relaxation is None  # no single bound is enough
    changes = [(r.source, r.old, r.new) for r in result.conflict.relaxations]
    assert changes == [("main.rmpl:2", 5, 6), ("main.rmpl:4", 2, Fraction("3.5"))]
    assert run(TWO_DEADLINES.format(first=6, second="3.5")).status is PlanStatus.OK
    # Each is needed: less on either side stays infeasible.
    assert run(TWO_DEADLINES.format(first="5.999", second="3.5")).status is PlanStatus.INFEASIBLE
    assert run(TWO_DEADLINES.format(first=6, second="3.499")).status is PlanStatus.INFEASIBLE
    data = result.to_json()
    assert [r["new"] for r in data["relaxations"]] == [6, 3.5]


def test_a_single_relaxation_is_also_the_set():
    result = run(TWO_DEADLINES.format(first=5, second=4))
    assert [r.text for r in result.conflict.relaxations] == [result.conflict.relaxation.text]


# ------------------------------------------------------------------ uncertainty


WAITS = """(define-control-program wait () (declare (primitive)
  (duration (simple :lower-bound 20 :upper-bound 40) :contingent t)))
(define-control-program go () (declare (primitive) (duration (simple :lower-bound 1 :upper-bound 2))))
"""


def test_a_plan_must_be_dynamically_controllable_by_default():
    from engine.planning.kinds import Control
    late = WAITS + "(define-control-program main () (with-temporal-constraint " \
                   "(simple-temporal :upper-bound 30) (wait)))"
    tpn = expand(build_domain([parse(late, "w.rmpl")]))
    result = plan(tpn)
    assert result.status is PlanStatus.INFEASIBLE
    assert result.conflict.items[0].bound == "[20, 40]"
    assert "not controllable" in result.conflict.explanation
    assert "(wait)" in result.conflict.explanation
    assert plan(tpn, controllability=Control.CONSISTENT).status is PlanStatus.OK


def test_strong_controllability_can_be_required():
    from engine.planning.kinds import Control
    tight = WAITS + "(define-control-program main () (sequence (:slack nil) (wait) (go)))"
    tpn = expand(build_domain([parse(tight, "w.rmpl")]))
    # The go must start the instant the wait ends: reactive dispatch manages, a fixed schedule
    # does not.
    assert plan(tpn).status is PlanStatus.OK
    assert plan(tpn, controllability=Control.STRONG).status is PlanStatus.INFEASIBLE


def test_a_branch_that_is_not_controllable_is_pruned_like_any_conflict():
    text = WAITS + """(define-control-program main ()
  (choose (with-choice :reward 5 (with-temporal-constraint (simple-temporal :upper-bound 30) (wait)))
          (with-choice :reward 1 (wait))))"""
    result = plan(expand(build_domain([parse(text, "w.rmpl")])))
    assert result.status is PlanStatus.OK and result.qsp.reward == 1
    assert [sorted(k.choices) for k in result.learned] == [[(0, 0)]]
    assert result.qsp.dynamically_controllable is True


# ------------------------------------------------------------------ random sketches


@st.composite
def shared_sketches(draw, depth=0):
    kind = draw(st.sampled_from(["call", "call", "seq", "par", "choose", "deadline"]
                                if depth < 3 else ["call"]))
    if kind == "call":
        return draw(st.sampled_from(["(use a)", "(look a)", "(paint a :blue)", "(paint a :red)",
                                     "(paint a :green)", "(need-one-at-start a)",
                                     "(set-two-at-start a)", "(wait 1)"]))
    if kind == "deadline":
        return (f"(with-temporal-constraint (simple-temporal :upper-bound "
                f"{draw(st.integers(1, 12))}) {draw(shared_sketches(depth + 1))})")
    parts = draw(st.lists(shared_sketches(depth + 1), min_size=1, max_size=3))
    if kind == "choose":
        rewards = draw(st.lists(st.integers(-3, 3), min_size=len(parts), max_size=len(parts)))
        return "(choose " + " ".join(f"(with-choice :reward {r} {p})"
                                     for r, p in zip(rewards, parts)) + ")"
    slack = draw(st.sampled_from(["t", "t", "nil"]))
    return f"({'sequence' if kind == 'seq' else 'parallel'} (:slack {slack}) {' '.join(parts)})"


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(shared_sketches())
def test_every_plan_of_random_sketches_over_shared_attributes_is_valid(body):
    # run() checks every plan with the validator; a failure must come with its conflict.
    result = run(f"(define-control-program main (a) {body})", max_attempts=20_000,
                 relax_attempts=2_000)
    if result.status is not PlanStatus.OK:
        assert result.conflict is not None

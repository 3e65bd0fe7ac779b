"""Kirk on hand-checked sketches, the thesis mission, threats, choices, conflicts, random TPNs."""

from __future__ import annotations

import gc
import math
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from engine.planning.domain import build_domain
from engine.planning.planner import INSTANT, plan
from engine.planning.relax import smallest_loosening
from engine.planning.kinds import PlanStatus, ConstraintKind
from engine.planning.tpn import expand
from engine.planning.validate import validate
from grammar.parse import parse, parse_file

REPOSITORY = Path(__file__).resolve().parents[2]
OFFICE = REPOSITORY / "engine" / "scene" / "worlds" / "office" / "domain.rmpl"
THESIS = REPOSITORY / "tests" / "fixtures" / "thesis" / "corrected"

STATE = """(define-initial-state s () (:objects
  (plant-1 (make-instance 'plant :location 11))
  (plant-2 (make-instance 'plant :location 22))
  (plant-3 (make-instance 'plant :location 33))
  (robot-1 (make-instance 'robot :id 1 :location 1))
  (robot-2 (make-instance 'robot :id 2 :location 5))))
"""


def line_of(path: Path, text: str) -> int:
    """The first line of ``path`` that contains ``text`` (1-based)."""
    return next(number for number, line in enumerate(path.read_text().splitlines(), 1)
                if text in line)


def checked(tpn, **options):
    """``plan(tpn)``, with every plan it returns checked by the independent validator."""
    result = plan(tpn, **options)
    if result.status is PlanStatus.OK:
        assert validate(tpn, result.qsp) == []
    return result


def plan_text(main: str, extra: str = ""):
    programs = [parse_file(OFFICE), parse(STATE, "state.rmpl"), parse(main, "main.rmpl")]
    if extra:
        programs.append(parse(extra, "extra.rmpl"))
    return checked(expand(build_domain(programs)))


def thesis(main_text: str | None = None):
    main = parse_file(THESIS / "listing-3.5.rmpl") if main_text is None else \
        parse(main_text, "listing-3.5.rmpl")
    return checked(expand(build_domain([parse_file(OFFICE),
                                        parse_file(THESIS / "listing-3.4.rmpl"), main])))


def windows(qsp):
    return [(e.earliest, e.latest) for e in qsp.events]


def test_thesis_mission_plans_with_the_right_windows():
    result = thesis()
    assert result.status is PlanStatus.OK
    qsp = result.qsp
    # move [0, 3600], water [2, 5], slack between steps, main within [5, 100]. A move writes the
    # robot's location twice (in transit at its start, the place at its end), a strict instant
    # (INSTANT, 1 ms) apart, and the next move starts strictly after the watering before it:
    # 3 x 1 ms + 3 x 2 s + 2 x 1 ms = 6.005 s; events slip by 93.995 s.
    assert windows(qsp) == [(0, 0), (0.001, 93.996), (0.001, 93.996), (2.001, 95.996),
                            (2.002, 95.997), (2.003, 95.998), (2.003, 95.998), (4.003, 97.998),
                            (4.004, 97.999), (4.005, 98), (4.005, 98), (6.005, 100)]
    # Each water is linked to the move before it; each move's start ("not in transit") to the
    # initial place or the end of the move before it.
    assert [(link.producer_label, link.consumer) for link in qsp.causal_links] == [
        ("ep0", 1), ("ep2", 3), ("ep4", 5), ("initial", 0), ("ep0", 2), ("ep2", 4)]
    threats = [c for c in qsp.constraints if c.kind is ConstraintKind.THREAT]
    assert sorted((c.source_event, c.target_event, c.lb) for c in threats) == [
        (0, 1, INSTANT), (3, 4, INSTANT), (3, 5, INSTANT), (4, 5, INSTANT), (7, 8, INSTANT),
        (7, 9, INSTANT), (8, 9, INSTANT)]
    assert qsp.dispatchable is not None


def test_thesis_mission_with_a_deadline_too_short_explains_itself():
    text = (THESIS / "listing-3.5.rmpl").read_text().replace(":upper-bound 100",
                                                               ":upper-bound 5")
    result = thesis(text)
    assert result.status is PlanStatus.INFEASIBLE and result.qsp is None
    conflict = result.conflict
    assert conflict.explanation.startswith("the 3 waters need at least 6 s and the 3 moves need "
                                           "at least 0 s, but main allows at most 5 s between "
                                           "its start and end")
    sources = {item.source: item.bound for item in conflict.items}
    assert sources["listing-3.5.rmpl:2"] == "<= 5"
    assert sources[f"{OFFICE}:{line_of(OFFICE, ':lower-bound 2 :upper-bound 5')}"] == ">= 2"
    relaxation = conflict.relaxation
    # 6 s of watering, three moves of two writes an instant apart, and two moves ordered
    # strictly after the waterings before them.
    assert (relaxation.source, relaxation.old, relaxation.new) == (
        "listing-3.5.rmpl:2", 5, Fraction("6.005"))
    assert thesis(text.replace(":upper-bound 5", ":upper-bound 6.005")).status is PlanStatus.OK
    assert thesis(text.replace(":upper-bound 5", ":upper-bound 6.004")).status is \
        PlanStatus.INFEASIBLE


def test_minimum_duration_that_cannot_fit_is_relaxed_at_its_source():
    result = plan_text("""(define-control-program main (robot-1 plant-1)
  (with-temporal-constraint (simple-temporal :upper-bound 60)
    (sequence (delay (simple :lower-bound 100 :upper-bound 200)) (move-and-water robot-1 plant-1))))""")
    assert result.status is PlanStatus.INFEASIBLE
    assert "the delay needs at least 100 s" in result.conflict.explanation
    # 100 s of delay, a move of two writes an instant apart, 2 s of watering; the deadline wins a
    # tie with the delay (42.001 s each).
    assert result.conflict.relaxation.new == Fraction("102.001")


def test_parallel_sketch_is_serialised_by_threat_orderings():
    result = plan_text("""(define-control-program main (robot-1 plant-1 plant-2 plant-3)
  (parallel (:slack t)
    (move-and-water robot-1 plant-1)
    (move-and-water robot-1 plant-2)
    (move-and-water robot-1 plant-3)))""")
    assert result.status is PlanStatus.OK
    qsp = result.qsp
    threats = [c for c in qsp.constraints if c.kind is ConstraintKind.THREAT]
    assert threats
    check_location_semantics(qsp)
    # Serialised: the waters cannot overlap in any schedule, so the mission takes at least 6 s.
    end = next(e for e in qsp.events if e.id == qsp.end)
    assert end.earliest >= 6


PLACES = {"plant-1": 11, "plant-2": 22, "plant-3": 33}


def check_location_semantics(qsp):
    """In the earliest schedule every water sees its robot at its plant for the whole watering:
    its producer moved there no later than the start, and no move elsewhere ends from the
    production until the end (a write exactly at the end happens after the read)."""
    times = {e.id: e.earliest for e in qsp.events}
    for constraint in qsp.constraints:
        gap = times[constraint.target_event] - times[constraint.source_event]
        assert gap >= constraint.lb - 1e-9 and gap <= constraint.ub + 1e-9, constraint
    episodes = {e.id: e for e in qsp.episodes}
    moves = [(times[e.end], e) for e in qsp.episodes if e.activity == "move"]
    for water in (e for e in qsp.episodes if e.activity == "water"):
        start, end = times[water.start], times[water.end]
        link = next(link for link in qsp.causal_links if link.consumer == water.id)
        producer = episodes[link.producer]
        assert producer.args[1] == PLACES[str(water.args[1])]
        produced = times[producer.end]
        assert produced <= start + 1e-9
        elsewhere = [m for t, m in moves if produced - 1e-9 <= t < end - 1e-9
                     and m.args[1] != producer.args[1]]
        assert not elsewhere, (water, elsewhere)


def test_choice_with_an_infeasible_first_branch_takes_the_second_and_learns():
    result = plan_text("""(define-control-program main (robot-1 plant-1)
  (with-temporal-constraint (simple-temporal :upper-bound 10)
    (choose
      (with-choice :reward 5
        (sequence (delay (simple :lower-bound 20 :upper-bound 30)) (move-and-water robot-1 plant-1)))
      (with-choice :reward 1 (move-and-water robot-1 plant-1)))))""")
    assert result.status is PlanStatus.OK
    assert [(c.choice, c.alternative) for c in result.qsp.choices] == [(0, 1)]
    assert [sorted(k.choices) for k in result.learned] == [[(0, 0)]]
    assert "the delay needs at least 20 s" in result.learned[0].explanation
    assert result.candidates == 2


def test_best_reward_first():
    result = plan_text("""(define-control-program main (robot-1 plant-1)
  (choose (with-choice :reward 1 (move-and-water robot-1 plant-1))
          (with-choice :reward 7 (sequence (move robot-1 22) (move-and-water robot-1 plant-1)))))""")
    assert [(c.choice, c.alternative) for c in result.qsp.choices] == [(0, 1)]
    assert result.qsp.reward == 7 and result.candidates == 1


def test_learned_conflicts_prune_later_candidates():
    result = plan_text("""(define-control-program main (robot-1 plant-1)
  (with-temporal-constraint (simple-temporal :upper-bound 10)
    (sequence
      (choose (with-choice :reward 9 (delay (simple :lower-bound 50 :upper-bound 60)))
              (delay (simple :lower-bound 1 :upper-bound 2)))
      (choose (with-choice :reward 2 (move-and-water robot-1 plant-1))
              (with-choice :reward 1 (sequence (move robot-1 33) (move-and-water robot-1 plant-1)))))))""")
    assert result.status is PlanStatus.OK
    assert [(c.choice, c.alternative) for c in result.qsp.choices] == [(0, 1), (1, 0)]
    # The long delay's conflict names only choice 0, so its other combination is never tried.
    assert [sorted(k.choices) for k in result.learned] == [[(0, 0)]]
    assert result.candidates == 2


def test_every_branch_infeasible_is_proven_infeasible():
    result = plan_text("""(define-control-program main (robot-1 plant-1)
  (with-temporal-constraint (simple-temporal :upper-bound 1)
    (choose (move-and-water robot-1 plant-1) (sequence (move robot-1 11) (water robot-1 plant-1)))))""")
    assert result.status is PlanStatus.INFEASIBLE
    assert len(result.learned) == 2


def test_requirement_nobody_produces_is_a_conflict_not_an_invention():
    result = plan_text("(define-control-program main (robot-1 plant-1) (water robot-1 plant-1))")
    assert result.status is PlanStatus.INFEASIBLE
    assert "never invents activities" in result.conflict.explanation
    assert result.conflict.items[0].source == \
        f"{OFFICE}:{line_of(OFFICE, '(requires (over :all (= (location robot) (location plant))))')}"


def test_initial_state_produces():
    result = checked(expand(build_domain([
        parse_file(OFFICE),
        parse("(define-initial-state s () (:objects (plant-1 (make-instance 'plant :location 4))"
              " (robot-1 (make-instance 'robot :location 4))))", "s.rmpl"),
        parse("(define-control-program main (robot-1 plant-1)\n"
              "  (parallel (water robot-1 plant-1) (move robot-1 9)))", "m.rmpl")])))
    qsp = result.qsp
    # The water and the move's start (not in transit) both read the initial location.
    assert [(link.producer_label, link.consumer) for link in qsp.causal_links] == [
        ("initial", 0), ("initial", 1)]
    # The move away threatens the initial location twice, at its start (in transit) and at its
    # end: it is promoted after the watering, strictly (events: e0 fork, e1 join, e2/e3 water,
    # e4/e5 move).
    threats = [c for c in qsp.constraints if c.kind is ConstraintKind.THREAT]
    assert [(t.source_event, t.target_event, t.lb) for t in threats] == [
        (3, 4, INSTANT), (3, 5, INSTANT)]


def test_equality_between_two_attributes_both_changed_by_the_plan():
    meet = """(define-control-program meet (robot other) (declare (primitive)
  (requires (over :all (= (location robot) (location other))))
  (duration (simple :lower-bound 1 :upper-bound 2))))"""
    result = plan_text("""(define-control-program main (robot-1 robot-2)
  (sequence (parallel (move robot-1 7) (move robot-2 7)) (meet robot-1 robot-2)))""", meet)
    assert result.status is PlanStatus.OK
    assert sorted(link.producer for link in result.qsp.causal_links
                  if link.consumer == 2) == [0, 1]
    apart = plan_text("""(define-control-program main (robot-1 robot-2)
  (sequence (parallel (move robot-1 7) (move robot-2 8)) (meet robot-1 robot-2)))""", meet)
    assert apart.status is PlanStatus.INFEASIBLE


def test_equality_with_a_static_attribute_uses_its_initial_value():
    result = plan_text("(define-control-program main (robot-1 plant-2)\n"
                       "  (sequence (move robot-1 22) (water robot-1 plant-2)))")
    assert result.status is PlanStatus.OK
    wrong = plan_text("(define-control-program main (robot-1 plant-2)\n"
                      "  (sequence (move robot-1 23) (water robot-1 plant-2)))")
    assert wrong.status is PlanStatus.INFEASIBLE


def test_demotion_keeps_writes_apart():
    result = plan_text("""(define-control-program main (robot-1 plant-1)
  (parallel (:slack t)
    (move-and-water robot-1 plant-1)
    (move robot-1 99)))""")
    qsp = result.qsp
    check_location_semantics(qsp)
    gaps = [c.lb for c in qsp.constraints if c.kind is ConstraintKind.THREAT]
    assert gaps and set(gaps) == {INSTANT}


def test_budget_exhaustion_is_gave_up_not_infeasible():
    result = plan(expand(build_domain([parse_file(OFFICE), parse(STATE, "s.rmpl"), parse(
        """(define-control-program main (robot-1 plant-1 plant-2 plant-3)
  (parallel (:slack t) (move-and-water robot-1 plant-1) (move-and-water robot-1 plant-2)
    (move-and-water robot-1 plant-3)))""", "m.rmpl")])), max_attempts=1)
    assert result.status is PlanStatus.GAVE_UP


# ------------------------------------------------------------------ random TPNs


@st.composite
def sketches(draw, depth=0):
    kind = draw(st.sampled_from(["call", "call", "seq", "par", "wtc", "delay", "choose"]
                                if depth < 3 else ["call", "delay"]))
    if kind == "call":
        plant = draw(st.integers(1, 3))
        return (f"(move-and-water robot-1 plant-{plant})" if draw(st.booleans())
                else f"(go-{draw(st.integers(0, 2))})")
    if kind == "delay":
        lb = draw(st.integers(0, 5))
        return f"(delay (simple :lower-bound {lb} :upper-bound {lb + draw(st.integers(0, 5))}))"
    if kind == "wtc":
        lb = draw(st.integers(0, 10))
        ub = lb + draw(st.integers(0, 40))
        return (f"(with-temporal-constraint (simple-temporal :lower-bound {lb} :upper-bound {ub}) "
                f"{draw(sketches(depth + 1))})")
    parts = draw(st.lists(sketches(depth + 1), min_size=1, max_size=3))
    if kind == "choose":
        rewards = draw(st.lists(st.integers(0, 3), min_size=len(parts), max_size=len(parts)))
        return "(choose " + " ".join(f"(with-choice :reward {r} {p})"
                                     for r, p in zip(rewards, parts)) + ")"
    slack = draw(st.sampled_from(["t", "t", "nil"]))
    return f"({'sequence' if kind == 'seq' else 'parallel'} (:slack {slack}) {' '.join(parts)})"


GO = "\n".join(f"(define-control-program go-{k} () (declare (primitive) (duration (simple "
               f":lower-bound {k} :upper-bound {2 * k + 1}))))" for k in range(3))


def oracle_windows(qsp):
    ids = [e.id for e in qsp.events]
    index = {e: i for i, e in enumerate(ids)}
    n = len(ids)
    d = np.full((n, n), math.inf)
    np.fill_diagonal(d, 0)
    for c in qsp.constraints:
        a, b = index[c.source_event], index[c.target_event]
        d[a, b] = min(d[a, b], c.ub)
        d[b, a] = min(d[b, a], -c.lb)
    for k in range(n):
        d = np.minimum(d, d[:, k, None] + d[None, k, :])
    origin = index[qsp.start]
    return d, origin, index


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sketches())
def test_random_tpn_windows_are_achievable(body):
    main = f"(define-control-program main (robot-1 plant-1 plant-2 plant-3) {body})"
    result = plan_text(main, GO)
    if result.status is not PlanStatus.OK:
        assert result.status is PlanStatus.INFEASIBLE and result.conflict is not None
        return
    qsp = result.qsp
    chosen = [c.choice for c in qsp.choices]
    assert len(set(chosen)) == len(chosen)  # one alternative per active choice
    d, origin, index = oracle_windows(qsp)
    assert (np.diag(d) >= -1e-9).all()
    for event in qsp.events:
        i = index[event.id]
        assert event.latest == pytest.approx(d[origin, i]) or math.isinf(event.latest)
        assert event.earliest == pytest.approx(-d[i, origin])
    # The earliest and the latest times are each an explicit schedule meeting every constraint.
    for pick in ("earliest", "latest"):
        times = {e.id: getattr(e, pick) for e in qsp.events}
        if any(math.isinf(t) for t in times.values()):
            continue
        for c in qsp.constraints:
            gap = times[c.target_event] - times[c.source_event]
            assert c.lb - 1e-6 <= gap <= c.ub + 1e-6
    check_location_semantics(qsp)


def test_a_choice_whose_guards_all_fail_is_explained():
    result = plan_text("""(define-control-program main (robot-1 plant-1)
  (choose (with-choice :guard (= (watered plant-1) t) (move-and-water robot-1 plant-1))))""")
    assert result.status is PlanStatus.INFEASIBLE and result.candidates == 0
    assert result.conflict.items[0].source == "main.rmpl:2"
    assert "every guard is false" in result.conflict.explanation


def test_threats_that_cannot_be_ordered_are_explained():
    # Without slack both branches start and end together, so one robot cannot serve both: both
    # moves start at the fork's instant, and each one's write of "in transit" breaks the other's
    # requirement at its start. Loosening the join alone cannot help.
    result = plan_text("""(define-control-program main (robot-1 plant-1 plant-2)
  (parallel (:slack nil) (move-and-water robot-1 plant-1) (move-and-water robot-1 plant-2)))""")
    assert result.status is PlanStatus.INFEASIBLE
    conflict = result.conflict
    assert conflict.explanation == (
        "serialised because they all use (location robot-1), the 2 moves and 2 waters do not fit "
        "their bounds, and loosening no single one of them makes the mission feasible")
    assert "every way to satisfy it fails" in conflict.details[0]
    options = " ".join(conflict.details[1:])
    assert "the parallel join allows at most 0 s" in options
    assert "the water needs at least 2 s" in options
    assert conflict.relaxation is None
    assert any(item.source == "main.rmpl:2" for item in conflict.items)
    # With slack it plans, one branch after the other.
    assert plan_text("""(define-control-program main (robot-1 plant-1 plant-2)
  (parallel (:slack t) (move-and-water robot-1 plant-1) (move-and-water robot-1 plant-2)))"""
                     ).status is PlanStatus.OK


TIGHT = """(define-control-program main (robot-1 plant-1 plant-2 plant-3)
  (with-temporal-constraint (simple-temporal :lower-bound 0 :upper-bound {deadline})
    (parallel (:slack t)
      (move-and-water robot-1 plant-1)
      (move-and-water robot-1 plant-2)
      (move-and-water robot-1 plant-3))))"""


def test_a_deadline_that_serialised_activities_miss_is_relaxed_by_the_planner():
    # The STN of the sketch is consistent (the waters may overlap); the waters need the robot at
    # three places, one at a time, so 5 s is too short: 3 waters of 2 s, each brought by a move
    # whose two writes are an instant apart, each later move an instant after the watering
    # before it.
    result = plan_text(TIGHT.format(deadline=5))
    assert result.status is PlanStatus.INFEASIBLE
    conflict = result.conflict
    assert conflict.explanation == (
        "3 waters need (location robot-1) at 3 different values, one at a time: at least "
        "6.005 s of work in a 5 s window (from 0 s to 5 s after the start; short by 1.005 s)")
    relaxation = conflict.relaxation
    # Re-planning finds 6.005 s, what the same three calls need in sequence (the thesis mission):
    # no move starts while another is in transit (its start requires the robot at a place), so
    # each move costs its two writes an instant apart, and each later move starts strictly after
    # the watering before it.
    assert (relaxation.source, relaxation.bound, relaxation.old, relaxation.new) == (
        "main.rmpl:2", "<= 5", 5, Fraction("6.005"))
    assert relaxation.text == "raise the upper bound of main (main.rmpl:2) from 5 to 6.005"
    assert result.learned[0] is conflict
    # The smallest: at the relaxed bound the mission plans, a millisecond less it does not.
    assert plan_text(TIGHT.format(deadline=6.005)).status is PlanStatus.OK
    assert plan_text(TIGHT.format(deadline=6.004)).status is PlanStatus.INFEASIBLE
    sequential = thesis((THESIS / "listing-3.5.rmpl").read_text().replace(":upper-bound 100",
                                                                          ":upper-bound 5"))
    assert sequential.conflict.relaxation.new == relaxation.new


def test_relaxation_search_has_a_budget():
    result = plan(expand(build_domain([parse_file(OFFICE), parse(STATE, "state.rmpl"),
                                       parse(TIGHT.format(deadline=5), "main.rmpl")])),
                  relax_attempts=0)
    assert result.status is PlanStatus.INFEASIBLE
    assert result.conflict.relaxation is None
    assert result.conflict.explanation.endswith(
        "(the search for a relaxation ran out of attempts)")


@given(st.integers(1, 10**12), st.integers(1, 10**9), st.one_of(st.none(), st.integers(1, 10**13)))
def test_loosening_search_finds_the_least_tick_exactly(threshold, guess, limit):
    probes = []

    def feasible(delta):
        probes.append(delta)
        return delta >= threshold

    found = smallest_loosening(feasible, guess, limit)
    if limit is not None and limit < threshold:
        assert found is None
    else:
        assert found == threshold
    assert 0 not in probes and (limit is None or max(probes) <= limit)


# ------------------------------------------------------------------ the garbage collector

PARALLEL_WATERING = """(define-control-program main (robot-1 plant-1 plant-2 plant-3)
  (parallel (move-and-water robot-1 plant-1) (move-and-water robot-1 plant-2)
            (move-and-water robot-1 plant-3)))"""


def office_tpn():
    return expand(build_domain([parse_file(OFFICE), parse(STATE, "state.rmpl"),
                                parse(PARALLEL_WATERING, "main.rmpl")]))


def test_a_plan_frees_what_it_makes():
    tpn = office_tpn()
    gc.collect()
    assert plan(tpn).status is PlanStatus.OK
    # No reference cycle left behind: reference counting freed the candidates already.
    assert gc.collect() == 0

"""The office domain: one thing at a time (a move takes the robot off its place when it starts,
and starts only from a place)."""

from __future__ import annotations

import itertools
import math
from fractions import Fraction

import pytest

from grammar.parse import parse
from engine.scene import worlds
from engine.planning.domain import build_domain
from engine.planning import planner
from engine.planning.labels import Timebase
from engine.planning.planner import plan
from engine.planning.kinds import PlanStatus
from engine.planning.resource import unary_overload
from engine.planning.support import Candidate
from engine.planning.tpn import expand
from engine.planning.validate import validate

NOT_IN_TRANSIT = "(requires (at :start (not (= (location robot) 0))))"


def _parallel_waterings(count: int, move: float | None = None, water: float | None = None,
                        domain: str | None = None, deadline: str = "1000"):
    """``count`` move-and-water branches of one robot in a parallel with slack within
    ``deadline`` (moves and waters of fixed durations when given); the TPN and its plan."""
    tpn = _parallel_tpn(count, move, water, domain, deadline)
    return tpn, plan(tpn)


def _parallel_tpn(count: int, move: float | None = None, water: float | None = None,
                  domain: str | None = None, deadline: str = "1000"):
    text = worlds.domain_path().read_text() if domain is None else domain
    if move is not None:
        text = text.replace(":lower-bound 0 :upper-bound 3600", f":lower-bound {move} "
                            f":upper-bound {move}")
    if water is not None:
        text = text.replace(":lower-bound 2 :upper-bound 5", f":lower-bound {water} "
                            f":upper-bound {water}")
    objects = " ".join(f"(plant-{i} (make-instance 'plant :location {i + 1}))"
                       for i in range(count))
    calls = " ".join(f"(move-and-water robot1 plant-{i})" for i in range(count))
    problem = parse(f"(define-initial-state start () (:objects {objects} (robot1 (make-instance "
                    f"'robot :id 1 :location 100)))) (define-control-program main () "
                    f"(with-temporal-constraint (simple-temporal :lower-bound 0 :upper-bound "
                    f"{deadline}) (parallel (:slack t) {calls})))", "main.rmpl")
    return expand(build_domain([parse(text, "domain.rmpl"), problem]))


def _largest_gaps(qsp) -> dict[tuple[int, int], Fraction | float]:
    """``d[a, b]``: the largest ``t_b - t_a`` the QSP's constraints allow (Floyd-Warshall over
    its constraints, exact; written here, apart from the planner and the validator)."""
    events = [e.id for e in qsp.events]
    d = {(a, b): Fraction(0) if a == b else math.inf for a in events for b in events}
    for c in qsp.constraints:
        d[c.source_event, c.target_event] = min(d[c.source_event, c.target_event],
                                                Fraction(c.ub) if c.ub != math.inf else math.inf)
        d[c.target_event, c.source_event] = min(d[c.target_event, c.source_event],
                                                -Fraction(c.lb))
    for k in events:
        for a in events:
            if d[a, k] == math.inf:
                continue
            for b in events:
                if d[a, k] + d[k, b] < d[a, b]:
                    d[a, b] = d[a, k] + d[k, b]
    return d


def _overlapping(qsp) -> list[tuple[str, str]]:
    """Pairs of the robot's activities that some schedule of the QSP lets overlap: neither
    ends, in every schedule, no later than the other starts."""
    d = _largest_gaps(qsp)
    found = []
    for a, b in itertools.combinations(qsp.episodes, 2):
        # a before b in every schedule: the largest t(a.end) - t(b.start) is at most 0.
        if not (d[b.start, a.end] <= 0 or d[a.start, b.end] <= 0):
            found.append((f"{a.activity} {a.args[1]}", f"{b.activity} {b.args[1]}"))
    return found


def test_no_schedule_of_three_parallel_branches_lets_one_robot_do_two_things():
    tpn, result = _parallel_waterings(3)
    assert result.status is PlanStatus.OK
    assert validate(tpn, result.qsp) == []
    assert _overlapping(result.qsp) == []
    # The earliest schedule, directly: one activity after the other.
    at = {e.id: e.earliest for e in result.qsp.events}
    spans = sorted((at[e.start], at[e.end]) for e in result.qsp.episodes)
    for (_, end), (start, _) in zip(spans, spans[1:]):
        assert start >= end


def test_without_the_start_requirement_a_move_may_start_while_another_is_in_transit():
    # The in-transit value alone does not make one robot's moves exclusive: a second move may
    # start while the first is driving, so 3 waterings fit in 6.003 s, where one after the other
    # they need 6.005 s (3 x 2 s, each move's two writes an instant apart, each later move an
    # instant after the watering before it), and the plan lets activities overlap.
    text = worlds.domain_path().read_text()
    assert NOT_IN_TRANSIT in text
    tpn, result = _parallel_waterings(3, domain=text.replace(NOT_IN_TRANSIT, ""),
                                      deadline="6.003")
    assert result.status is PlanStatus.OK and validate(tpn, result.qsp) == []
    assert _overlapping(result.qsp)
    assert _parallel_waterings(3, deadline="6.003")[1].status is PlanStatus.INFEASIBLE
    tpn, result = _parallel_waterings(3, deadline="6.005")
    assert result.status is PlanStatus.OK and validate(tpn, result.qsp) == []
    assert _overlapping(result.qsp) == []


def test_no_plan_lets_the_robot_drive_while_it_waters():
    _, result = _parallel_waterings(6, move=1, water=2)
    assert result.status is PlanStatus.OK
    assert _overlapping(result.qsp) == []
    at = {e.id: e.earliest for e in result.qsp.events}
    # 18 s, not 13 s; each later move strictly (1 ms) after the watering before it.
    assert max(at.values()) == pytest.approx(6 * (1 + 2) + 5 * 0.001)


def test_a_robot_in_transit_at_the_start_cannot_move():
    text = worlds.domain_path().read_text()
    problem = parse("(define-initial-state start () (:objects (plant-1 (make-instance 'plant "
                    ":location 1)) (robot1 (make-instance 'robot :id 1 :location 0)))) "
                    "(define-control-program main () (move-and-water robot1 plant-1))",
                    "main.rmpl")
    result = plan(expand(build_domain([parse(text, "domain.rmpl"), problem])))
    assert result.status is PlanStatus.INFEASIBLE
    line = next(n for n, row in enumerate(text.splitlines(), 1) if NOT_IN_TRANSIT in row)
    assert f"domain.rmpl:{line}" in {item.source for item in result.conflict.items}


def _bound(count: int, move: float | None, water: float | None) -> Fraction:
    """The least makespan the unary-resource bound allows: its work when every branch must
    fit in the length of one (the whole mission is then the only window)."""
    tpn = _parallel_tpn(count, move, water, deadline=str((move or 0) + (water or 2)))
    timebase = Timebase.of(tpn)
    overload = unary_overload(Candidate(tpn, frozenset(), timebase, 1000))
    assert overload is not None and overload.start == 0
    assert len(overload.claims) == count
    return timebase.seconds(overload.work)


def _text(seconds: Fraction) -> str:
    return str(float(seconds)) if seconds.denominator > 1 else str(seconds.numerator)


@pytest.mark.parametrize("count, move, water", [(2, None, None), (3, None, None),
                                                (4, None, None), (3, 1, 2), (2, 0.5, 3)])
def test_the_unary_bound_is_the_least_makespan(count, move, water, monkeypatch):
    bound = _bound(count, move, water)
    # From the semantics: the waterings one after the other, each move its lower bound (at
    # least an INSTANT: its two writes differ) and each later move an INSTANT after the
    # watering before it.
    instant = Fraction(1, 1000)
    lasts = Fraction(str(water or 2)), max(Fraction(str(move or 0)), instant)
    assert bound == count * sum(lasts) + (count - 1) * instant
    # The oracle: the planner's complete ordering search without the bound.
    monkeypatch.setattr(planner, "unary_overload", lambda candidate: None)
    tpn, result = _parallel_waterings(count, move, water, deadline=_text(bound))
    assert result.status is PlanStatus.OK and validate(tpn, result.qsp) == []
    assert _parallel_waterings(count, move, water, deadline=_text(bound - instant))[1].status \
        is PlanStatus.INFEASIBLE


def test_a_deadline_short_of_the_bound_is_relaxed_to_it_at_once():
    bound = _bound(6, None, None)
    tpn, result = _parallel_waterings(6, deadline="11")
    assert result.status is PlanStatus.INFEASIBLE and result.candidates == 1
    assert "6 waters need (location robot1) at 6 different values" in result.conflict.explanation
    assert f"at least {_text(bound)} s of work" in result.conflict.explanation
    assert result.conflict.relaxation.new == bound
    tpn, relaxed = _parallel_waterings(6, deadline=_text(bound))
    assert relaxed.status is PlanStatus.OK and validate(tpn, relaxed.qsp) == []


def test_without_the_start_requirement_moves_are_not_counted_in_the_bound():
    # A move may then start while another is in transit: counting the moves would not be
    # admissible (three waterings fit in 6.003 s).
    text = worlds.domain_path().read_text().replace(NOT_IN_TRANSIT, "")
    tpn = _parallel_tpn(3, domain=text, deadline="2")
    overload = unary_overload(Candidate(tpn, frozenset(), Timebase.of(tpn), 1000))
    assert Timebase.of(tpn).seconds(overload.work) == Fraction(6002, 1000)

"""The office domain: one thing at a time (a move takes the robot off its place when it starts)."""

from __future__ import annotations

import pytest

from grammar.parse import parse
from engine import worlds
from engine.domain import build_domain
from engine.planner import plan
from engine.qsp import PlanStatus
from engine.tpn import expand


def _parallel_waterings(count: int, move: float, water: float):
    text = worlds.domain_path().read_text()
    text = text.replace(":lower-bound 0 :upper-bound 3600", f":lower-bound {move} "
                        f":upper-bound {move}")
    text = text.replace(":lower-bound 2 :upper-bound 5", f":lower-bound {water} "
                        f":upper-bound {water}")
    objects = " ".join(f"(plant-{i} (make-instance 'plant :location {i + 1}))"
                       for i in range(count))
    calls = " ".join(f"(move-and-water robot1 plant-{i})" for i in range(count))
    problem = parse(f"(define-initial-state start () (:objects {objects} (robot1 (make-instance "
                    f"'robot :id 1 :location 100)))) (define-control-program main () "
                    f"(with-temporal-constraint (simple-temporal :lower-bound 0 :upper-bound "
                    f"1000) (parallel (:slack t) {calls})))", "main.rmpl")
    return plan(expand(build_domain([parse(text, "domain.rmpl"), problem])))


def test_no_plan_lets_the_robot_drive_while_it_waters():
    result = _parallel_waterings(6, move=1, water=2)
    assert result.status is PlanStatus.OK
    at = {e.id: e.earliest for e in result.qsp.events}
    spans = sorted((at[e.start], at[e.end], e.activity) for e in result.qsp.episodes)
    for (_, end, _), (start, _, _) in zip(spans, spans[1:]):
        assert start >= end - 1e-9   # each activity starts once the one before has ended
    # 18 s, not 13 s; each later move strictly (1 ms) after the watering before it.
    assert max(at.values()) == pytest.approx(6 * (1 + 2) + 5 * 0.001)

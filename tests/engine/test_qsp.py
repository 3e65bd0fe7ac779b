"""The QSP and Conflict JSON shapes other tools rely on (docs/formats.md)."""

from __future__ import annotations

import json
from pathlib import Path

from engine.planning.domain import build_domain
from engine.planning.planner import plan
from engine.planning.kinds import PlanStatus
from engine.planning.tpn import expand
from grammar.parse import parse, parse_file

REPOSITORY = Path(__file__).resolve().parents[2]
OFFICE = REPOSITORY / "engine" / "scene" / "worlds" / "office" / "domain.rmpl"
THESIS = REPOSITORY / "tests" / "fixtures" / "thesis" / "corrected"


def line_of(path: Path, text: str) -> int:
    """The first line of ``path`` that contains ``text`` (1-based)."""
    return next(number for number, line in enumerate(path.read_text().splitlines(), 1)
                if text in line)


def thesis(upper: int = 100):
    text = (THESIS / "listing-3.5.rmpl").read_text().replace(":upper-bound 100",
                                                               f":upper-bound {upper}")
    return plan(expand(build_domain([parse_file(OFFICE), parse_file(THESIS / "listing-3.4.rmpl"),
                                     parse(text, "main.rmpl")])))


def test_plan_json_has_the_documented_keys():
    data = json.loads(json.dumps(thesis().to_json()))
    assert data["status"] == "ok"
    assert {"id", "earliest", "latest"} <= set(data["events"][0])
    episode = data["episodes"][0]
    assert {"id", "activity", "args", "start", "end", "lb", "ub", "contingent", "source"} <= \
        set(episode)
    assert episode["activity"] == "move" and episode["args"] == ["robot-1", 8070450532247991688]
    assert episode["source"] == f"{OFFICE}:{line_of(OFFICE, '(move robot (location plant))')}"
    assert episode["contingent"] is False
    kinds = {c["kind"] for c in data["constraints"]}
    assert {"program", "episode", "sequence", "causal-link"} <= kinds
    slack = next(c for c in data["constraints"] if c["kind"] == "sequence")
    assert slack["ub"] is None and slack["lb"] == 0
    program = next(c for c in data["constraints"] if c["kind"] == "program")
    assert (program["from"], program["to"], program["lb"], program["ub"]) == ("e0", "e11", 5, 100)
    assert data["causal_links"][0] == {
        "producer": "ep0", "consumer": "ep1",
        "condition": "(over :all (= (location robot-1) (location plant-1)))"}
    assert data["choices"] == []
    assert data["dispatchable"]["edges"]
    assert "NaN" not in json.dumps(data) and "Infinity" not in json.dumps(data)


def test_infeasible_json_has_conflict_and_relaxation():
    result = thesis(upper=5)
    assert result.status is PlanStatus.INFEASIBLE
    data = json.loads(json.dumps(result.to_json()))
    assert data["status"] == "infeasible"
    assert {"source", "bound", "text"} <= set(data["conflict"][0])
    # 6 s of watering, each move's two writes an instant apart, and each later move strictly
    # after the watering before it: 6.005 s.
    assert data["relaxation"]["new"] == 6.005 and data["relaxation"]["source"] == "main.rmpl:2"
    assert "6 s" in data["explanation"]


def test_contingent_episodes_are_flagged():
    result = plan(expand(build_domain([parse(
        "(define-control-program wait () (declare (primitive) (duration (simple :lower-bound 1 "
        ":upper-bound 3) :contingent t)))\n(define-control-program main () (wait))", "w.rmpl")])))
    (episode,) = result.to_json()["episodes"]
    assert episode["contingent"] is True and (episode["lb"], episode["ub"]) == (1, 3)


def test_contingent_plans_report_controllability():
    text = """(define-control-program wait () (declare (primitive) (duration (simple :lower-bound 1
  :upper-bound 10) :contingent t)))
(define-control-program go () (declare (primitive) (duration (simple :lower-bound 1 :upper-bound 2))))
(define-control-program main () (sequence (:slack nil) (wait) (go)))"""
    tight = plan(expand(build_domain([parse(text, "w.rmpl")]))).to_json()
    # The go must start the instant the wait ends: reactive dispatch manages, a fixed schedule not.
    assert (tight["strongly_controllable"], tight["dynamically_controllable"]) == (False, True)
    plain = thesis().to_json()
    assert plain["strongly_controllable"] is None and plain["dynamically_controllable"] is None

"""Issue 18, section 4: bounds stay exact from the text to every verdict, and every requirement
has a causal link. Each oracle is derived by hand (or by the game oracle of dc_oracle on a
network small enough for it), never by the planner or the STNU code under test."""

from __future__ import annotations

import json
from fractions import Fraction

from engine.planning.domain import build_domain
from engine.planning.networks import analyse, read_network
from engine.planning.planner import Control, plan
from engine.planning.qsp import PlanStatus
from engine.planning.stnu import ContingentLink, RequirementLink
from engine.planning.tpn import expand
from engine.planning.validate import validate
from grammar.parse import parse
from tests.engine.dc_oracle import game_controllable

BIG = 2 ** 53

# A contingent wait of [lb, lb + 1] and, in parallel, a free activity whose end must come exactly
# 1 s before the wait's end (both branches end at the join, no slack).
ONE_BEFORE_THE_END = """(define-control-program wait () (declare (primitive)
  (duration (simple :lower-bound {lb} :upper-bound {ub}) :contingent t)))
(define-control-program free () (declare (primitive)
  (duration (simple :lower-bound 0 :upper-bound {ub}))))
(define-control-program main () (parallel (:slack nil) (wait)
  (sequence (:slack nil) (free) (delay (simple :lower-bound 1 :upper-bound 1)))))
"""


def _plan(text: str, **options):
    tpn = expand(build_domain([parse(text, "main.rmpl")]))
    return tpn, plan(tpn, **options)


def test_the_small_contingent_case_is_neither_strongly_nor_dynamically_controllable():
    # The oracle's game on the same shape with [2, 3]: the free end is executed before the wait's
    # end is seen, and must be exactly 1 s before it; the wait may end at 2 or at 3.
    wait, requirement = ContingentLink(0, 1, 2, 3), RequirementLink(2, 1, 1, 1)
    assert not game_controllable(3, [requirement, RequirementLink(0, 2, 0, 3)], [wait])
    assert game_controllable(3, [requirement, RequirementLink(0, 2, 0, 3)],
                             [ContingentLink(0, 1, 3, 3)])


def test_a_contingent_bound_beyond_a_float_is_not_rounded():
    # By hand: the wait ends at 2**53 or 2**53 + 1 (a float holds only the first), so no
    # schedule fixed in advance (strong) or chosen as the outcome is observed (dynamic: the
    # free end comes first) puts the free end exactly 1 s before it.
    text = ONE_BEFORE_THE_END.format(lb=BIG, ub=BIG + 1)
    for control in (Control.DYNAMIC, Control.STRONG):
        assert _plan(text, controllability=control)[1].status is PlanStatus.INFEASIBLE
    tpn, consistent = _plan(text, controllability=Control.CONSISTENT)
    assert consistent.status is PlanStatus.OK
    assert consistent.qsp.strongly_controllable is False
    assert consistent.qsp.dynamically_controllable is False
    # With no uncertainty at all (the same bound twice) the plan is controllable.
    rigid = ONE_BEFORE_THE_END.format(lb=BIG + 1, ub=BIG + 1)
    assert _plan(rigid)[1].status is PlanStatus.OK


def test_a_network_file_with_a_contingent_bound_beyond_a_float_is_not_controllable(tmp_path):
    # The same network as a HEATlab STNU file: wait = [2**53, 2**53 + 1] contingent, the free
    # event exactly 1 s before the wait's end.
    document = {"nodes": [{"node_id": n} for n in ("start", "end", "free")],
                "constraints": [
                    {"first_node": "start", "second_node": "end", "type": "stcu",
                     "min_duration": BIG, "max_duration": BIG + 1},
                    {"first_node": "free", "second_node": "end", "type": "stc",
                     "min_duration": 1, "max_duration": 1}]}
    path = tmp_path / "big.json"
    path.write_text(json.dumps(document))
    network = read_network(path)
    assert network.links[0].ub - network.links[0].lb == 1
    report = analyse(network)
    assert report.consistent
    assert not report.strongly_controllable and not report.dynamically_controllable


def _three_steps(deadline: str) -> str:
    calls = " ".join("(delay (simple :lower-bound 0.1 :upper-bound 0.1))" for _ in range(3))
    return (f"(define-control-program main () (with-temporal-constraint (simple-temporal "
            f":upper-bound {deadline}) (sequence (:slack nil) {calls})))")


def test_a_deadline_is_the_decimal_written_not_the_nearest_float():
    # 0.29999999999999999 reads as the float 0.3, but as written it is 1e-17 s short of the
    # three 0.1 s steps (3/10 s by hand).
    assert float("0.29999999999999999") == 0.3
    _, result = _plan(_three_steps("0.29999999999999999"))
    assert result.status is PlanStatus.INFEASIBLE
    assert "0.29999999999999999" in result.conflict.explanation
    assert result.conflict.relaxation.new == Fraction(3, 10)
    tpn, met = _plan(_three_steps("0.3"))
    assert met.status is PlanStatus.OK and validate(tpn, met.qsp) == []
    _, beyond = _plan(_three_steps("0.30000000000000001"))
    assert beyond.status is PlanStatus.OK


def test_a_deadline_of_thousands_of_digits_is_read_and_explained_exactly():
    # Python refuses int() of over 4,300 digits; a bound that long is still a number as written.
    short = "0." + "0" * 4999 + "1"          # 1e-5000 s: far too short for three 0.1 s steps
    _, result = _plan(_three_steps(short))
    assert result.status is PlanStatus.INFEASIBLE
    assert f"main allows at most {short} s" in result.conflict.explanation   # every digit
    tpn, met = _plan(_three_steps("0.3" + "0" * 5000))
    assert met.status is PlanStatus.OK and validate(tpn, met.qsp) == []


def test_a_network_file_reads_its_numbers_as_written(tmp_path):
    # Three 0.1 s links in a chain and a deadline 1e-17 s short of their sum, in a CCTP file
    # and in a JSON one: inconsistent by hand (3/10 > 0.29999999999999999).
    def constraint(i, start, end, lb, ub):
        return (f"<CONSTRAINT><ID>c{i}</ID><START>{start}</START><END>{end}</END>"
                f"<LOWERBOUND>{lb}</LOWERBOUND><UPPERBOUND>{ub}</UPPERBOUND></CONSTRAINT>")
    chain = [constraint(i, f"e{i}", f"e{i + 1}", "0.1", "0.1") for i in range(3)]
    for deadline, consistent in (("0.29999999999999999", False), ("0.3", True)):
        path = tmp_path / "steps.cctp"
        path.write_text("<CCTP>" + "".join(chain)
                        + constraint(3, "e0", "e3", "0", deadline) + "</CCTP>")
        assert analyse(read_network(path)).consistent is consistent
        document = {"nodes": [{"node_id": f"e{i}"} for i in range(4)], "constraints": [
            {"first_node": f"e{i}", "second_node": f"e{i + 1}", "min_duration": 0.1,
             "max_duration": 0.1} for i in range(3)]}
        text = json.dumps(document)[:-2] + (', {"first_node": "e0", "second_node": "e3", '
                                            f'"min_duration": 0, "max_duration": {deadline}}}]}}')
        path = tmp_path / "steps.json"
        path.write_text(text)
        assert analyse(read_network(path)).consistent is consistent


def test_a_requirement_the_initial_state_supports_has_its_causal_link():
    # Nothing writes (colour a): the initial :red supports the look's requirement, and the QSP
    # says so with a link from the initial state, as qsp.json does.
    text = """(defclass thing () ((colour :initarg :colour :accessor colour
                                      :type (member :red :blue))))
(define-initial-state s () (:objects (a (make-instance 'thing :colour :red))))
(define-control-program look (o) (declare (primitive)
  (requires (over :all (= (colour o) :red))) (duration (simple :lower-bound 1 :upper-bound 1))))
(define-control-program main () (sequence (look a) (look a)))
"""
    tpn, result = _plan(text)
    assert result.status is PlanStatus.OK
    looks = [e.id for e in result.qsp.episodes if e.activity == "look"]
    assert len(looks) == 2
    links = result.qsp.causal_links
    assert sorted(link.consumer for link in links) == sorted(looks)
    assert all(link.producer is None for link in links)
    document = result.qsp.to_json()
    assert [link["producer"] for link in document["causal_links"]] == ["initial", "initial"]
    assert validate(tpn, result.qsp) == []


FOUR_WATERS = """(define-control-program water () (declare (primitive)
  (duration (simple :lower-bound {water} :upper-bound 10))))
(define-control-program main () (with-temporal-constraint (simple-temporal :upper-bound {deadline})
  (sequence (:slack nil) (water) (water) (water) (water))))
"""


def test_the_smallest_relaxation_is_the_least_edit_of_the_text():
    # By hand: 4 x 2 s in 7 s is short by 1 s. Raising the deadline needs 1 s of edit; lowering
    # the one written water bound needs 0.25 s (4 x 1.75 = 7), the least edit of any bound.
    _, result = _plan(FOUR_WATERS.format(water=2, deadline=7))
    assert result.status is PlanStatus.INFEASIBLE
    relaxation = result.conflict.relaxation
    assert (relaxation.old, relaxation.new) == (2, Fraction(7, 4))
    # Acting on the advice: the text edited as it says plans, and a tick less does not.
    tpn, edited = _plan(FOUR_WATERS.format(water="1.75", deadline=7))
    assert edited.status is PlanStatus.OK and validate(tpn, edited.qsp) == []
    assert _plan(FOUR_WATERS.format(water="1.751", deadline=7))[1].status is \
        PlanStatus.INFEASIBLE

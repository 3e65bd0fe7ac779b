"""Dynamic controllability (Morris 2014) against independent oracles: the execution game on tiny
networks, the dense 2005 reductions, plain consistency, textbook cases and the corpus."""

from __future__ import annotations

import csv
import random
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings, target
from hypothesis import strategies as st

from engine.planning.domain import build_domain
from engine.planning.networks import Link, TemporalNetwork, analyse, read_network
from engine.planning.planner import plan
from engine.planning.kinds import PlanStatus
from engine.planning.stn import STN
from engine.planning.stnu import (ContingentLink, ControllabilityGaveUp, RequirementLink,
                         dynamically_controllable)
from engine.planning.tpn import expand
from grammar.parse import parse

sys.path.insert(0, str(Path(__file__).parent))
from dc_oracle import dense_controllable, game_controllable  # noqa: E402


@st.composite
def stnus(draw, min_lb: int = 1, max_contingents: int = 2, open_bounds: bool = False):
    """Up to 6 events, up to ``max_contingents`` contingent links (chains and shared starts
    allowed, no cycles), integer bounds."""
    n = draw(st.integers(2, 6))
    count = draw(st.integers(0, min(max_contingents, n - 1)))
    ends = draw(st.permutations(range(n)))[:count]
    contingents = []
    for i, end in enumerate(ends):
        # A start among the events that are not contingent ends further down the chain: only
        # ends drawn earlier may start a later link, so no chain closes on itself.
        starts = [e for e in range(n) if e not in ends[i:]]
        start = draw(st.sampled_from(starts))
        lb = draw(st.integers(min_lb, 4))
        contingents.append(ContingentLink(start, end, lb, lb + draw(st.integers(0, 4)), f"c{i}"))
    requirements = []
    for i in range(draw(st.integers(0, 6))):
        a, b = draw(st.sampled_from([(a, b) for a in range(n) for b in range(n) if a != b]))
        lo = draw(st.integers(-3, 6))
        hi = lo + draw(st.integers(0, 6))
        if open_bounds:
            lo = draw(st.sampled_from([lo, None]))
            hi = draw(st.sampled_from([hi, None]))
        requirements.append(RequirementLink(a, b, lo, hi, f"r{i}"))
    return n, requirements, contingents


@settings(max_examples=300, deadline=None)
@given(stnus())
def test_the_verdict_is_the_execution_games(case):
    n, requirements, contingents = case
    expected = game_controllable(n, requirements, contingents)
    assert dynamically_controllable(n, requirements, contingents).controllable == expected


@settings(max_examples=200, deadline=None)
@given(stnus(min_lb=0, max_contingents=3, open_bounds=True))
def test_the_verdict_is_the_dense_reductions(case):
    n, requirements, contingents = case
    expected = dense_controllable(n, requirements, contingents)
    assert dynamically_controllable(n, requirements, contingents).controllable == expected


@settings(max_examples=150, deadline=None)
@given(stnus(max_contingents=0, open_bounds=True))
def test_without_contingent_links_it_is_consistency(case):
    n, requirements, _ = case
    stn = STN(n)
    for r in requirements:
        stn.add_interval(r.start, r.end, r.lb, r.ub)
    verdict = dynamically_controllable(n, requirements, [])
    assert verdict.controllable == stn.is_consistent()
    if not verdict.controllable:
        assert verdict.reason.startswith("the links are inconsistent")


def _random_network(rng: random.Random):
    """8 to 20 events, up to a third of them contingent ends (chains and shared starts), and
    as many requirements as events, some open on one side."""
    n = rng.randint(8, 20)
    ends = rng.sample(range(1, n), rng.randint(1, n // 3))
    contingents = []
    for i, end in enumerate(ends):
        start = rng.choice([e for e in range(n) if e not in ends[i:]])
        lb = rng.randint(0, 5)
        contingents.append(ContingentLink(start, end, lb, lb + rng.randint(0, 8), f"c{i}"))
    requirements = []
    for i in range(rng.randint(n // 3, n)):
        a, b = rng.sample(range(n), 2)
        lo = rng.randint(-5, 8)
        hi = lo + rng.randint(0, 12)
        requirements.append(RequirementLink(a, b, lo if rng.random() < 0.6 else None,
                                            hi if rng.random() < 0.8 else None, f"r{i}"))
    return n, requirements, contingents


def test_medium_networks_match_the_dense_reductions():
    """Larger than the game can play: nested waits, several rounds of reductions."""
    rng = random.Random(2014)
    verdicts = []
    for _ in range(150):
        n, requirements, contingents = _random_network(rng)
        verdict = dynamically_controllable(n, requirements, contingents).controllable
        assert verdict == dense_controllable(n, requirements, contingents)
        verdicts.append(verdict)
    assert 30 < sum(verdicts) < 120  # both answers are exercised


def _restricted(requirements, contingents, labels):
    return ([r for r in requirements if r.label in labels],
            [c for c in contingents if c.label in labels])


@settings(max_examples=120, deadline=None)
@given(stnus())
def test_a_failure_names_the_links_of_an_uncontrollable_part(case):
    """The links a failure names are a part of the network that is not controllable on its own,
    and when the requirements are consistent the named cause is a contingent link."""
    n, requirements, contingents = case
    verdict = dynamically_controllable(n, requirements, contingents)
    if verdict.controllable:
        return
    part = _restricted(requirements, contingents, set(verdict.labels))
    assert not game_controllable(n, *part)
    plain = STN(n)
    for link in [*requirements, *contingents]:
        plain.add_interval(link.start, link.end, link.lb, link.ub)
    if plain.is_consistent():
        cause = verdict.labels[0]
        assert cause in {c.label for c in contingents}
        assert verdict.reason.startswith(str(cause))


# ------------------------------------------------------------------ rounds


def _two_round_gadget(rng: random.Random):
    """Six events shaped to need a second round of propagations: link c1's propagation
    derives an edge into its start A1 that gives link c0's lower-case search (from C0, through
    A1) a new negative path, whose reduction the propagations must then see. C0 -> C1 in
    [p, p + q], X -> C1 in [s, s + t], X -> Z at most u, Z not before C1, the events numbered
    at random, plus up to two random requirements."""
    a0, c0, a1, c1, x, z = rng.sample(range(6), 6)
    l0, l1 = rng.randint(1, 3), rng.randint(1, 3)
    contingents = [ContingentLink(a0, c0, l0, l0 + rng.randint(0, 3), "c0"),
                   ContingentLink(a1, c1, l1, l1 + rng.randint(0, 3), "c1")]
    p, s = rng.randint(1, 5), rng.randint(1, 6)
    requirements = [RequirementLink(c0, c1, p, p + rng.randint(0, 4), "r0"),
                    RequirementLink(x, c1, s, s + rng.randint(0, 6), "r1"),
                    RequirementLink(x, z, None, rng.randint(4, 12), "r2"),
                    RequirementLink(c1, z, 0, None, "r3")]
    for i in range(rng.randint(0, 2)):
        a, b = rng.sample(range(6), 2)
        lo = rng.randint(-3, 6)
        requirements.append(RequirementLink(a, b, rng.choice([lo, None]), lo + rng.randint(0, 6),
                                            f"e{i}"))
    return 6, requirements, contingents


@settings(max_examples=300, deadline=None)
@given(st.randoms(use_true_random=False))
def test_networks_built_to_need_two_rounds_get_the_games_verdict(rng):
    n, requirements, contingents = _two_round_gadget(rng)
    verdict = dynamically_controllable(n, requirements, contingents)
    target(float(verdict.rounds))  # steer the search towards the networks of several rounds
    assert verdict.controllable == game_controllable(n, requirements, contingents)


def _two_round_networks(count: int):
    """The first ``count`` gadgets of a fixed seed that take two rounds of propagations."""
    found, rng = [], random.Random(2)
    while len(found) < count:
        case = _two_round_gadget(rng)
        if dynamically_controllable(*case).rounds >= 2:
            found.append(case)
    return found


def test_every_second_round_is_needed_and_right():
    """On 40 networks that take two rounds, the verdict is the game's (both answers occur),
    and a check capped at one round gives up instead of answering."""
    verdicts = []
    for n, requirements, contingents in _two_round_networks(40):
        verdict = dynamically_controllable(n, requirements, contingents)
        assert verdict.controllable == game_controllable(n, requirements, contingents)
        verdicts.append(verdict.controllable)
        with pytest.raises(ControllabilityGaveUp, match="undecided after 1 round"):
            dynamically_controllable(n, requirements, contingents, max_rounds=1)
        assert dynamically_controllable(n, requirements, contingents,
                                        max_rounds=2).verdict is verdict.verdict
    assert 0 < sum(verdicts) < len(verdicts)


def test_one_round_suffices_without_reductions_feeding_back():
    n, requirements, contingents = _chain(20, 40)
    verdict = dynamically_controllable(n, requirements, contingents, max_rounds=1)
    assert verdict.controllable and verdict.rounds == 1


# ------------------------------------------------------------------ textbook cases

A, B, C = 0, 1, 2


@pytest.mark.parametrize("requirement, deadline, controllable", [
    # Follow: B comes within 1 after C: wait for C.
    (RequirementLink(C, B, 0, 1, "follow"), None, True),
    # Instantaneous reaction: B at the very instant C is observed.
    (RequirementLink(C, B, 0, 0, "with"), None, True),
    # Precede: B 1 to 2 before C, which comes at 2..5: B must be fixed before C is seen.
    (RequirementLink(B, C, 1, 2, "precede"), None, False),
    # Unordered: B at most 2 before and at most 1 after C, by 4: wait until 3 or C.
    (RequirementLink(B, C, -1, 2, "unordered"), 4, True),
    # At most 1 before C and not after it: B when C is seen...
    (RequirementLink(B, C, 0, 1, "near"), None, True),
    # ... but not by 3: if C comes at 5, B at 3 is too early and any later too late.
    (RequirementLink(B, C, 0, 1, "near"), 3, False),
])
def test_the_triangle_cases(requirement, deadline, controllable):
    """Morris, Muscettola and Vidal's triangle A =[2, 5]=> C with a free B after A."""
    contingent = [ContingentLink(A, C, 2, 5, "c")]
    requirements = [requirement, RequirementLink(A, B, 0, deadline, "by")]
    verdict = dynamically_controllable(3, requirements, contingent)
    assert verdict.controllable is controllable
    assert game_controllable(3, requirements, contingent) is controllable
    if not controllable:
        assert verdict.labels[0] == "c" and requirement.label in verdict.labels


def test_a_chain_of_contingent_links_meets_a_deadline_only_if_the_worst_case_does():
    chain = [ContingentLink(0, 1, 1, 2, "first"), ContingentLink(1, 2, 1, 2, "second")]
    assert dynamically_controllable(3, [RequirementLink(0, 2, 0, 4, "by 4")], chain).controllable
    verdict = dynamically_controllable(3, [RequirementLink(0, 2, 0, 3, "by 3")], chain)
    assert not verdict.controllable and "by 3" in verdict.reason
    assert {"first", "second"} <= set(verdict.labels)


def test_decimal_bounds_are_exact():
    # C = A + [1, 1.1], B exactly 2.2 after C, and B by 3.3: tight when C comes at 1.1.
    contingent = [ContingentLink(A, C, 1, 1.1, "c")]
    tight = [RequirementLink(C, B, 2.2, 2.2, "gap"), RequirementLink(A, B, 0, 3.3, "by")]
    assert dynamically_controllable(3, tight, contingent).controllable
    tighter = [RequirementLink(C, B, 2.2, 2.2, "gap"), RequirementLink(A, B, 0, 3.29, "by")]
    assert not dynamically_controllable(3, tighter, contingent).controllable


def _chain(steps: int, deadline: float):
    """``steps`` contingent drives of [1, 2], each followed by a free start within [0, 3] after
    the drive ends, all under ``deadline``: 2 * steps + 1 events."""
    contingents, requirements = [], []
    for i in range(steps):
        start, end, going = 2 * i, 2 * i + 1, 2 * i + 2
        contingents.append(ContingentLink(start, end, 1, 2, f"drive {i}"))
        requirements.append(RequirementLink(end, going, 0, 3, f"go {i}"))
    requirements.append(RequirementLink(0, 2 * steps, 0, deadline, "deadline"))
    return 2 * steps + 1, requirements, contingents


def test_networks_beyond_two_hundred_events_are_decided():
    n, requirements, contingents = _chain(300, 600)
    assert dynamically_controllable(n, requirements, contingents).controllable
    n, requirements, contingents = _chain(300, 599)
    verdict = dynamically_controllable(n, requirements, contingents)
    assert not verdict.controllable and "deadline" in verdict.labels


def test_network_reports_decide_large_networks():
    n, requirements, contingents = _chain(150, 299)
    links = tuple([Link(c.start, c.end, c.lb, c.ub, True, c.label) for c in contingents]
                  + [Link(r.start, r.end, r.lb, r.ub, False, r.label) for r in requirements])
    report = analyse(TemporalNetwork("chain", "stnu-json", tuple(f"e{i}" for i in range(n)),
                                     links))
    assert report.consistent and report.dynamically_controllable is False
    assert any("deadline" in reason for reason in report.reasons)


WAITS = """(define-control-program wait () (declare (primitive)
  (duration (simple :lower-bound 20 :upper-bound 40) :contingent t)))
(define-control-program go () (declare (primitive)
  (duration (simple :lower-bound 1 :upper-bound 2))))
"""


@pytest.mark.parametrize("deadline, controllable", [(2460, True), (2459, False)])
def test_plans_beyond_two_hundred_events_get_a_dynamic_verdict(deadline, controllable):
    """60 contingent waits of [20, 40] s, each followed by a go of [1, 2] s: 240 events. The
    worst case needs 60 * 41 s; one second less and nature wins."""
    body = " ".join("(wait) (go)" for _ in range(60))
    text = WAITS + ("(define-control-program main () (with-temporal-constraint "
                    f"(simple-temporal :upper-bound {deadline}) (sequence {body})))")
    result = plan(expand(build_domain([parse(text, "waits.rmpl")])))
    if controllable:
        assert result.status is PlanStatus.OK and result.qsp.dynamically_controllable is True
        assert len(result.qsp.events) >= 240
    else:
        assert result.status is PlanStatus.INFEASIBLE
        explanation = result.conflict.explanation
        assert "not controllable" in explanation
        assert "(wait)" in explanation and "as late as 40" in explanation


# ------------------------------------------------------------------ corpus


def _corpus_networks(corpus):
    folder = corpus / "tpn-bench"
    with open(folder / "SOURCES.tsv", newline="") as handle:
        for row in csv.DictReader(handle, delimiter="\t"):
            sub = "heatlab" if row["repo"].startswith("HEATlab") else "cdru"
            yield read_network(folder / sub / row["path"].rsplit("/", 1)[-1]), row["expected_DC"]


def test_the_corpus_verdicts_are_the_published_and_the_dense_ones(corpus):
    checked = 0
    for network, published in _corpus_networks(corpus):
        contingents = [ContingentLink(link.start, link.end, link.lb, link.ub, link.name)
                       for link in network.links if link.contingent]
        requirements = [RequirementLink(link.start, link.end, link.lb, link.ub, link.name)
                        for link in network.links if not link.contingent]
        n = len(network.events)
        verdict = dynamically_controllable(n, requirements, contingents)
        assert verdict.controllable == dense_controllable(n, requirements, contingents)
        if published != "-":
            assert verdict.controllable == (published == "True"), network.file
            checked += 1
    assert checked == 17

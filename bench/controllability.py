"""Benchmarks of dynamic controllability (engine.planning.stnu) on STNUs built from a seed.

Two shapes: a TPN-shaped plan (blocks of parallel episodes between a fork and a join, a tenth of
them contingent, under a mission deadline) and a denser web where every precedence has a
positive lower bound (long chains of negative edges: the hard case for the propagations).
Timing lives in bench.harness only.
"""

from __future__ import annotations

import random

from bench.harness import Case, register
from engine.planning.stn import STN
from engine.planning.stnu import ContingentLink, RequirementLink, dynamically_controllable

__all__ = ["tpn_shaped_stnu", "web_shaped_stnu"]

Network = tuple[int, list[RequirementLink], list[ContingentLink]]


def tpn_shaped_stnu(events: int, contingent: int, seed: int = 0, short_by: float = 0.0
                    ) -> Network:
    """A TPN-shaped STNU: blocks of one to four parallel episodes ``[lb, lb + 1..20]`` between
    a fork and a join, blocks chained by slack ``[0, 5]`` or ``[0, inf]``, ``contingent`` of
    the episodes contingent, and a deadline on the whole: the worst-case makespan of the
    as-soon-as-possible strategy less ``short_by``. With ``short_by = 0`` that strategy meets
    every bound, so the network is dynamically controllable; with ``short_by > 0`` nature
    makes every strategy late by drawing the upper bounds."""
    rng = random.Random(seed)
    requirements: list[RequirementLink] = []
    episodes: list[tuple[int, int, int, int]] = []
    node, previous_join = 0, None
    blocks = []
    while node + 4 <= events:
        width = min(rng.randint(1, 4), (events - node - 2) // 2)
        fork, join = node, node + 1
        node += 2
        if previous_join is not None:
            requirements.append(RequirementLink(previous_join, fork, 0, rng.choice([None, 5]),
                                                f"slack {previous_join}-{fork}"))
        members = []
        for _ in range(width):
            start, end = node, node + 1
            node += 2
            lb = rng.randint(0, 10)
            episodes.append((start, end, lb, lb + rng.randint(1, 20)))
            members.append(len(episodes) - 1)
            requirements.append(RequirementLink(fork, start, 0, None, f"fork {fork}-{start}"))
            requirements.append(RequirementLink(end, join, 0, None, f"join {end}-{join}"))
        blocks.append((fork, join, members))
        previous_join = join
    chosen = set(rng.sample(range(len(episodes)), min(contingent, len(episodes))))
    contingents = []
    for i, (start, end, lb, ub) in enumerate(episodes):
        if i in chosen:
            contingents.append(ContingentLink(start, end, lb, ub, f"episode {i}"))
        else:
            requirements.append(RequirementLink(start, end, lb, ub, f"episode {i}"))
    finish = 0  # the as-soon-as-possible time of the last join, every contingent at its ub
    for _, _, members in blocks:
        finish += max(episodes[i][3] if i in chosen else episodes[i][2] for i in members)
    requirements.append(RequirementLink(0, previous_join, 0, finish - short_by,
                                        "the mission deadline"))
    return node, requirements, contingents


def web_shaped_stnu(events: int, contingent: int, seed: int = 0, short_by: float = 0.0
                    ) -> Network:
    """A denser STNU: each event follows one to three of the 20 events before it with a
    duration ``[0..10, ub]`` (``contingent`` of the events follow exactly one through a
    contingent duration); each ``ub`` is the latest the as-soon-as-possible strategy can need
    (plus some slack), so the network is dynamically controllable, unless a deadline
    ``short_by`` below the worst case is added."""
    rng = random.Random(seed)
    contingent_ends = set(rng.sample(range(1, events), contingent))
    early = [0] * events  # every contingent duration at its lower bound
    late = [0] * events  # every contingent duration at its upper bound
    spans = []
    for event in range(1, events):
        recent = list(range(max(0, event - 20), event))
        # Nature alone decides when a contingent end comes: it follows nothing else.
        count = 1 if event in contingent_ends else rng.randint(1, 3)
        for before in rng.sample(recent, min(len(recent), count)):
            lb = rng.randint(0, 10)
            ub = lb + rng.randint(1, 20) if event in contingent_ends else lb
            spans.append((before, event, lb, ub))
            early[event] = max(early[event], early[before] + lb)
            late[event] = max(late[event], late[before] + ub)
    requirements, contingents = [], []
    for start, end, lb, ub in spans:
        if end in contingent_ends:
            contingents.append(ContingentLink(start, end, lb, ub, f"c{end}"))
        else:
            slack = rng.choice([0, 0, 5, 50])
            requirements.append(RequirementLink(start, end, lb, late[end] - early[start] + slack,
                                                f"r{start}-{end}"))
    if short_by:
        requirements.append(RequirementLink(0, events - 1, 0, late[-1] - short_by, "deadline"))
    return events, requirements, contingents


def _case(shape, events: int, contingent: int, controllable: bool) -> Case:
    n, requirements, contingents = shape(events, contingent, seed=events,
                                         short_by=0 if controllable else 1)
    stn = STN(n)
    for link in [*requirements, *contingents]:
        stn.add_interval(link.start, link.end, link.lb, link.ub)
    if not stn.is_consistent():
        raise RuntimeError(f"the {n}-event network is not even consistent")

    def run():
        verdict = dynamically_controllable(n, requirements, contingents)
        if verdict.controllable is not controllable:
            raise RuntimeError(f"the {n}-event network came out {verdict.verdict.value}")
        return verdict

    def consistency():
        plain = STN(n)
        for link in [*requirements, *contingents]:
            plain.add_interval(link.start, link.end, link.lb, link.ub)
        return plain.is_consistent()

    links = len(requirements) + len(contingents)
    return Case(size=f"{n} events, {len(contingents)} contingent, {links} links",
                run=run, baseline_name="STN consistency of the same links",
                baseline=consistency)


for _shape, _sizes in ((tpn_shaped_stnu, ((1000, 100), (3000, 300))),
                       (web_shaped_stnu, ((200, 20), (1000, 100)))):
    _kind = "tpn" if _shape is tpn_shaped_stnu else "web"
    for _events, _contingent in _sizes:
        for _dc in (True, False):
            register(f"dc-{_kind}-{_events}-events-{_contingent}-contingent"
                     + ("" if _dc else "-not-dc"), repeat=3)(
                lambda shape=_shape, events=_events, contingent=_contingent, dc=_dc:
                _case(shape, events, contingent, dc))

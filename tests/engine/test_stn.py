"""STN maths against a brute-force oracle, incremental checks, dispatchable form, controllability."""

from __future__ import annotations

import itertools
import math
import random

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from engine.planning.stn import INF, STN, floyd_warshall, minimal_dispatchable
from engine.planning.stnu import (ContingentLink, RequirementLink, dynamically_controllable,
                         strongly_controllable)

edges_strategy = st.integers(2, 7).flatmap(lambda n: st.tuples(
    st.just(n),
    st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1), st.integers(-10, 12)),
             min_size=1, max_size=18)))


def oracle(n: int, edges: list[tuple[int, int, int]]) -> np.ndarray:
    """Floyd-Warshall, triple loop: D[y][x] bounds t_x - t_y."""
    d = [[0.0 if i == j else INF for j in range(n)] for i in range(n)]
    for x, y, b in edges:
        d[y][x] = min(d[y][x], b)
    for k in range(n):
        for i in range(n):
            for j in range(n):
                if d[i][k] + d[k][j] < d[i][j]:
                    d[i][j] = d[i][k] + d[k][j]
    return np.array(d)


def build(n, edges) -> STN:
    stn = STN(n)
    for index, (x, y, b) in enumerate(edges):
        stn.add(x, y, b, label=index)
    return stn


@settings(max_examples=150, deadline=None)
@given(edges_strategy)
def test_consistency_and_cycle_match_the_oracle(case):
    n, edges = case
    stn = build(n, edges)
    d = oracle(n, edges)
    consistent = bool((np.diag(d) >= 0).all())
    cycle = stn.negative_cycle()
    assert (cycle is None) == consistent
    if cycle is not None:
        # The labels name edges that close a walk of negative weight.
        assert sum(edges[i][2] for i in cycle) < 0
        for a, b in zip(cycle, cycle[1:] + cycle[:1]):
            assert edges[a][0] == edges[b][1]
    else:
        schedule = stn.schedule()
        for x, y, b in edges:
            assert schedule[x] - schedule[y] <= b + 1e-9
        assert np.allclose(stn.apsp(), d)
        for origin in range(n):
            assert np.allclose(stn.distances_from(origin), d[origin])
            assert np.allclose(stn.distances_from(origin, reverse=True), d[:, origin])


@settings(max_examples=100, deadline=None)
@given(edges_strategy)
def test_incremental_additions_match_the_oracle(case):
    n, edges = case
    stn = STN(n)
    kept: list[tuple[int, int, int]] = []
    for index, (x, y, b) in enumerate(edges):
        cycle = stn.try_add(x, y, b, label=index)
        accepted = kept + [(x, y, b)]
        consistent = bool((np.diag(oracle(n, accepted)) >= 0).all())
        assert (cycle is None) == consistent
        if cycle is None:
            kept = accepted
        else:
            assert cycle[0] == index
            weights = {i: e[2] for i, e in enumerate(edges)}
            assert sum(weights[i] for i in cycle) < 0
        assert len(stn.edges) == len(kept)
        schedule = stn.schedule()
        for kx, ky, kb in kept:
            assert schedule[kx] - schedule[ky] <= kb + 1e-9


def test_undo_restores_edges_and_schedule():
    stn = STN(3)
    stn.add_interval(0, 1, 2, 5)
    assert stn.is_consistent()
    before = stn.schedule()
    mark = stn.mark()
    assert stn.try_add(2, 1, 20) is None and stn.try_add(1, 2, -10) is None
    stn.undo(mark)
    assert len(stn.edges) == 2 and stn.schedule() == before


def test_try_add_needs_a_checked_network():
    stn = STN(2)
    stn.add(0, 1, -1)
    stn.add(1, 0, -1)
    with pytest.raises(ValueError, match="consistent"):
        stn.try_add(0, 1, 5)


def chain(events: int, seed: int) -> STN:
    rng = random.Random(seed)
    stn = STN(events)
    for node in range(0, events - 1):
        lb = rng.randint(0, 5)
        stn.add_interval(node, node + 1, lb, lb + rng.randint(0, 9))
    return stn


def test_large_networks_find_cycles():
    stn = chain(2_000, 1)
    assert stn.is_consistent()
    earliest, latest = stn.windows(0)
    assert earliest[-1] <= latest[-1]
    total = -stn.distances_from(stn.size - 1, reverse=False)[0]
    stn.add(stn.size - 1, 0, total - 1, label="too short")
    cycle = stn.negative_cycle()
    assert cycle is not None and "too short" in cycle


def check_cycle(edges: list[tuple[int, int, float]], cycle: list[int]) -> None:
    """The labels are edge indices: a closed walk, edge after edge, of negative total weight."""
    assert cycle and len(set(cycle)) == len(cycle)
    for a, b in zip(cycle, cycle[1:] + cycle[:1]):
        assert edges[a][0] == edges[b][1]  # edge a ends (x) where edge b starts (y)
    assert math.fsum(edges[i][2] for i in cycle) < 0


def tpn_like_edges(events: int, seed: int) -> list[tuple[int, int, float]]:
    """(x, y, b) for ``x - y <= b``: a chain of forks and joins with rigid [0, 0] links."""
    rng = random.Random(seed)
    edges: list[tuple[int, int, float]] = []

    def interval(start, end, lb, ub):
        edges.append((end, start, ub))
        edges.append((start, end, -lb))

    node = 0
    while node + 4 <= events:
        fork, join = node, node + 1
        node += 2
        for _ in range(min(rng.randint(1, 3), (events - node) // 2)):
            lb = rng.randint(0, 10)
            interval(node, node + 1, lb, lb + rng.randint(0, 5))
            interval(fork, node, 0, rng.choice([0, 0, 3]))
            interval(node + 1, join, 0, 10)
            node += 2
        if node + 2 <= events:
            interval(join, node, 0, 0)
    return edges


@pytest.mark.parametrize("shape", ["chain", "forks"])
def test_cycle_extraction_at_10k_events_names_a_real_negative_cycle(shape):
    if shape == "chain":
        stn = chain(10_000, 7)
        edges = [(e.x, e.y, e.weight) for e in stn.edges]
    else:
        edges = tpn_like_edges(10_000, 7)
    stn = STN(10_000)
    for index, (x, y, b) in enumerate(edges):
        stn.add(x, y, b, label=index)
    assert stn.is_consistent()
    schedule = stn.schedule()
    assert all(schedule[x] - schedule[y] <= b for x, y, b in edges)
    last = max(x for x, _, _ in edges)
    need = -stn.distances_from(last, reverse=False)[0]  # the least t_last - t_0
    edges.append((last, 0, need - 0.5))
    stn.add(last, 0, need - 0.5, label=len(edges) - 1)
    cycle = stn.negative_cycle()
    assert cycle is not None and len(edges) - 1 in cycle
    check_cycle(edges, cycle)


rigid_strategy = st.integers(2, 30).flatmap(lambda n: st.tuples(
    st.just(n),
    st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1), st.integers(0, 6),
                       st.integers(0, 4)), min_size=1, max_size=60)))


@settings(max_examples=150, deadline=None)
@given(rigid_strategy)
def test_rigid_links_and_cycles_match_the_oracle(case):
    # Intervals [lb, lb + extra], many of them rigid (extra 0): zero-cost cycles everywhere.
    n, intervals = case
    edges = []
    for start, end, lb, extra in intervals:
        edges.append((end, start, lb + extra))
        edges.append((start, end, -lb))
    stn = build(n, edges)
    d = oracle(n, edges)
    cycle = stn.negative_cycle()
    assert (cycle is None) == bool((np.diag(d) >= 0).all())
    if cycle is None:
        schedule = stn.schedule()
        assert all(schedule[x] - schedule[y] <= b for x, y, b in edges)
    else:
        check_cycle(edges, cycle)


def test_floyd_warshall_marks_negative_cycles():
    d = floyd_warshall(np.array([[0.0, 1.0], [-2.0, 0.0]]))
    assert d[0, 0] < 0


@settings(max_examples=60, deadline=None)
@given(edges_strategy)
def test_minimal_dispatchable_keeps_every_bound(case):
    n, edges = case
    stn = build(n, edges)
    if not stn.is_consistent():
        return
    net = minimal_dispatchable(stn)
    d = stn.apsp()
    leaders = sorted(set(int(v) for v in net.leader))
    index = {e: i for i, e in enumerate(leaders)}
    matrix = np.full((len(leaders), len(leaders)), INF)
    np.fill_diagonal(matrix, 0.0)
    for e in net.edges:
        matrix[index[e.y], index[e.x]] = min(matrix[index[e.y], index[e.x]], e.weight)
    closed = floyd_warshall(matrix)
    for a in leaders:
        for b in leaders:
            assert closed[index[a], index[b]] == pytest.approx(d[a, b]) or \
                (math.isinf(closed[index[a], index[b]]) and math.isinf(d[a, b]))
    for e in range(n):
        leader = int(net.leader[e])
        assert d[leader, e] == pytest.approx(net.offset[e])


def test_dispatchable_collapses_rigid_components():
    stn = STN(3)
    stn.add_interval(0, 1, 4, 4)
    stn.add_interval(1, 2, 0, 10)
    net = minimal_dispatchable(stn)
    assert int(net.leader[1]) == 0 and net.offset[1] == 4


stnu_strategy = st.integers(3, 6).flatmap(lambda n: st.tuples(
    st.just(n),
    st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1), st.integers(0, 8),
                       st.integers(0, 12)), max_size=6),
    st.lists(st.tuples(st.integers(1, 5), st.integers(0, 6)), min_size=1, max_size=2)))


@settings(max_examples=80, deadline=None)
@given(stnu_strategy)
def test_strong_implies_dynamic_implies_consistent(case):
    n, raw_requirements, raw_contingents = case
    contingents = []
    used = set()
    for i, (lb, extra) in enumerate(raw_contingents):
        start, end = 0, n - 1 - i
        if end in used or end <= start:
            continue
        used.add(end)
        contingents.append(ContingentLink(start, end, lb, lb + extra, f"c{i}"))
    requirements = [RequirementLink(a, b, min(lo, hi), max(lo, hi), f"r{i}")
                    for i, (a, b, lo, hi) in enumerate(raw_requirements) if a != b]
    plain = STN(n)
    for r in requirements:
        plain.add_interval(r.start, r.end, r.lb, r.ub)
    for c in contingents:
        plain.add_interval(c.start, c.end, c.lb, c.ub)
    strong = strongly_controllable(n, requirements, contingents).controllable
    dynamic = dynamically_controllable(n, requirements, contingents).controllable
    assert not strong or dynamic
    assert not dynamic or plain.is_consistent()


def test_controllability_reasons_name_the_links():
    contingents = [ContingentLink(0, 1, 1, 10, "drive")]
    strong = strongly_controllable(3, [RequirementLink(1, 2, 0, 2, "unload soon after")], contingents)
    assert not strong.controllable and "unload soon after" in strong.reason
    dynamic = dynamically_controllable(
        3, [RequirementLink(0, 2, 0, 5, "finish by 5"), RequirementLink(1, 2, 0, 1, "right after")],
        contingents)
    assert not dynamic.controllable and "drive" in dynamic.reason


def test_contingent_links_are_validated():
    with pytest.raises(ValueError, match="lb <= ub"):
        strongly_controllable(2, [], [ContingentLink(0, 1, 5, 2, "bad")])
    with pytest.raises(ValueError, match="same event"):
        dynamically_controllable(3, [], [ContingentLink(0, 2, 1, 2), ContingentLink(1, 2, 1, 2)])


@settings(max_examples=80, deadline=None)
@given(stnu_strategy)
def test_strong_controllability_matches_the_vertex_oracle(case):
    """Constraints are linear in the outcomes, so one schedule fits every outcome iff it fits
    every corner of the outcome box: one STN over the free events with a copy per corner."""
    n, raw_requirements, raw_contingents = case
    contingents, used = [], set()
    for i, (lb, extra) in enumerate(raw_contingents):
        end = n - 1 - i
        if end in used or end <= 0:
            continue
        used.add(end)
        contingents.append(ContingentLink(0, end, lb, lb + extra, f"c{i}"))
    requirements = [RequirementLink(a, b, min(lo, hi), max(lo, hi), f"r{i}")
                    for i, (a, b, lo, hi) in enumerate(raw_requirements) if a != b]
    by_end = {c.end: c for c in contingents}
    oracle_stn = STN(n)
    for corner in itertools.product(*[(c.lb, c.ub) for c in contingents]):
        outcome = {c.end: w for c, w in zip(contingents, corner)}

        def place(event):
            return (by_end[event].start, outcome[event]) if event in by_end else (event, 0.0)

        for r in requirements:
            (s, ws), (e, we) = place(r.start), place(r.end)
            oracle_stn.add(e, s, r.ub - we + ws)
            oracle_stn.add(s, e, -r.lb + we - ws)
    expected = oracle_stn.is_consistent()
    assert strongly_controllable(n, requirements, contingents).controllable == expected


def test_dynamic_controllability_needs_waits():
    # C = A + [2, 5] is observed; B must come at most 2 before C, not after it, and by 4: wait
    # until 3 for C, then go (at C if it came): dynamically but not strongly controllable.
    contingent = [ContingentLink(0, 1, 2, 5, "c")]
    waits = [RequirementLink(2, 1, 0, 2, "near"), RequirementLink(0, 2, 0, 4, "soon")]
    assert dynamically_controllable(3, waits, contingent).controllable
    assert not strongly_controllable(3, waits, contingent).controllable
    # At most 1 before C and by 3: if C comes at 5, B at 3 is too early and any later too late.
    tighter = [RequirementLink(2, 1, 0, 1, "near"), RequirementLink(0, 2, 0, 3, "soon")]
    verdict = dynamically_controllable(3, tighter, contingent)
    assert not verdict.controllable and "c" in verdict.labels


def test_try_add_repairs_on_whichever_side_moves_less():
    # A chain of 500 events 1 s apart under a 600 s deadline. Pushing a new event z after the
    # last one moves z alone (later), where moving the chain earlier would touch every event.
    n = 500
    edges: list[tuple[int, int, float]] = []
    stn = STN(n + 1)
    for k in range(n - 1):
        edges.append((k, k + 1, -1.0))
    edges.append((n - 1, 0, 600.0))
    for index, (x, y, b) in enumerate(edges):
        stn.add(x, y, b, label=index)
    assert stn.is_consistent()
    z = n
    for x, y, b in [(n - 1, z, -50.0), (z, 0, 560.0)]:  # z >= last + 50, z <= t0 + 560
        edges.append((x, y, b))
        mark = stn.mark()
        assert stn.try_add(x, y, b, label=len(edges) - 1) is None
        assert len(stn._trail) - mark[1] <= 2  # only z (and t0 at most) moved
    schedule = stn.schedule()
    assert all(schedule[x] - schedule[y] <= b for x, y, b in edges)
    edges.append((z, 0, 540.0))  # needs 499 + 50 s: closes a negative cycle
    cycle = stn.try_add(z, 0, 540.0, label=len(edges) - 1)
    assert cycle is not None and cycle[0] == len(edges) - 1
    check_cycle(edges, cycle)
    edges.pop()
    schedule = stn.schedule()
    assert all(schedule[x] - schedule[y] <= b for x, y, b in edges)


@settings(max_examples=150, deadline=None)
@given(edges_strategy, st.integers(1, 3))
def test_a_slack_changes_the_schedule_never_the_verdict(case, slack):
    # The oracle decides consistency; a network with a slack must agree, keep a schedule that
    # meets every edge, and after each try_add too.
    n, edges = case
    stn = STN(n, slack=slack)
    for index, (x, y, b) in enumerate(edges):
        stn.add(x, y, b, label=index)
    consistent = bool((np.diag(oracle(n, edges)) >= 0).all())
    assert (stn.negative_cycle() is None) == consistent
    if consistent:
        schedule = stn.schedule()
        assert all(schedule[x] - schedule[y] <= b for x, y, b in edges)
    incremental = STN(n, slack=slack)
    kept: list[tuple[int, int, int]] = []
    for index, (x, y, b) in enumerate(edges):
        if incremental.try_add(x, y, b, label=index) is None:
            kept.append((x, y, b))
        assert bool((np.diag(oracle(n, kept)) >= 0).all())
        schedule = incremental.schedule()
        assert all(schedule[kx] - schedule[ky] <= kb for kx, ky, kb in kept)


def test_a_slack_spreads_a_chain_where_there_is_room_and_not_where_there_is_none():
    # Ten events in order (t_k <= t_k+1, no upper bound): with a slack of 1 each comes at least
    # 1 after the one before, so an ordering "1 apart" added later holds already. Under a
    # deadline t_9 - t_0 <= 0 there is no room: the schedule stays tight and valid.
    roomy = STN(10, slack=1)
    for k in range(9):
        roomy.add(k, k + 1, 0)
    assert roomy.is_consistent()
    schedule = roomy.schedule()
    assert all(schedule[k + 1] - schedule[k] >= 1 for k in range(9))
    assert roomy.schedule_meets(4, 5, -1)
    tight = STN(10, slack=1)
    for k in range(9):
        tight.add(k, k + 1, 0)
    tight.add(9, 0, 0)
    assert tight.is_consistent()
    schedule = tight.schedule()
    assert len(set(schedule)) == 1
    # A rigid [0, 0] pair has no room either, but the orderings around it still get theirs.
    rigid = STN(4, slack=1)
    rigid.add_interval(0, 1, 0, None)
    rigid.add_interval(1, 2, 0, 0)
    rigid.add_interval(2, 3, 0, None)
    assert rigid.is_consistent()
    t = rigid.schedule()
    assert t[1] - t[0] >= 1 and t[2] == t[1] and t[3] - t[2] >= 1

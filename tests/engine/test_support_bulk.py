"""The threat search's bulk parts against plain oracles: the ordering closure (support._Closure)
against brute-force reachability, the threat order (support._ordered) against numpy's lexsort.

Orderings are added one at a time; after each, every pair's "before" and "strictly before" bits
must equal what a Floyd-Warshall over booleans says of the orderings so far (a path; a path with
at least one strict ordering on it).
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from engine.planning.support import _Closure, _ordered

orderings = st.integers(2, 70).flatmap(lambda n: st.tuples(
    st.just(n),
    st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1), st.booleans()),
             max_size=12),
    st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1), st.booleans()),
             min_size=1, max_size=25)))


def brute(n: int, edges: list[tuple[int, int, bool]]) -> tuple[np.ndarray, np.ndarray]:
    """reach[a, b]: a path from a to b (every event reaches itself); strict[a, b]: one with a
    strict ordering on it."""
    reach = np.eye(n, dtype=bool)
    strict = np.zeros((n, n), dtype=bool)
    for a, b, is_strict in edges:
        reach[a, b] = True
        strict[a, b] |= is_strict
    for k in range(n):
        through = reach[:, k, None] & reach[None, k, :]
        strict |= (strict[:, k, None] & reach[None, k, :]) | (reach[:, k, None] & strict[None, k, :])
        reach |= through
    return reach, strict


def bits(matrix: np.ndarray) -> list[int]:
    return [sum(1 << int(b) for b in np.flatnonzero(row)) for row in matrix]


def read(closure: _Closure, n: int) -> tuple[np.ndarray, np.ndarray]:
    a, b = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    a, b = a.ravel(), b.ravel()
    return (closure.implies_many(a, b, False).reshape(n, n),
            closure.implies_many(a, b, True).reshape(n, n))


@settings(max_examples=150, deadline=None)
@given(orderings)
def test_added_orderings_keep_the_closure_exact(case):
    n, program, added = case
    # No strict cycles: a plan never holds one (the network would be inconsistent).
    reach, strict = brute(n, program)
    if np.diag(strict).any():
        return
    closure = _Closure(bits(reach), bits(strict))
    edges = list(program)
    for a, b, is_strict in added:
        trial_reach, trial_strict = brute(n, edges + [(a, b, is_strict)])
        if np.diag(trial_strict).any():
            continue
        edges.append((a, b, is_strict))
        closure.add(a, b, is_strict)
        got_reach, got_strict = read(closure, n)
        assert (got_reach == trial_reach).all()
        assert (got_strict == trial_strict).all()


def test_a_long_sequence_made_strict_link_by_link():
    # 640 events (10 words a row) in a program sequence (t_k <= t_k+1), every other link then made
    # strict: every event ends strictly before every later one that a strict link separates it
    # from. The first additions change every word of a row, the last ones only the last words.
    n = 640
    program = [(k, k + 1, False) for k in range(n - 1)]
    reach, strict = brute(n, program)
    closure = _Closure(bits(reach), bits(strict))
    for k in range(0, n - 1, 2):
        closure.add(k, k + 1, True)
    got_reach, got_strict = read(closure, n)
    _, want = brute(n, program + [(k, k + 1, True) for k in range(0, n - 1, 2)])
    assert (got_reach == reach).all() and (got_strict == want).all()


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 300), st.sampled_from([4, 40_000]), st.booleans(), st.booleans(),
       st.integers(0, 2 ** 32 - 1))
def test_the_threat_order_is_lexsorts(n, spread, halves, presorted, seed):
    # Keys: whole rank distances (small or too large for 16 bits), infinity for writes with no
    # rank, or halves; ties already in order (one fluent's threats) or not.
    rng = np.random.default_rng(seed)
    key = rng.integers(0, spread, n).astype(float)
    key[rng.random(n) < 0.1] = np.inf
    if halves:
        key += 0.5
    link, position = rng.integers(0, 6, n), rng.integers(0, 6, n)
    if presorted:
        first = np.lexsort((position, link))
        key, link, position = key[first], link[first], position[first]
    assert (_ordered(key, link, position, in_order=presorted) ==
            np.lexsort((position, link, key))).all()

"""Independent oracles for dynamic controllability, used only by the tests.

``game_controllable`` plays the definition: a discrete-time game over integer instants in which
nature ends the running contingent links within their bounds, the agent sees which ended at
this instant and then executes any free events at the same instant (instantaneous reaction),
and wins when every event is executed and every requirement holds. ``dense_controllable`` is
the labelled-distance-graph reduction to a fixpoint (Morris and Muscettola 2005) on dense
matrices, the algorithm engine.planning.stnu used before Morris 2014's.
"""

from __future__ import annotations

import functools
import itertools
import math

import numpy as np

INF = math.inf


def game_controllable(events: int, requirements, contingents) -> bool:
    """Whether the agent wins the execution game; integer bounds, contingent ``lb >= 1``."""
    assert all(c.lb >= 1 for c in contingents), "the game needs a positive contingent delay"
    bounds = [abs(b) for link in [*requirements, *contingents] for b in (link.lb, link.ub)
              if b is not None and abs(b) != INF]
    cap = int(max(bounds, default=0)) + 1  # ages beyond every bound all behave alike
    ends = {c.end for c in contingents}
    free = [e for e in range(events) if e not in ends]
    rules = [(r.start, r.end, -INF if r.lb is None else r.lb, INF if r.ub is None else r.ub)
             for r in requirements]

    def lost(ages) -> bool:
        # An event still to come can no longer meet a bound measured from an executed one.
        for s, e, lb, ub in rules:
            if ages[s] is not None and ages[e] is None and ages[s] > ub:
                return True
            if ages[e] is not None and ages[s] is None and ages[e] > -lb:
                return True
        return False

    def broken(ages, now) -> bool:
        for s, e, lb, ub in rules:
            if ages[s] is not None and ages[e] is not None and (s in now or e in now):
                if not lb <= ages[s] - ages[e] <= ub:
                    return True
        return False

    @functools.lru_cache(maxsize=None)
    def wins(ages: tuple) -> bool:
        running = [c for c in contingents if ages[c.start] is not None and ages[c.end] is None]
        must = [c.end for c in running if ages[c.start] == c.ub]
        may = [c.end for c in running if c.lb <= ages[c.start] < c.ub]
        idle = [e for e in free if ages[e] is None]
        for extra in _subsets(may):
            ended = set(must) | set(extra)
            if not any(_agent_wins(ages, ended | set(chosen), broken, lost, wins, events, cap)
                       for chosen in _subsets(idle)):
                return False
        return True

    return wins(tuple([None] * events))


def _agent_wins(ages, now, broken, lost, wins, events, cap) -> bool:
    after = tuple(0 if e in now else ages[e] for e in range(events))
    if broken(after, now):
        return False
    if all(a is not None for a in after):
        return True
    later = tuple(None if a is None else min(a + 1, cap) for a in after)
    if later == ages or lost(later):
        return False  # waiting where nothing can change gains nothing
    return wins(later)


def _subsets(items):
    return itertools.chain.from_iterable(itertools.combinations(items, r)
                                         for r in range(len(items) + 1))


def _closure(matrix: np.ndarray) -> np.ndarray:
    d = matrix.copy()
    for k in range(d.shape[0]):
        d = np.minimum(d, d[:, k:k + 1] + d[k:k + 1, :])
    return d


def dense_controllable(events: int, requirements, contingents) -> bool:
    """The Morris-Muscettola 2005 reductions to a fixpoint; DC iff the AllMax projection (the
    ordinary and upper-case edges as plain edges) stays consistent."""
    n = events
    ordinary = np.full((n, n), INF)
    np.fill_diagonal(ordinary, 0.0)
    for r in requirements:
        if r.ub is not None and r.ub != INF:
            ordinary[r.start, r.end] = min(ordinary[r.start, r.end], r.ub)
        if r.lb is not None and r.lb != -INF:
            ordinary[r.end, r.start] = min(ordinary[r.end, r.start], -r.lb)
    upper = np.full((len(contingents), n), INF)
    for k, c in enumerate(contingents):
        ordinary[c.start, c.end] = min(ordinary[c.start, c.end], c.ub)
        ordinary[c.end, c.start] = min(ordinary[c.end, c.start], -c.lb)
        upper[k, c.end] = -c.ub
    for _ in range(2 * n * n + 8):
        closure = _closure(ordinary)
        if (np.diag(closure) < 0).any():
            return False
        allmax = closure.copy()
        for k, c in enumerate(contingents):
            allmax[:, c.start] = np.minimum(allmax[:, c.start], upper[k])
        if (np.diag(_closure(allmax)) < 0).any():
            return False
        new_ordinary = closure.copy()
        new_upper = upper.copy()
        for k, c in enumerate(contingents):
            # Upper-case: p -x-> q -C:y-> a gives p -C:x+y-> a.
            new_upper[k] = np.minimum(new_upper[k], (closure + upper[k][None, :]).min(axis=1))
            # Lower-case: a -c:l-> c -y-> r, y < 0, gives a -l+y-> r.
            row = closure[c.end]
            negative = (row < 0) & (np.arange(n) != c.end)
            new_ordinary[c.start, negative] = np.minimum(new_ordinary[c.start, negative],
                                                         c.lb + row[negative])
            # Cross-case: a -c:l-> c -C':y-> a', y < 0, C' != c, gives a -C':l+y-> a'.
            for other in range(len(contingents)):
                if other != k and upper[other, c.end] < 0:
                    new_upper[other, c.start] = min(new_upper[other, c.start],
                                                    c.lb + upper[other, c.end])
        for k, c in enumerate(contingents):
            # Label removal: a wait bound met even by the earliest outcome is ordinary.
            removable = new_upper[k] >= -c.lb
            new_ordinary[removable, c.start] = np.minimum(new_ordinary[removable, c.start],
                                                          new_upper[k][removable])
            new_upper[k][removable] = INF
            new_upper[k][new_upper[k] >= new_ordinary[:, c.start]] = INF
        if np.array_equal(new_ordinary, ordinary) and np.array_equal(new_upper, upper):
            return True
        ordinary, upper = new_ordinary, new_upper
    raise AssertionError("the reductions did not settle")

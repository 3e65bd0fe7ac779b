"""Contingent links (STNU): strong and dynamic controllability, on top of engine.stn.

Owns the requirement and contingent links, the verdicts and their reasons. Knows no RMPL, no TPN,
no files.
"""

from __future__ import annotations

import enum
from collections.abc import Hashable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from engine.stn import INF, STN, floyd_warshall

__all__ = [
    "RequirementLink",
    "ContingentLink",
    "Verdict",
    "Controllability",
    "strongly_controllable",
    "dynamically_controllable",
]


@dataclass(frozen=True, slots=True)
class RequirementLink:
    """A requirement link ``lb <= t_end - t_start <= ub`` (None: open) with a caller's label."""

    start: int
    end: int
    lb: float | None
    ub: float | None
    label: Hashable = None


@dataclass(frozen=True, slots=True)
class ContingentLink:
    """A contingent link: nature picks ``t_end - t_start`` in ``[lb, ub]``, ``0 <= lb <= ub``."""

    start: int
    end: int
    lb: float
    ub: float
    label: Hashable = None


class Verdict(enum.Enum):
    """The answer of a controllability check."""

    CONTROLLABLE = "controllable"
    NOT_CONTROLLABLE = "not controllable"


@dataclass(frozen=True, slots=True)
class Controllability:
    """A controllability verdict with its reason (the labels on the failing cycle)."""

    verdict: Verdict
    reason: str | None = None
    labels: tuple[Hashable, ...] = ()

    @property
    def controllable(self) -> bool:
        return self.verdict is Verdict.CONTROLLABLE


def _check_contingents(events: int, contingents: Sequence[ContingentLink]) -> None:
    ends = [c.end for c in contingents]
    if len(set(ends)) != len(ends):
        raise ValueError("two contingent links end at the same event")
    for c in contingents:
        if not (0 <= c.lb <= c.ub < INF) or not (0 <= c.start < events and 0 <= c.end < events):
            raise ValueError(f"contingent link {c.label!r} needs 0 <= lb <= ub < inf "
                             "on known events")


def strongly_controllable(events: int, requirements: Iterable[RequirementLink],
                          contingents: Sequence[ContingentLink]) -> Controllability:
    """Strong controllability (Vidal & Fargier): one schedule of the free events fits every outcome.

    Each contingent end is written as its controllable ancestor plus an uncertain offset; every
    requirement is tightened by the worst offsets and the resulting STN must be consistent.

    Examples
    --------
    >>> c = [ContingentLink(0, 1, 1, 10)]
    >>> strongly_controllable(3, [RequirementLink(1, 2, 0, 2)], c).controllable
    False
    >>> strongly_controllable(3, [RequirementLink(0, 2, 10, 12)], c).controllable
    True
    """
    _check_contingents(events, contingents)
    by_end = {c.end: c for c in contingents}

    def root(event: int) -> tuple[int, float, float]:
        low = high = 0.0
        seen = set()
        while event in by_end:
            if event in seen:
                raise ValueError("contingent links form a cycle")
            seen.add(event)
            link = by_end[event]
            low, high, event = low + link.lb, high + link.ub, link.start
        return event, low, high

    stn = STN(events)
    for r in requirements:
        s, s_low, s_high = root(r.start)
        e, e_low, e_high = root(r.end)
        # t_end - t_start = (e + w_e) - (s + w_s) must stay in [lb, ub] for every w.
        if r.ub is not None and r.ub != INF:
            stn.add(e, s, r.ub - e_high + s_low, r.label)
        if r.lb is not None and r.lb != -INF:
            stn.add(s, e, -r.lb + e_low - s_high, r.label)
    cycle = stn.negative_cycle()
    if cycle is None:
        return Controllability(Verdict.CONTROLLABLE)
    return Controllability(Verdict.NOT_CONTROLLABLE,
                           "no single schedule fits every contingent outcome of: "
                           + ", ".join(str(label) for label in dict.fromkeys(cycle)),
                           tuple(dict.fromkeys(cycle)))


def dynamically_controllable(events: int, requirements: Iterable[RequirementLink],
                             contingents: Sequence[ContingentLink]) -> Controllability:
    """Dynamic controllability by the labelled-distance-graph reductions (Morris & Muscettola 2005).

    The no-case (all-pairs closure), upper-case, lower-case, cross-case and label-removal rules are
    applied until nothing tightens; the network is dynamically controllable iff the AllMax
    projection (ordinary and upper-case edges taken as plain edges) stays consistent throughout.
    Dense matrices: meant for networks of up to a few hundred events.

    Examples
    --------
    >>> c = [ContingentLink(0, 1, 20, 40)]
    >>> dynamically_controllable(3, [RequirementLink(1, 2, 0, 10)], c).controllable
    True
    >>> late = [RequirementLink(0, 2, 0, 30), RequirementLink(1, 2, 0, 10)]
    >>> dynamically_controllable(3, late, c).controllable
    False
    """
    _check_contingents(events, contingents)
    requirements = list(requirements)
    n = events
    # ordinary[p, q] = w: t_q - t_p <= w. upper[k][p] = w: t_a - t_p <= w while contingent k
    # (activation a) has not occurred yet -- the agent must wait for it or for that bound.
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
    labels = [r.label for r in requirements] + [c.label for c in contingents]

    def failure(reason: str) -> Controllability:
        named = tuple(label for label in labels if label is not None)
        return Controllability(Verdict.NOT_CONTROLLABLE, reason, named)

    for _ in range(2 * n * n + 8):
        closure = floyd_warshall(ordinary)
        if (np.diag(closure) < 0).any():
            return failure("the requirement links are inconsistent even before any outcome")
        allmax = closure.copy()
        for k, c in enumerate(contingents):
            allmax[:, c.start] = np.minimum(allmax[:, c.start], upper[k])
        allmax = floyd_warshall(allmax)
        if (np.diag(allmax) < 0).any():
            late = [str(c.label) for k, c in enumerate(contingents)
                    if np.isfinite(upper[k]).any() and (upper[k] < -c.lb).any()]
            return failure("if the contingent durations come out longest, some requirement must "
                           "already have been met before the agent can observe them"
                           + (f" (waits on {', '.join(late)})" if late else ""))
        new_ordinary = closure.copy()
        new_upper = upper.copy()
        for k, c in enumerate(contingents):
            # Upper-case rule through the closure: p -x-> q -C:y-> a gives p -C:x+y-> a.
            new_upper[k] = np.minimum(new_upper[k], (closure + upper[k][None, :]).min(axis=1))
            # Lower-case rule: a -c:l-> c -y-> r, y < 0, gives a -l+y-> r.
            row = closure[c.end]
            negative = (row < 0) & (np.arange(n) != c.end)
            new_ordinary[c.start, negative] = np.minimum(new_ordinary[c.start, negative],
                                                         c.lb + row[negative])
            # Cross-case rule: a -c:l-> c -C':y-> a', y < 0, C' != c, gives a -C':l+y-> a'.
            for other in range(len(contingents)):
                if other != k and upper[other, c.end] < 0:
                    new_upper[other, c.start] = min(new_upper[other, c.start],
                                                    c.lb + upper[other, c.end])
        for k, c in enumerate(contingents):
            # Label removal: a wait bound met even by the earliest outcome is an ordinary bound.
            removable = new_upper[k] >= -c.lb
            new_ordinary[removable, c.start] = np.minimum(new_ordinary[removable, c.start],
                                                          new_upper[k][removable])
            new_upper[k][removable] = INF
            new_upper[k][new_upper[k] >= new_ordinary[:, c.start]] = INF
        if np.array_equal(new_ordinary, ordinary) and np.array_equal(new_upper, upper):
            return Controllability(Verdict.CONTROLLABLE)
        ordinary, upper = new_ordinary, new_upper
    return failure("the reductions did not settle")

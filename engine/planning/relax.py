"""Relaxations: the smallest change of the user's bounds that makes a mission feasible.

Owns the one loosening search (exact, over integer ticks, for any monotone test), the loosening
of a source bound in a network, and the judge that re-plans the whole mission with a bound
loosened. It explains nothing itself (engine.planning.explain) and never prints.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from fractions import Fraction

import numpy as np

from engine.planning import stn as stnlib
from engine.planning.explain import SourceBound, seconds_text
from engine.planning.values import bound_text
from engine.planning.labels import GaveUp, Side, Timebase
from engine.planning.qsp import Conflict, Relaxation
from engine.planning.kinds import PlanStatus, ConstraintKind
from engine.planning.support import Candidate
from engine.planning.tpn import TPN

__all__ = ["smallest_loosening", "relaxation", "loosened", "bound_set", "Judge", "KIND_RANK"]

KIND_RANK = {ConstraintKind.PROGRAM: 0, ConstraintKind.DELAY: 1, ConstraintKind.SEQUENCE: 2,
             ConstraintKind.PARALLEL: 2, ConstraintKind.CHOICE: 2, ConstraintKind.EPISODE: 3}
"""Which bound a tie goes to: the mission's own bounds first, durations last."""

_LOOSEST = Fraction(10 ** 9)
"""No loosening beyond about 30 years is proposed (s)."""


def smallest_loosening(feasible: Callable[[int], bool], guess: int,
                       limit: int | None) -> int | None:
    """The least ``delta`` in ``(0, limit]`` (ticks) that ``feasible`` accepts, or None.

    ``feasible`` must be monotone (true at some delta, true at every larger one) and false at 0.
    Doubling from ``guess`` brackets the threshold, bisection over the integers finds it exactly;
    a guess that is the threshold costs two probes (it, and one tick less).

    >>> smallest_loosening(lambda d: d >= 1250, 100, None)
    1250
    >>> smallest_loosening(lambda d: d >= 1250, 1250, None)
    1250
    >>> smallest_loosening(lambda d: d >= 3, 1, 2) is None
    True
    """
    high = max(1, guess if limit is None else min(guess, limit))
    low = 0
    while not feasible(high):
        if limit is not None and high >= limit:
            return None
        low, high = high, high * 2 if limit is None else min(high * 2, limit)
    if high - 1 > low:
        if not feasible(high - 1):
            return high
        high -= 1
    while high - low > 1:
        middle = (low + high) // 2
        if feasible(middle):
            high = middle
        else:
            low = middle
    return high


def relaxation(source: SourceBound, delta: Fraction) -> Relaxation:
    """Loosen ``source`` by ``delta`` seconds."""
    upper = source.side is Side.UPPER
    new = source.bound + delta if upper else source.bound - delta
    what, verb = ("upper", "raise") if upper else ("lower", "lower")
    return Relaxation(source.where, f"{'<=' if upper else '>='} {bound_text(source.bound)}",
                      source.bound, new, f"{verb} the {what} bound of {source.text} "
                      f"({source.where}) from {bound_text(source.bound)} to {bound_text(new)}")


def loosened(tpn: TPN, changes: dict[SourceBound, Fraction]) -> TPN:
    """``tpn`` with every constraint of each source bound loosened by its change (s)."""
    constraints = []
    for c in tpn.constraints:
        for source, delta in changes.items():
            if source.matches(c):
                c = replace(c, ub=c.ub + delta) if source.side is Side.UPPER else \
                    replace(c, lb=c.lb - delta)
        constraints.append(c)
    return replace(tpn, constraints=tuple(constraints))


def _limit(source: SourceBound, timebase: Timebase) -> int:
    """How far a source may move: a lower bound down to 0, an upper bound to _LOOSEST."""
    return timebase.ticks(source.bound if source.side is Side.LOWER else _LOOSEST)


@dataclass(frozen=True, slots=True)
class Outcome:
    """What the judge needs of one planner run."""

    status: PlanStatus
    attempts: int


class Judge:
    """The whole planner (``solve``) as the judge of a loosened source bound, within a budget
    of orderings over all its runs."""

    def __init__(self, tpn: TPN, solve: Callable[[TPN, float], Outcome], budget: int) -> None:
        self.tpn = tpn
        self.solve = solve
        self.left = budget
        self.timebase = Timebase.of(tpn)

    def feasible(self, source: SourceBound, delta: int) -> bool:
        """Whether the mission plans with ``source`` loosened by ``delta`` ticks; GaveUp when
        the budget is spent before the planner can tell."""
        if self.left <= 0:
            raise GaveUp(0, "the relaxation search's budget (relax_attempts)")
        outcome = self.solve(loosened(self.tpn, {source: self.timebase.seconds(delta)}),
                             self.left)
        self.left -= outcome.attempts
        if outcome.status is PlanStatus.GAVE_UP:
            raise GaveUp(outcome.attempts, "the relaxation search's budget (relax_attempts)")
        return outcome.status is PlanStatus.OK

    def feasible_with(self, changes: dict[SourceBound, Fraction]) -> bool:
        """Whether the mission plans with every change applied at once (GaveUp past the
        budget)."""
        if self.left <= 0:
            raise GaveUp(0, "the relaxation search's budget (relax_attempts)")
        outcome = self.solve(loosened(self.tpn, changes), self.left)
        self.left -= outcome.attempts
        if outcome.status is PlanStatus.GAVE_UP:
            raise GaveUp(outcome.attempts, "the relaxation search's budget (relax_attempts)")
        return outcome.status is PlanStatus.OK

    def explain(self, conflict: Conflict, sources: dict[SourceBound, Fraction],
                subject: str, keep_explanation: bool) -> Conflict:
        """``conflict`` with its smallest single relaxation over ``sources`` (each with a first
        guess, s) and, unless ``keep_explanation``, a one-sentence explanation."""
        found: list[tuple[tuple, SourceBound, Fraction]] = []
        complete = True
        timebase = self.timebase
        for source in sorted(sources, key=lambda s: KIND_RANK.get(s.kind, 4)):
            # Every instance of the source bound changes with it (3 waters share one duration),
            # but the operator edits its text once: a change weighs the seconds written, so a
            # later source need only be searched up to the best change found so far.
            limit = _limit(source, timebase)
            if found:
                limit = min(limit, timebase.ticks(min(entry[0] for entry in found)[0]))
            if limit <= 0:
                continue
            guess = max(1, min(timebase.ticks(sources[source]), limit))
            try:
                delta = smallest_loosening(lambda d: self.feasible(source, d), guess, limit)
            except GaveUp:
                complete = False
                break
            if delta is not None:
                change = timebase.seconds(delta)
                found.append(((change, KIND_RANK.get(source.kind, 4)), source, change))
        best = min(found, key=lambda entry: entry[0]) if found else None
        relaxation_found = None if best is None else relaxation(best[1], best[2])
        if keep_explanation:
            explanation = conflict.explanation
            if not complete and best is None:
                explanation += " (the search for a relaxation ran out of attempts)"
            return replace(conflict, explanation=explanation, relaxation=relaxation_found)
        deadlines = [(change, source) for _, source, change in found
                     if source.kind is ConstraintKind.PROGRAM and source.side is Side.UPPER]
        if deadlines:
            change, source = min(deadlines, key=lambda entry: entry[0])
            explanation = (f"{subject} need at least {seconds_text(source.bound + change)}, but "
                           f"{source.text} allows at most {seconds_text(source.bound)} between "
                           f"its start and end (short by {seconds_text(change)})")
        elif relaxation_found is not None:
            explanation = (f"{subject} do not fit their bounds; the smallest fix is to "
                           f"{relaxation_found.text}")
        elif complete:
            explanation = (f"{subject} do not fit their bounds, and loosening no single one of "
                           "them makes the mission feasible")
        else:
            explanation = (f"{subject} do not fit their bounds (the search for a relaxation ran "
                           "out of attempts)")
        return replace(conflict, explanation=explanation, relaxation=relaxation_found)


def bound_set(candidate: Candidate) -> dict[SourceBound, Fraction] | None:
    """The changes of the user's bounds, smallest in total (the seconds written in the text, once
    per bound however many constraints it moves), that make the candidate's network consistent: a linear program over the schedule
    and one loosening per source bound (HiGHS), rounded up to ticks and checked exactly. None
    when no loosening of these bounds helps."""
    # scipy is imported only when a conflict asks for a set of changes: it is slow to import.
    from scipy.optimize import linprog

    tpn, timebase = candidate.tpn, candidate.timebase
    sources: list[SourceBound] = []
    index: dict[SourceBound, int] = {}
    rows: list[tuple[int, int, int | float, list[int]]] = []  # x - y <= b + sum of deltas
    for c in candidate.constraints:
        for side, x, y, bound in ((Side.UPPER, c.end, c.start, c.ub),
                                  (Side.LOWER, c.start, c.end, -c.lb)):
            if bound == math.inf:
                continue
            deltas = []
            value = c.ub if side is Side.UPPER else c.lb
            if c.kind in KIND_RANK and (side is Side.UPPER or value > 0):
                source = SourceBound(c.kind, c.source(side is Side.UPPER), c.text, side, value)
                if source not in index:
                    index[source] = len(sources)
                    sources.append(source)
                deltas.append(index[source])
            rows.append((x, y, timebase.ticks(bound), deltas))
    n, k = len(tpn.events), len(sources)
    if not k:
        return None
    matrix = np.zeros((len(rows), n + k))
    limits = np.zeros(len(rows))
    for r, (x, y, bound, deltas) in enumerate(rows):
        matrix[r, x] += 1
        matrix[r, y] -= 1
        for d in deltas:
            matrix[r, n + d] -= 1
        limits[r] = bound
    # Ties go to the mission's own bounds before durations (a millionth of a tick per rank).
    cost = np.concatenate([np.zeros(n), 1 + 1e-6 * np.array(
        [KIND_RANK.get(s.kind, 4) for s in sources], dtype=float)])
    bounds = [(None, None)] * n + [
        (0, float(timebase.ticks(s.bound)) if s.side is Side.LOWER else None) for s in sources]
    solved = linprog(cost, A_ub=matrix, b_ub=limits, bounds=bounds, method="highs")
    if solved.status != 0:
        return None
    changes = {s: timebase.seconds(math.ceil(solved.x[n + i] - 1e-6))
               for i, s in enumerate(sources) if solved.x[n + i] > 1e-6}
    trial = stnlib.STN(n)
    for c in candidate.constraints:
        lb, ub = c.lb, c.ub
        for s, delta in changes.items():
            if s.matches(c):
                lb, ub = (lb, ub + delta) if s.side is Side.UPPER else (lb - delta, ub)
        candidate.add_constraint(trial, c, lb=lb, ub=ub)
    return changes if changes and trial.is_consistent() else None

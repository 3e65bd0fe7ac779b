"""Relaxations: the smallest change of the user's bounds that makes a mission feasible.

Owns the one loosening search (exact, over integer ticks, for any monotone test), the loosening
of a source bound in a network, and the judge that re-plans the whole mission with a bound
loosened. It explains nothing itself (engine.explain) and never prints.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from fractions import Fraction

from engine.explain import SourceBound, bound_text, seconds_text
from engine.qsp import Conflict, PlanStatus, Relaxation
from engine.labels import GaveUp, Side, Timebase
from engine.tpn import TPN, ConstraintKind

__all__ = ["smallest_loosening", "relaxation", "loosened", "Judge",
           "KIND_RANK"]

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

    def explain(self, conflict: Conflict, sources: dict[SourceBound, Fraction],
                subject: str, keep_explanation: bool) -> Conflict:
        """``conflict`` with its smallest single relaxation over ``sources`` (each with a first
        guess, s) and, unless ``keep_explanation``, a one-sentence explanation."""
        found: list[tuple[tuple, SourceBound, Fraction]] = []
        complete = True
        timebase = self.timebase
        for source in sorted(sources, key=lambda s: KIND_RANK.get(s.kind, 4)):
            # Every instance of the source bound changes with it (3 waters share one duration):
            # a change is weighed by how many constraints it moves, so a later source need only
            # be searched up to the weight of the best change found so far.
            count = max(1, sum(source.matches(c) for c in self.tpn.constraints))
            limit = _limit(source, timebase)
            if found:
                limit = min(limit, timebase.ticks(min(entry[0] for entry in found)[0] / count))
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
                found.append(((change * count, KIND_RANK.get(source.kind, 4)), source, change))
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

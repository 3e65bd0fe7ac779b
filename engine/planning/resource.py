"""Unary-resource reasoning: requirements that need one attribute at different values in turn.

Owns a necessary condition checked before the ordering search: the requirements of a candidate
that need one attribute at pairwise different values cannot overlap, so within any window the
longest of each value, plus the least time between consecutive ones, must fit (an edge-finding
style bound). When every write of the attribute is made by an activity like the office's ``move``
(a transit value at its start, read as not that value just before, a place at its end), each value
but the initial one is also held from the start of the move that brings it: the move lasts at
least its lower bound and at least INSTANT, and starts at least INSTANT after the previous use
ends (docs/rmpl.md, "Unary
resources"). A violation proves the candidate infeasible at once; it does not search orderings.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from grammar import ast

from engine.planning.values import Value, format_value, same_value
from engine.planning.labels import BoundLabel, Label, Side
from engine.planning.support import Candidate
from engine.planning.tpn import Const, Episode, Fluent
from engine.planning.kinds import ConstraintKind

__all__ = ["Claim", "Overload", "unary_overload", "transit_value"]


@dataclass(frozen=True, slots=True)
class Claim:
    """A requirement that ``fluent`` be ``value`` from ``begin`` to ``finish`` (events), at least
    ``duration`` ticks long; the attribute is held for it from ``opens`` (``begin``, or the
    earliest start of a move that brings the value), at least ``lead`` ticks before ``begin``
    (``mover``'s lower bound, when that is the lead)."""

    episode: Episode
    begin: int
    finish: int
    value: Value
    duration: int  # ticks
    opens: int
    lead: int = 0  # ticks
    mover: Episode | None = None  # the move whose lower bound is the lead, if it is one

    @property
    def held(self) -> int:
        """The least time the attribute is held for this claim (ticks)."""
        return self.duration + self.lead


@dataclass(frozen=True, slots=True)
class Overload:
    """Requirements of ``fluent`` that cannot all fit between ``start`` and ``end`` (ticks from the
    mission start): ``work`` ticks of them, one value at a time. ``labels`` are the constraints
    on the tightest paths that bound the window and the claims' durations."""

    fluent: Fluent
    claims: tuple[Claim, ...]
    work: int
    start: int
    end: int
    labels: tuple[Label, ...]


def _claims(candidate: Candidate) -> dict[Fluent, list[Claim]]:
    ticks = candidate.timebase.ticks
    claims: dict[Fluent, list[Claim]] = {}
    for episode in candidate.episodes:
        for requirement in candidate.requirements_of(episode):
            if not requirement.positive:
                continue
            left, right = candidate.resolve(requirement.left), candidate.resolve(requirement.right)
            if isinstance(left, Const) and isinstance(right, Fluent):
                left, right = right, left
            if not (isinstance(left, Fluent) and isinstance(right, Const)):
                continue
            over_all = requirement.when is ast.When.OVER_ALL
            begin = episode.end if requirement.when is ast.When.AT_END else episode.start
            finish = episode.end if over_all else begin
            claims.setdefault(left, []).append(Claim(
                episode, begin, finish, right.value, ticks(episode.lb) if over_all else 0, begin))
    return claims


def transit_value(candidate: Candidate, fluent: Fluent) -> Value | None:
    """The value every writer of ``fluent`` sets at its start while it moves, or None.

    Each writer must write it at its start and one other value at its end, and require at its
    start that the attribute not be it: then the writes alternate, a transit value then its end
    value (docs/rmpl.md, "One thing at a time"), so no two such activities overlap.
    """
    by_episode: dict[int, list] = {}
    for write in candidate.writers.get(fluent, ()):
        by_episode.setdefault(write.episode.id, []).append(write)
    transit = None
    for writes in by_episode.values():
        episode = writes[0].episode
        starts = [w for w in writes if w.event == episode.start]
        ends = [w for w in writes if w.event == episode.end]
        if len(starts) != 1 or len(ends) != 1 or len(writes) != 2 or \
                same_value(starts[0].value, ends[0].value):
            return None
        value = starts[0].value
        if transit is not None and not same_value(value, transit):
            return None
        if not any(_forbids_at_start(candidate, episode, r, fluent, value)
                   for r in candidate.requirements_of(episode)):
            return None
        transit = value
    return transit


def _forbids_at_start(candidate: Candidate, episode: Episode, requirement, fluent: Fluent,
                      value: Value) -> bool:
    if requirement.positive or requirement.when is not ast.When.AT_START:
        return False
    sides = (candidate.resolve(requirement.left), candidate.resolve(requirement.right))
    return any(a == fluent and isinstance(b, Const) and same_value(b.value, value)
               for a, b in (sides, sides[::-1]))


def _held(candidate: Candidate, fluent: Fluent, claims: list[Claim],
          earliest: list) -> list[Claim]:
    """``claims`` with the moves that bring their values counted in (see transit_value)."""
    transit = transit_value(candidate, fluent)
    if transit is None or any(same_value(c.value, transit) for c in claims):
        return claims
    initial = candidate.tpn.initial.get(fluent)
    ticks, instant = candidate.timebase.ticks, candidate.instant
    brings: dict[str, list[Episode]] = {}
    for write in candidate.writers[fluent]:
        if write.event == write.episode.end:
            brings.setdefault(format_value(write.value), []).append(write.episode)
    held = []
    for claim in claims:
        moves = brings.get(format_value(claim.value))
        if moves and not (initial is not None and same_value(initial, claim.value)):
            # Which move brings the value is not decided yet: the earliest of them opens, the
            # shortest of them leads (its two writes of different values are an INSTANT apart).
            opens = min((m.start for m in moves), key=lambda event: earliest[event])
            shortest = min(moves, key=lambda m: m.lb)
            lead = max(ticks(shortest.lb), instant)
            claim = replace(claim, opens=opens, lead=lead,
                            mover=shortest if ticks(shortest.lb) >= instant else None)
        held.append(claim)
    return held


def unary_overload(candidate: Candidate) -> Overload | None:
    """The window in which the requirements of one attribute fall shortest, or None.

    The candidate's own network must be consistent. For each attribute needed at two or more
    values, every window from some claim's earliest start to some claim's latest finish is
    checked (O(n^2) per attribute).
    """
    by_fluent = {f: c for f, c in _claims(candidate).items()
                 if len({format_value(claim.value) for claim in c}) > 1}
    if not by_fluent:
        return None
    stn, start = candidate.stn, candidate.tpn.start
    latest = stn.distances_from(start)
    earliest = [-d for d in stn.distances_from(start, reverse=True)]
    worst: tuple = (0, None)  # the window short by the most
    for fluent, claims in by_fluent.items():
        # Two claimers of the fluent that also write it may see it differently at one instant
        # (an activity does not see its own write there), so no gap is then assumed.
        writes = any(e.fluent == fluent for c in claims for e in c.episode.effects)
        gap = 0 if writes else candidate.instant
        if not writes:
            claims = _held(candidate, fluent, claims, earliest)
        windows = [c for c in claims if earliest[c.opens] != float("-inf")
                   and latest[c.finish] != float("inf")]
        by_end = sorted(windows, key=lambda c: latest[c.finish])
        for first in sorted({earliest[c.opens] for c in windows}, reverse=True):
            longest: dict[str, int] = {}
            members: dict[str, Claim] = {}
            for claim in by_end:
                if earliest[claim.opens] < first:
                    continue
                key = format_value(claim.value)
                if claim.held >= longest.get(key, -1):
                    longest[key] = claim.held
                    members[key] = claim
                if len(longest) < 2:
                    continue
                work = sum(longest.values()) + (len(longest) - 1) * gap
                last = latest[claim.finish]
                if work - (last - first) > worst[0]:
                    worst = (work - (last - first), fluent, tuple(members.values()), work, first,
                             last)
    if worst[1] is None:
        return None
    _, fluent, members, work, first, last = worst
    return _overload(candidate, fluent, members, work, first, last, earliest, latest)


def _overload(candidate: Candidate, fluent: Fluent, claims: tuple[Claim, ...], work: int,
              first: int, last: int, earliest: list, latest: list) -> Overload:
    stn, start = candidate.stn, candidate.tpn.start
    opener = next(c for c in claims if earliest[c.opens] == first)
    closer = max(claims, key=lambda c: latest[c.finish])
    labels: list[Label] = list(stn.tightest_path(start, opener.opens, reverse=True))
    labels += stn.tightest_path(start, closer.finish)
    by_episode = {c.episode: c.id for c in candidate.constraints
                  if c.kind is ConstraintKind.EPISODE}
    labels += [BoundLabel(by_episode[c.episode.id], Side.LOWER) for c in claims if c.duration]
    labels += [BoundLabel(by_episode[c.mover.id], Side.LOWER) for c in claims if c.mover]
    return Overload(fluent, claims, work, first, last, tuple(labels))

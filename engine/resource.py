"""Unary-resource reasoning: requirements that need one attribute at different values in turn.

Owns a necessary condition checked before the ordering search: the requirements of a candidate
that need one attribute at pairwise different values cannot overlap, so within any window the
longest of each value, plus the least time between consecutive ones, must fit (an edge-finding
style bound). A violation proves the candidate infeasible at once; it does not search orderings.
"""

from __future__ import annotations

from dataclasses import dataclass

from grammar import ast

from engine.values import Value, format_value
from engine.labels import BoundLabel, Label, Side
from engine.support import Candidate
from engine.tpn import Const, ConstraintKind, Episode, Fluent

__all__ = ["Claim", "Overload", "unary_overload"]


@dataclass(frozen=True, slots=True)
class Claim:
    """A requirement that ``fluent`` be ``value`` from ``begin`` to ``finish`` (events), at least
    ``duration`` ticks long."""

    episode: Episode
    begin: int
    finish: int
    value: Value
    duration: int  # ticks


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
        for requirement in episode.requirements:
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
                episode, begin, finish, right.value, ticks(episode.lb) if over_all else 0))
    return claims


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
        windows = [c for c in claims if earliest[c.begin] != float("-inf")
                   and latest[c.finish] != float("inf")]
        by_end = sorted(windows, key=lambda c: latest[c.finish])
        for first in sorted({earliest[c.begin] for c in windows}, reverse=True):
            longest: dict[str, int] = {}
            members: dict[str, Claim] = {}
            for claim in by_end:
                if earliest[claim.begin] < first:
                    continue
                key = format_value(claim.value)
                if claim.duration >= longest.get(key, -1):
                    longest[key] = claim.duration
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
    opener = next(c for c in claims if earliest[c.begin] == first)
    closer = max(claims, key=lambda c: latest[c.finish])
    labels: list[Label] = list(stn.tightest_path(start, opener.begin, reverse=True))
    labels += stn.tightest_path(start, closer.finish)
    by_episode = {c.episode: c.id for c in candidate.constraints
                  if c.kind is ConstraintKind.EPISODE}
    labels += [BoundLabel(by_episode[c.episode.id], Side.LOWER) for c in claims if c.duration]
    return Overload(fluent, claims, work, first, last, tuple(labels))

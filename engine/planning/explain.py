"""Why a candidate failed, in words and numbers: the Conflict of each kind of Failure.

Owns the grouping of a negative cycle into the source bounds the user wrote (``SourceBound``),
the sentences with their figures, and the choices a conflict depends on (sound to learn: every
assignment that contains them fails the same way). Loosening bounds is engine.planning.relax's.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

from engine.planning import stn as stnlib
from engine.planning.values import bound_text, format_value
from engine.planning.qsp import Conflict, ConflictItem
from engine.planning.resource import Overload
from engine.planning.labels import BoundLabel, Failure, FailureKind, Label, Ordering, Side, Task
from engine.planning.support import Candidate
from engine.planning.tpn import TPN, Constraint, Fluent
from engine.planning.kinds import ConstraintKind

__all__ = ["SourceBound", "Analysis", "seconds_text", "analyse", "conflict_of",
           "excluded_writers"]


def seconds_text(value: Fraction | float) -> str:
    return f"{bound_text(value)} s"


@dataclass(frozen=True, slots=True)
class SourceBound:
    """One bound as the user wrote it: every constraint of this kind, span and text whose
    ``side`` is ``bound`` changes with it (3 waters share one duration). ``where`` is its
    file:line (or the reason of a bound from geometry); ``added`` marks an ordering the planner
    made, which the user cannot relax."""

    kind: ConstraintKind
    where: str
    text: str
    side: Side
    bound: Fraction | float
    added: bool = False

    def matches(self, c: Constraint) -> bool:
        upper = self.side is Side.UPPER
        return not self.added and (c.kind, c.source(upper), c.text) == \
            (self.kind, self.where, self.text) and (c.ub if upper else c.lb) == self.bound

    @staticmethod
    def of(tpn: TPN, label: Label, seconds) -> SourceBound:
        if isinstance(label, Ordering):
            return SourceBound(label.kind, f"{label.span.file}:{label.span.line}", label.text,
                               Side.LOWER, seconds(label.gap), True)
        c = tpn.constraints[label.constraint]
        upper = label.side is Side.UPPER
        return SourceBound(c.kind, c.source(upper), c.text, label.side, c.ub if upper else c.lb)


@dataclass(frozen=True, slots=True)
class Analysis:
    """A negative cycle explained: the conflict, its source bounds with how many constraints of
    each are on the cycle, and how much it is short by (s)."""

    conflict: Conflict
    groups: dict[SourceBound, int]
    deficit: Fraction


def _plural(text: str, count: int) -> str:
    return text if count == 1 else f"{count} {text}s"


def analyse(candidate: Candidate, labels: tuple[Label, ...]) -> Analysis:
    """Items, numbers and the choices of the constraints on a negative cycle."""
    tpn = candidate.tpn
    seconds = candidate.timebase.seconds
    groups: dict[SourceBound, int] = {}
    for label in labels:
        source = SourceBound.of(tpn, label, seconds)
        if source.side is Side.LOWER and source.bound == 0 and not source.added and \
                source.kind is not ConstraintKind.EPISODE:
            continue  # a bare "after" ordering: part of the cycle, nothing to relax
        groups[source] = groups.get(source, 0) + 1
    items = []
    for source, count in groups.items():
        lower = source.side is Side.LOWER
        relation, extent = (">=", "at least") if lower else ("<=", "at most")
        bound = seconds_text(source.bound)
        if source.kind is ConstraintKind.EPISODE:
            phrase = (f"{count} × {source.text} last{'s' if count == 1 else ''} {extent} {bound} "
                      "each" if count > 1 else f"{source.text} lasts {extent} {bound}")
        elif source.kind is ConstraintKind.PROGRAM:
            phrase = (f"{source.text} must last at least {bound}" if lower else
                      f"{source.text} allows at most {bound} between its start and end")
        else:
            phrase = f"{source.text}: {extent} {bound}"
        items.append(ConflictItem(source.where, f"{relation} {bound_text(source.bound)}", phrase,
                                  count))
    need_parts, allow_parts = [], []
    total_need = total_allow = Fraction(0)
    # The largest figures first: which of the cycle's edges comes first is arbitrary.
    for source, count in sorted(groups.items(), key=lambda entry: -entry[0].bound * entry[1]):
        amount = source.bound * count
        noun = _plural(source.text, count)
        if source.side is Side.LOWER:
            total_need += amount
            if source.kind is ConstraintKind.EPISODE:
                need_parts.append(f"the {noun} need{'s' if count == 1 else ''} at least "
                                  f"{seconds_text(amount)}")
            elif source.kind in (ConstraintKind.THREAT, ConstraintKind.CAUSAL_LINK):
                need_parts.append(f"the {source.kind.value} ordering [{source.text}] needs "
                                  f"{seconds_text(amount)}")
            else:
                need_parts.append(f"{source.text} needs at least {seconds_text(amount)}")
        else:
            total_allow += amount
            if source.kind is ConstraintKind.PROGRAM:
                allow_parts.append(f"{source.text} allows at most {seconds_text(amount)} between "
                                   "its start and end")
            elif source.kind is ConstraintKind.EPISODE:
                allow_parts.append(f"the {noun} may last at most {seconds_text(amount)}")
            else:
                allow_parts.append(f"{source.text} allows at most {seconds_text(amount)}")
    needed = " and ".join(need_parts) or "the orderings need 0 s"
    allowed = " and ".join(allow_parts) or "nothing allows more"
    deficit = total_need - total_allow
    explanation = f"{needed}, but {allowed} (short by {seconds_text(deficit)})"
    if all(isinstance(label, BoundLabel) for label in labels):
        guards = minimise(candidate, frozenset().union(
            *(tpn.constraints[label.constraint].guard for label in labels)))
    else:
        # The planner's orderings come from requirements of the assignment's activities.
        guards = candidate.assignment
    return Analysis(Conflict(tuple(items), explanation, None, guards), groups, deficit)


def minimise(candidate: Candidate, guards: frozenset[tuple[int, int]]
             ) -> frozenset[tuple[int, int]]:
    """Drop each choice whose constraints the inconsistency does not need (deletion filter).

    Sound because adding constraints never restores consistency: if the network of the
    constraints allowed by a subset is inconsistent, every assignment containing it fails.
    """
    kept = set(guards)
    for item in sorted(guards):
        trial_guards = frozenset(kept - {item})
        trial = stnlib.STN(len(candidate.tpn.events))
        for c in candidate.tpn.constraints:
            if c.guard <= trial_guards:
                candidate.add_constraint(trial, c)
        if not trial.is_consistent():
            kept.discard(item)
    return frozenset(kept)


def excluded_writers(candidate: Candidate, fluents: set[Fluent]) -> frozenset[tuple[int, int]]:
    """For every episode of the whole network that writes one of ``fluents`` but is not in this
    candidate, one choice of the candidate that leaves it out: with these in a conflict, no
    assignment that contains it gains a producer this one lacked."""
    assignment = dict(candidate.assignment)
    found = set()
    for episode in candidate.tpn.episodes:
        if episode.guard <= candidate.assignment or \
                not any(effect.fluent in fluents for effect in episode.effects):
            continue
        for choice, alternative in sorted(episode.guard):
            if choice in assignment and assignment[choice] != alternative:
                found.add((choice, assignment[choice]))
                break
    return frozenset(found)


def _requirement_conflict(candidate: Candidate, failure: Failure) -> Conflict:
    episode, requirement = failure.episode, failure.requirement
    where = f"{requirement.span.file}:{requirement.span.line}"
    fluents = {t for t in (requirement.left, requirement.right) if isinstance(t, Fluent)}
    choices = episode.guard | excluded_writers(candidate, fluents)
    if failure.kind is FailureKind.NO_VALUE:
        missing = next(t for t in (requirement.left, requirement.right)
                       if candidate.resolve(t) is None)
        return Conflict((ConflictItem(where, str(requirement),
                                      f"{episode.text} reads {missing}, which has no value"),),
                        f"{episode.text} requires {requirement}, but nothing gives {missing} a "
                        "value: it is not set in the initial state and no activity sets it",
                        None, choices)
    left, right = candidate.resolve(requirement.left), candidate.resolve(requirement.right)
    return Conflict((ConflictItem(where, str(requirement),
                                  f"{episode.text} requires {requirement}"),),
                    f"{episode.text} requires {requirement}, which never holds: "
                    f"{requirement.left} = {left} and {requirement.right} = {right} in the "
                    "initial state and no activity of the sketch changes them (the planner "
                    "never invents activities)", None, choices)


def users(candidate: Candidate, fluent: Fluent) -> str:
    """``3 waters and 3 moves``: the activities reading, then those writing, ``fluent``."""
    readers = [e.activity for e in candidate.episodes
               if any(fluent in (r.left, r.right) for r in e.requirements)]
    writers = [e.activity for e in candidate.episodes
               if any(x.fluent == fluent for x in e.effects) and e.activity not in readers]
    counts: dict[str, int] = {}
    for activity in readers + writers:
        counts[activity] = counts.get(activity, 0) + 1
    return " and ".join(_plural(activity, count) for activity, count in counts.items())


def _search_conflict(candidate: Candidate, failure: Failure) -> Conflict:
    task: Task = failure.task
    where = f"{task.span.file}:{task.span.line}"
    reads = {term for e in task.episodes for r in e.requirements if r.span == task.span
             for term in (r.left, r.right) if isinstance(term, Fluent)} | {task.fluent}
    if len(failure.involved) == 1:
        # Only this decision failed, against the candidate's own network.
        choices = frozenset().union(*(e.guard for e in task.episodes))
        for cycle in failure.cycles:
            choices |= frozenset().union(*(candidate.tpn.constraints[label.constraint].guard
                                           for label in cycle if isinstance(label, BoundLabel)))
        choices |= excluded_writers(candidate, reads)
    else:
        choices = candidate.assignment
    if not task.options:
        elsewhere = sorted({f"{e.span.file}:{e.span.line}" for e in candidate.tpn.episodes
                            if not e.guard <= candidate.assignment
                            and any(x.fluent in reads for x in e.effects)})
        if elsewhere:
            # Activities of the branches not taken write what it reads: the sketch can make it
            # true, this choice of branches cannot.
            return Conflict((ConflictItem(where, "no producer",
                                          f"{task.text}, but no activity of the branches chosen "
                                          "and not the initial state makes it true"),),
                            f"{task.text}, but no activity of the branches chosen and not the "
                            "initial state makes it true (activities of other branches write "
                            f"what it reads: {', '.join(elsewhere)})", None, choices)
        return Conflict((ConflictItem(where, "no producer",
                                      f"{task.text}, but no activity of the sketch and not the "
                                      "initial state makes it true"),),
                        f"{task.text}, but nothing in the sketch or the initial state makes it "
                        "true (the planner never invents activities)", None, choices)
    analyses = [analyse(candidate, cycle) for cycle in failure.cycles]
    items = tuple(dict.fromkeys(item for a in analyses for item in a.conflict.items))
    details = (f"{task.text}; every way to satisfy it fails:",) + tuple(
        f"option {number}: {a.conflict.explanation}" for number, a in enumerate(analyses, 1))
    threat = any(o.kind is ConstraintKind.THREAT for option in task.options for o in option)
    subject = (f"serialised because they all use {task.fluent}, the "
               f"{users(candidate, task.fluent)}" if threat else
               f"ordered so that {task.text}, the {users(candidate, task.fluent)} that use "
               f"{task.fluent}")
    return Conflict(items, f"{subject} do not fit their bounds", None, choices, details)


def _overload_conflict(candidate: Candidate, overload: Overload) -> Conflict:
    seconds = candidate.timebase.seconds
    analysis = analyse(candidate, overload.labels)
    values = len({format_value(c.value) for c in overload.claims})
    counts: dict[str, int] = {}
    for claim in overload.claims:
        counts[claim.episode.activity] = counts.get(claim.episode.activity, 0) + 1
    noun = " and ".join(_plural(activity, n) for activity, n in counts.items())
    window = seconds(overload.end - overload.start)
    work = seconds(overload.work)
    explanation = (f"{noun} need {overload.fluent} at {values} different values, one at a time: "
                   f"at least {seconds_text(work)} of work in a {seconds_text(window)} window "
                   f"(from {seconds_text(seconds(overload.start))} to "
                   f"{seconds_text(seconds(overload.end))} after the start; short by "
                   f"{seconds_text(work - window)})")
    details = (f"the activities that use {overload.fluent} are the "
               f"{users(candidate, overload.fluent)}",)
    choices = analysis.conflict.choices | frozenset().union(
        *(c.episode.guard for c in overload.claims))
    if any(c.lead for c in overload.claims):
        # The moves counted in hold only while every writer of the attribute is a move, and
        # the earliest of them opens the window: the writers present, and those left out,
        # belong to the conflict.
        choices |= frozenset().union(
            *(w.episode.guard for w in candidate.writers[overload.fluent]))
        choices |= excluded_writers(candidate, {overload.fluent})
    return Conflict(analysis.conflict.items, explanation, None, choices, details)


def conflict_of(candidate: Candidate, failure: Failure) -> Conflict:
    """The Conflict that explains ``failure`` (without a relaxation: engine.planning.relax adds it)."""
    if failure.kind is FailureKind.TEMPORAL:
        return analyse(candidate, failure.cycle).conflict
    if failure.kind in (FailureKind.NO_VALUE, FailureKind.NEVER_HOLDS):
        return _requirement_conflict(candidate, failure)
    if failure.kind is FailureKind.OVERLOAD:
        return _overload_conflict(candidate, failure.overload)
    if failure.kind is FailureKind.UNCONTROLLABLE:
        verdict = failure.verdict
        contingent = [e for e in candidate.episodes if e.contingent]
        items = tuple(ConflictItem(f"{e.span.file}:{e.span.line}",
                                   f"[{bound_text(e.lb)}, {bound_text(e.ub)}]",
                                   f"{e.text} lasts as long as nature decides")
                      for e in contingent)
        return Conflict(items, f"the plan is not controllable: {verdict.reason}", None,
                        candidate.assignment)
    return _search_conflict(candidate, failure)

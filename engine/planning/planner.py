"""Kirk: schedule a TPN sketch by choosing branches, linking requirements and ordering threats.

Owns the choice search (best-first over choice assignments with an admissible bound on the reward
for nested choices of any sign, pruned by the conflicts learned from every failed candidate) and
the QSP of the plan found. Support and threats are engine.planning.support's, the unary-resource bound
engine.planning.resource's, explanations engine.planning.explain's and relaxations engine.planning.relax's. It never
invents activities and never prints.
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass, replace
from fractions import Fraction

import numpy as np

from engine.planning import stn as stnlib
from engine.planning import stnu
from engine.planning.explain import SourceBound, analyse, conflict_of, excluded_writers
from engine.planning.qsp import (QSP, CausalLink, ChosenBranch, Conflict, ConflictItem,
                                 EventWindow, PlanResult, PlannedConstraint)
from engine.planning.kinds import PlanStatus, ConstraintKind, Control
from engine.planning.relax import KIND_RANK, Judge, Outcome, bound_set, relaxation
from engine.planning.resource import unary_overload
from engine.planning.labels import (INSTANT, BoundLabel, Failure, FailureKind, GaveUp, Ordering,
                                    Side, Timebase)
from engine.planning.support import Candidate
from engine.planning.tpn import TPN, Choice, Const
from engine.planning.values import bound_text

__all__ = ["INSTANT", "plan"]

# Beyond this many events the QSP carries no dispatchable network (all-pairs bounds are dense).
_DISPATCHABLE_UP_TO = 150
# How many orderings each trial of the conflict-shrinking deletion filter may try.
_SHRINK_ATTEMPTS = 2_000
# Beyond this many events dynamic controllability is not checked (the reductions are dense).


def _where(span) -> str:
    return f"{span.file}:{span.line}"


class _Rewards:
    """The best reward each choice could still add, counting a nested choice only under the
    alternative that holds it (so the bound is admissible for rewards of any sign)."""

    def __init__(self, tpn: TPN) -> None:
        self.choices = tpn.choices
        children: dict[tuple[int, int], list[Choice]] = {}
        for choice in tpn.choices:
            if choice.guard:
                # Ancestors are numbered before their descendants: the parent has the largest id.
                children.setdefault(max(choice.guard), []).append(choice)
        self.best: dict[int, Fraction | float] = {}
        for choice in reversed(tpn.choices):
            values = [a.reward + sum((self.best[c.id] for c in children.get((choice.id, a.index),
                                                                           ())), Fraction(0))
                      for a in choice.alternatives if a.allowed]
            self.best[choice.id] = max(values) if values else -math.inf

    def bound(self, assignment: frozenset[tuple[int, int]]) -> Fraction | float:
        """What the choices still open under ``assignment`` could add at best."""
        assigned = {c for c, _ in assignment}
        return sum((self.best[c.id] for c in self.choices
                    if c.id not in assigned and c.guard <= assignment), Fraction(0))


def _assignments(tpn: TPN, learned: list[Conflict]):
    """Complete choice assignments, best total reward first (A* with an exact optimistic bound).

    A partial assignment that contains a learned conflict is dropped with all its completions.
    """
    rewards = _Rewards(tpn)
    counter = itertools.count()
    # Among equal estimates the deepest partial assignment first: with equal rewards the search
    # dives to a candidate, and the conflict it teaches prunes the siblings, instead of opening
    # every partial assignment level by level (2**n of them for n binary choices).
    heap = [(-rewards.bound(frozenset()), 0, next(counter), Fraction(0), frozenset())]
    while heap:
        estimate, _, _, reward, assignment = heapq.heappop(heap)
        if estimate == math.inf:
            return  # some choice open here has no alternative that can be taken
        if any(conflict.choices <= assignment for conflict in learned):
            continue
        assigned = {c for c, _ in assignment}
        pending = [c for c in tpn.choices if c.id not in assigned and c.guard <= assignment]
        if not pending:
            yield reward, assignment
            continue
        choice = pending[0]
        for alternative in choice.alternatives:
            if alternative.allowed:
                child = assignment | {(choice.id, alternative.index)}
                child_reward = reward + alternative.reward
                heapq.heappush(heap, (-(child_reward + rewards.bound(child)), -len(child),
                                      next(counter), child_reward, child))


def _attempt(candidate: Candidate, control: Control = Control.DYNAMIC) -> None:
    """Plan one candidate: its network, its requirements, the resource bound, the search, and
    the controllability ``control`` asks for."""
    candidate.check_network()
    tasks = candidate.requirements()
    overload = unary_overload(candidate)
    if overload is not None:
        raise Failure(FailureKind.OVERLOAD, overload=overload)
    candidate.support(tasks)
    if control is Control.CONSISTENT or not any(e.contingent for e in candidate.episodes):
        return
    active = set(candidate.active_events)
    strong, dynamic = _controllability(candidate, active, detailed=True)
    verdict = strong if control is Control.STRONG else dynamic
    if not verdict.controllable:
        raise Failure(FailureKind.UNCONTROLLABLE, verdict=verdict)


def _reads(tpn: TPN, assignment: frozenset[tuple[int, int]]) -> set:
    return {term for e in tpn.episodes if e.guard <= assignment for r in e.requirements
            for term in (r.left, r.right) if not isinstance(term, Const)}


def _shrink(candidate: Candidate, max_attempts: int,
            control: Control) -> frozenset[tuple[int, int]]:
    """A small conflict for a candidate whose ordering search failed (deletion filter).

    A part ``S`` of the assignment that fails on its own is a conflict once every writer of what
    its requirements read is in ``S`` already (a larger assignment then only adds requirements,
    constraints and threats, which never help) and the writers outside the assignment are kept
    out by choices of it (``excluded_writers``).
    """
    tpn, assignment = candidate.tpn, candidate.assignment
    kept = set(assignment)
    for pair in sorted(assignment):
        if pair not in kept:
            continue
        trial = frozenset(kept - {pair})
        trial = frozenset(p for p in trial if tpn.choices[p[0]].guard <= trial)
        reads = _reads(tpn, trial)
        if any(e.guard <= assignment and not e.guard <= trial and
               any(x.fluent in reads for x in e.effects) for e in tpn.episodes):
            continue
        try:
            _attempt(Candidate(tpn, trial, candidate.timebase, max_attempts), control)
        except Failure:
            kept = set(trial)
        except GaveUp:
            continue
    found = frozenset(kept)
    return found | excluded_writers(candidate, _reads(tpn, found))


def _cycles(failure: Failure) -> tuple[tuple, ...] | None:
    """The negative cycles a failure closed (None: it is not one of a cycle)."""
    if failure.kind is FailureKind.TEMPORAL:
        return (failure.cycle,)
    if failure.kind is FailureKind.SEARCH:
        return failure.cycles
    return None


def _focused(candidate: Candidate, failure: Failure,
             control: Control) -> frozenset[tuple[int, int]] | None:
    """A conflict that names only the choices a failure's cause depends on, or None.

    The cause is the episodes that the planner's orderings on the failure's cycles join and
    those of the decisions it made, with the program's constraints on the cycles. The conflict
    is their choices and, for every activity of the whole network that writes what their
    requirements read, the choices that put it in the candidate or keep it out. It is proven by planning those choices with only
    the cause's requirements checked: every assignment that contains them has the same writers
    of what those requirements read and only more constraints, requirements and threats, so it
    fails too.
    """
    tpn, assignment = candidate.tpn, candidate.assignment
    cycles = _cycles(failure)
    if cycles is None:
        return None
    # The planner's orderings on a cycle come from requirements of the episodes they join; the
    # program's constraints on it only add their choices.
    ends = {end for cycle in cycles for label in cycle if isinstance(label, Ordering)
            for end in (label.start, label.end)}
    cause = {e.id: e for e in candidate.episodes if e.start in ends or e.end in ends}
    for task in (*failure.involved, *((failure.task,) if failure.task else ())):
        cause.update((e.id, e) for e in task.episodes)
    choices: set[tuple[int, int]] = set()
    for episode in cause.values():
        choices |= episode.guard
    for cycle in cycles:
        for label in cycle:
            if isinstance(label, BoundLabel):
                choices |= tpn.constraints[label.constraint].guard
    reads = {term for e in cause.values() for r in e.requirements
             for term in (r.left, r.right) if not isinstance(term, Const)}
    chosen = dict(assignment)
    for writer in tpn.episodes:
        if not any(x.fluent in reads for x in writer.effects):
            continue
        if writer.guard <= assignment:
            choices |= writer.guard
            continue
        choice = next((c for c, a in sorted(writer.guard) if c in chosen and chosen[c] != a),
                      None)
        if choice is None:
            return None
        choices |= {(choice, chosen[choice])} | tpn.choices[choice].guard
    trial = frozenset(choices)
    if trial == assignment:
        return None
    proof = Candidate(tpn, trial, candidate.timebase, candidate.max_attempts,
                      checked=frozenset(cause))
    try:
        _attempt(proof, control)
    except Failure:
        return trial
    except GaveUp:
        return None
    return None


@dataclass(slots=True)
class _Run:
    """What one run of the choice search ends with; ``failure`` explains the first failure."""

    status: PlanStatus
    candidate: Candidate | None
    reward: Fraction
    failure: tuple[Candidate, Failure, Conflict] | None
    learned: list[Conflict]
    candidates: int
    attempts: int
    limit: str = ""


def _solve(tpn: TPN, max_candidates: int, max_attempts: int,
           total_attempts: float = math.inf, control: Control = Control.DYNAMIC) -> _Run:
    """The choice search, candidate by candidate, within the budgets (no QSP is built)."""
    timebase = Timebase.of(tpn)
    learned: list[Conflict] = []
    first = None
    candidates = attempts = 0
    for reward, assignment in _assignments(tpn, learned):
        if candidates >= max_candidates:
            return _Run(PlanStatus.GAVE_UP, None, Fraction(0), first, learned, candidates,
                        attempts, f"{max_candidates} choice assignments tried (max_candidates)")
        if attempts >= total_attempts:
            return _Run(PlanStatus.GAVE_UP, None, Fraction(0), first, learned, candidates,
                        attempts, "the orderings budget of the relaxation search")
        candidates += 1
        budget = min(max_attempts, total_attempts - attempts)
        candidate = Candidate(tpn, assignment, timebase, budget)
        try:
            _attempt(candidate, control)
        except Failure as failure:
            attempts += max(candidate.attempts, 1)
            conflict = conflict_of(candidate, failure)
            if len(conflict.choices) > 1 and conflict.choices == assignment:
                focused = _focused(candidate, failure, control)
                conflict = replace(conflict, choices=focused if focused is not None else
                                   _shrink(candidate, _SHRINK_ATTEMPTS, control))
            if first is None:
                first = (candidate, failure, conflict)
            learned.append(conflict)
            if not conflict.choices:
                return _Run(PlanStatus.INFEASIBLE, None, Fraction(0), (candidate, failure,
                            conflict), learned, candidates, attempts)
            continue
        except GaveUp as stop:
            return _Run(PlanStatus.GAVE_UP, None, Fraction(0), first, learned, candidates,
                        attempts + candidate.attempts, stop.limit)
        return _Run(PlanStatus.OK, candidate, reward, None, learned, candidates,
                    attempts + candidate.attempts)
    if first is None:
        # No candidate at all: some choice has no alternative whose guard holds.
        blocked = [c for c in tpn.choices if not any(a.allowed for a in c.alternatives)]
        conflict = Conflict(
            tuple(ConflictItem(_where(c.span), "guards", "no alternative of this choice has a "
                               "guard that holds in the initial state") for c in blocked),
            "no alternative can be taken at " + ", ".join(_where(c.span) for c in blocked)
            + ": every guard is false in the initial state", None, frozenset())
        return _Run(PlanStatus.INFEASIBLE, None, Fraction(0), None, [conflict], candidates,
                    attempts)
    return _Run(PlanStatus.INFEASIBLE, None, Fraction(0), first, learned, candidates, attempts)


def _relaxed(tpn: TPN, run: _Run, max_candidates: int, max_attempts: int,
             relax_attempts: int, control: Control) -> Conflict:
    """The explaining conflict of an infeasible run with its smallest single relaxation."""
    candidate, failure, conflict = run.failure
    if failure.kind is FailureKind.TEMPORAL:
        analyses = [analyse(candidate, failure.cycle)]
    elif failure.kind is FailureKind.OVERLOAD:
        overload = failure.overload
        shortfall = candidate.timebase.seconds(overload.work - overload.end + overload.start)
        analyses = [replace(analyse(candidate, overload.labels), deficit=shortfall)]
    elif failure.kind is FailureKind.SEARCH:
        analyses = [analyse(candidate, cycle) for cycle in failure.cycles]
    else:
        return conflict
    if not analyses:
        return conflict
    # The cycle's shortfall shared by its instances: the least loosening that could close it,
    # a good first probe.
    sources: dict[SourceBound, Fraction] = {}
    for analysis in analyses:
        for source, members in analysis.groups.items():
            if source.added or (source.side is Side.LOWER and source.bound <= 0):
                continue
            guess = analysis.deficit / members if analysis.deficit > 0 else INSTANT
            sources[source] = min(sources.get(source, guess), guess)

    # The mission's own deadlines may close a cycle the deepest decision did not show.
    for c in candidate.constraints:
        if c.kind is ConstraintKind.PROGRAM and c.ub != math.inf:
            source = SourceBound(c.kind, c.source(True), c.text, Side.UPPER, c.ub)
            sources.setdefault(source, INSTANT)

    def solve(loosened: TPN, budget: float) -> Outcome:
        outcome = _solve(loosened, max_candidates, max_attempts, budget, control)
        return Outcome(outcome.status, outcome.attempts)

    judge = Judge(tpn, solve, relax_attempts)
    subject = conflict.explanation.removesuffix(" do not fit their bounds")
    explained = judge.explain(conflict, sources, subject,
                              keep_explanation=failure.kind is not FailureKind.SEARCH)
    return replace(explained, relaxations=_relaxations(candidate, judge, explained))


def _relaxations(candidate: Candidate, judge: Judge, conflict: Conflict) -> tuple:
    """The single relaxation when there is one; else the network's least total loosening of
    several bounds, when the whole mission plans with it."""
    if conflict.relaxation is not None:
        return (conflict.relaxation,)
    changes = bound_set(candidate)
    try:
        if not changes or not judge.feasible_with(changes):
            return ()
    except GaveUp:
        return ()
    return tuple(relaxation(s, delta) for s, delta in sorted(
        changes.items(), key=lambda entry: (KIND_RANK.get(entry[0].kind, 4), entry[0].where)))


def plan(tpn: TPN, *, max_candidates: int = 1000, max_attempts: int = 2_000_000,
         relax_attempts: int = 100_000, controllability: Control = Control.DYNAMIC
         ) -> PlanResult:
    """Plan a TPN: choose branches, link every requirement to a producer, order every threat.

    Parameters
    ----------
    tpn
        The expanded sketch (engine.planning.tpn.expand).
    max_candidates
        How many complete choice assignments to try before giving up.
    max_attempts
        How many orderings the link-and-threat search may try per candidate.
    relax_attempts
        How many orderings, over all its planner runs, the search for the smallest relaxation
        of a failed ordering search may try (it re-plans the mission with one bound loosened).
    controllability
        What a plan with contingent durations must be (``Control``); the QSP reports strong and
        dynamic controllability either way. A candidate that falls short is a conflict like any
        other, so its choices are pruned.

    Returns
    -------
    PlanResult
        ``OK`` with the QSP of the best-rewarded feasible assignment; ``INFEASIBLE`` with the
        Conflict of the best-rewarded candidate when every assignment fails (proven); ``GAVE_UP``
        when a budget ran out first (its conflict says which, and claims nothing unproven).

    Examples
    --------
    >>> from grammar.parse import parse
    >>> from engine.planning.domain import build_domain
    >>> from engine.planning.tpn import expand
    >>> d = build_domain([parse('''(define-control-program go () (declare (primitive)
    ...   (duration (simple :lower-bound 1.1 :upper-bound 4))))
    ... (define-control-program main () (with-temporal-constraint
    ...   (simple-temporal :upper-bound 2.1) (sequence (go) (go))))''', "m.rmpl")])
    >>> result = plan(expand(d))
    >>> result.status.value
    'infeasible'
    >>> print(result.conflict.explanation)  # doctest: +NORMALIZE_WHITESPACE
    the 2 gos need at least 2.2 s, but main allows at most 2.1 s between its start and end
    (short by 0.1 s)
    >>> print(result.conflict.relaxation.text)  # one edit of 0.05 s, not 0.1 s (docs/rmpl.md)
    lower the lower bound of go (m.rmpl:2) from 1.1 to 1.05
    """
    control = controllability
    run = _solve(tpn, max_candidates, max_attempts, control=control)
    if run.status is PlanStatus.OK:
        return PlanResult(PlanStatus.OK, build_qsp(run.candidate, run.reward), None,
                          tuple(run.learned), run.candidates)
    learned = run.learned
    if run.status is PlanStatus.GAVE_UP:
        tried = f"{run.candidates} choice assignment{'s' if run.candidates != 1 else ''}"
        text = f"gave up before deciding: {run.limit} ran out after {tried}"
        if run.failure is not None:
            text += f"; the first failed because {run.failure[2].explanation}"
        items = () if run.failure is None else run.failure[2].items
        choices = frozenset() if run.failure is None else run.failure[2].choices
        return PlanResult(PlanStatus.GAVE_UP, None, Conflict(items, text, None, choices),
                          tuple(learned), run.candidates)
    if run.failure is None:
        return PlanResult(PlanStatus.INFEASIBLE, None, learned[0], tuple(learned),
                          run.candidates)
    conflict = run.failure[2]
    final = _relaxed(tpn, run, max_candidates, max_attempts, relax_attempts, control)
    learned = [final if k is conflict else k for k in learned]
    return PlanResult(PlanStatus.INFEASIBLE, None, final, tuple(learned), run.candidates)


# ------------------------------------------------------------------ the plan


def build_qsp(candidate: Candidate, reward: Fraction) -> QSP:
    """The QSP of a planned candidate: exact windows (s) from its network, every constraint."""
    tpn, timebase = candidate.tpn, candidate.timebase
    seconds = timebase.seconds
    latest = candidate.stn.distances_from(tpn.start)
    earliest = candidate.stn.distances_from(tpn.start, reverse=True)
    active = set(candidate.active_events)
    events = tuple(EventWindow(e.id, e.name, float(seconds(-earliest[e.id])) + 0.0,
                               float(seconds(latest[e.id])) + 0.0)
                   for e in tpn.events if e.id in active)
    episodes = tuple(candidate.episodes)
    constraints = [PlannedConstraint(c.start, c.end, c.lb, c.ub, c.kind,
                                     c.source(upper=bool(c.upper_reason)), c.text)
                   for c in candidate.constraints]
    constraints += [PlannedConstraint(o.start, o.end, seconds(o.gap), math.inf, o.kind,
                                      _where(o.span), o.text) for o in candidate.added]
    links = tuple(CausalLink(link.producer, link.consumer.id, link.requirement)
                  for link in candidate.links)
    chosen = tuple(ChosenBranch(c, a, _where(tpn.choices[c].alternatives[a].span))
                   for c, a in sorted(candidate.assignment))
    dispatchable = None
    if len(active) <= _DISPATCHABLE_UP_TO:
        dispatchable = _dispatchable(candidate, active)
    strong, dynamic = _controllability(candidate, active)
    return QSP(tpn.program, tpn.start, tpn.end, events, episodes, tuple(constraints), links,
               chosen, reward, dispatchable, strong, dynamic)


def _controllability(candidate: Candidate, active: set[int], detailed: bool = False):
    """Strong and dynamic controllability of the plan when some duration is contingent: the
    verdicts (``detailed``) or whether each held (None: no contingent duration)."""
    contingent = {e.id for e in candidate.episodes if e.contingent}
    if not contingent:
        return None, None
    seconds = candidate.timebase.seconds
    index = {event: i for i, event in enumerate(sorted(active))}
    # Exact seconds (Fractions) throughout: a float would merge 2**53 and 2**53 + 1.
    requirements = [stnu.RequirementLink(index[c.start], index[c.end], c.lb, c.ub, c.text)
                    for c in candidate.constraints if c.episode not in contingent]
    requirements += [stnu.RequirementLink(index[o.start], index[o.end], seconds(o.gap),
                                          None, o.text) for o in candidate.added]
    links = [stnu.ContingentLink(index[e.start], index[e.end], e.lb, e.ub,
                                 f"the contingent duration of {e.text} ({_where(e.span)}, "
                                 f"[{bound_text(e.lb)}, {bound_text(e.ub)}] s)")
             for e in candidate.episodes if e.id in contingent]
    strong = stnu.strongly_controllable(len(index), requirements, links)
    dynamic = stnu.dynamically_controllable(len(index), requirements, links)
    if detailed:
        return strong, dynamic
    return strong.controllable, dynamic.controllable


def _dispatchable(candidate: Candidate, active: set[int]) -> stnlib.DispatchableNetwork:
    """The minimal dispatchable network of the active events, computed exactly in ticks and
    given in seconds (as the QSP prints it)."""
    order = sorted(active)
    index = {event: i for i, event in enumerate(order)}
    compact = stnlib.STN(len(order))
    for edge in candidate.stn.edges:
        compact.add(index[edge.x], index[edge.y], edge.weight)
    network = stnlib.minimal_dispatchable(compact)
    per_second = candidate.timebase.per_second
    return stnlib.DispatchableNetwork(
        network.leader, np.array([float(Fraction(o) / per_second) for o in network.offset]),
        tuple(replace(e, weight=float(Fraction(e.weight) / per_second)) for e in network.edges))

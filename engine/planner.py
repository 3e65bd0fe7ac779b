"""Kirk: schedule a TPN sketch by choosing branches, linking requirements and ordering threats.

Owns the search (best-first over choice assignments with conflict learning, then causal links and
threat resolution with chronological backtracking, each step checked incrementally in the STN) and
the explanation of failures, with the smallest single relaxation (found by re-planning with one
source bound loosened when the ordering search fails). It never invents activities, never prints.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field, replace

from grammar import ast

from engine import stn as stnlib
from engine.domain import Value, format_value, same_value
from engine.qsp import (QSP, CausalLink, ChosenBranch, Conflict, ConflictItem, EventWindow,
                        PlanResult, PlanStatus, PlannedConstraint, PlannedEpisode, Relaxation)
from engine.tpn import TPN, Condition, Const, Constraint, ConstraintKind, Episode, Fluent

__all__ = ["INSTANT", "plan"]

INSTANT = 0.001
"""The shortest time between two writes of one attribute (s): a threat demoted before a producer
must end at least this long before it, so two writes never share an instant."""

# Beyond this many events the QSP carries no dispatchable network (all-pairs bounds are dense).
_DISPATCHABLE_UP_TO = 150
# Beyond this many events dynamic controllability is not checked (the reductions are dense).
_DYNAMIC_CHECK_UP_TO = 200
_KIND_RANK = {ConstraintKind.PROGRAM: 0, ConstraintKind.DELAY: 1, ConstraintKind.SEQUENCE: 2,
              ConstraintKind.PARALLEL: 2, ConstraintKind.CHOICE: 2, ConstraintKind.EPISODE: 3}


def _where(span: ast.Span) -> str:
    return f"{span.file}:{span.line}"


def _seconds(value: float) -> str:
    return f"{value:g} s"


def _relaxation(span: ast.Span, text: str, side: str, bound: float,
                delta: float) -> Relaxation:
    """Loosen the ``side`` bound written at ``span`` by ``delta``."""
    new = bound + delta if side == "ub" else bound - delta
    what, verb = ("upper", "raise") if side == "ub" else ("lower", "lower")
    return Relaxation(_where(span), f"{'<=' if side == 'ub' else '>='} {bound:g}", bound, new,
                      f"{verb} the {what} bound of {text} ({_where(span)}) from {bound:g} to "
                      f"{new:g}")


@dataclass(frozen=True, slots=True)
class _Added:
    """A constraint the planner adds: ``lb <= t_end - t_start`` (no upper bound)."""

    start: int
    end: int
    lb: float
    kind: ConstraintKind
    text: str
    span: ast.Span


@dataclass(frozen=True, slots=True)
class _Producer:
    event: int
    episode: int | None  # None: the initial state
    value: Value


@dataclass(frozen=True, slots=True)
class _Link:
    fluent: Fluent
    producer: _Producer
    consumer: Episode
    begin: int
    finish: int
    condition: Condition


@dataclass(slots=True)
class _Task:
    """A decision: its options are lists of (start, end, lb, kind, text) orderings to add.

    ``fluent`` is the attribute the decision is about (what the activities contend for).
    """

    text: str
    options: list[list[tuple[int, int, float, ConstraintKind, str]]]
    span: ast.Span
    fluent: Fluent
    links: list[list[_Link]] = field(default_factory=list)


@dataclass(frozen=True, slots=True)
class _Analysis:
    """A negative cycle explained: the conflict, its source groups and how much it is short by."""

    conflict: Conflict
    groups: dict[tuple, list]
    deficit: float


@dataclass(frozen=True, slots=True)
class _Source:
    """A source bound to loosen: every TPN constraint of this kind, span and text whose bound on
    ``side`` ("lb" or "ub") is ``bound`` changes with it; ``guess`` is where the search starts."""

    kind: ConstraintKind
    span: ast.Span
    text: str
    side: str
    bound: float
    guess: float

    def matches(self, c: Constraint) -> bool:
        return (c.kind, c.span, c.text) == (self.kind, self.span, self.text) and \
            (c.ub if self.side == "ub" else c.lb) == self.bound


@dataclass(frozen=True, slots=True)
class _Contention:
    """Why a link-and-threat search failed: ``subject`` names the activities that contend for
    one attribute; ``sources`` are the source bounds on the cycles of the options tried, mission
    bounds first."""

    subject: str
    sources: tuple[_Source, ...]


class _Failure(Exception):
    """A candidate that cannot be completed, with the cycle or the reason that shows it."""

    def __init__(self, conflict: Conflict, contention: _Contention | None = None) -> None:
        super().__init__(conflict.explanation)
        self.conflict = conflict
        self.contention = contention


class _Candidate:
    """One complete choice assignment being planned."""

    def __init__(self, tpn: TPN, assignment: frozenset[tuple[int, int]],
                 max_attempts: int) -> None:
        self.tpn = tpn
        self.assignment = assignment
        self.episodes = [e for e in tpn.episodes if e.guard <= assignment]
        self.constraints = [c for c in tpn.constraints if c.guard <= assignment]
        self.active_events = sorted({c.start for c in self.constraints}
                                    | {c.end for c in self.constraints} | {tpn.start, tpn.end})
        self.added: list[_Added] = []
        self.links: list[_Link] = []
        self.max_attempts = max_attempts
        self.attempts = 0
        self._labels: dict[int, str] = {}
        self._write_texts: dict[tuple, str] = {}
        self.stn = stnlib.STN(len(tpn.events))
        for c in self.constraints:
            self.stn.add(c.end, c.start, c.ub, ("tpn", c.id, "ub"))
            self.stn.add(c.start, c.end, -c.lb, ("tpn", c.id, "lb"))

    def label(self, episode: Episode) -> str:
        """``episode.label``, formatted once: threat texts repeat it quadratically often."""
        text = self._labels.get(episode.id)
        if text is None:
            text = self._labels[episode.id] = episode.label
        return text

    # -------------------------------------------------------- explanations

    def describe(self, labels: list[Hashable]) -> Conflict:
        """Items, numbers and a relaxation for the constraints on a negative cycle."""
        return self._analyse(labels).conflict

    def _analyse(self, labels: list[Hashable]) -> _Analysis:
        groups: dict[tuple, list] = {}
        needs: dict[tuple, list[float]] = {}
        allows: dict[tuple, list[float]] = {}
        for origin, index, side in labels:
            if origin == "tpn":
                c = self.tpn.constraints[index]
                bound = c.ub if side == "ub" else c.lb
                if side == "lb" and bound == 0 and c.kind is not ConstraintKind.EPISODE:
                    continue  # a bare "after" ordering: part of the cycle, nothing to relax
                key = (origin, c.kind, c.span, c.text, side, bound)
            else:
                a = index if isinstance(index, _Added) else self.added[index]
                bound = a.lb
                key = (origin, a.kind, a.span, a.text, side, bound)
            groups.setdefault(key, []).append(index)
            (allows if side == "ub" else needs).setdefault(key, []).append(bound)
        items = []
        for key, members in groups.items():
            _, kind, span, text, side, bound = key
            relation = "<=" if side == "ub" else ">="
            count = len(members)
            if kind is ConstraintKind.EPISODE:
                phrase = (f"{count} × {text} last{'s' if count == 1 else ''} "
                          f"{'at most' if side == 'ub' else 'at least'} {_seconds(bound)} each"
                          if count > 1 else f"{text} lasts "
                          f"{'at most' if side == 'ub' else 'at least'} {_seconds(bound)}")
            elif kind is ConstraintKind.PROGRAM:
                phrase = (f"{text} allows at most {_seconds(bound)} between its start and end"
                          if side == "ub" else f"{text} must last at least {_seconds(bound)}")
            else:
                phrase = f"{text}: {'at most' if side == 'ub' else 'at least'} {_seconds(bound)}"
            items.append(ConflictItem(_where(span), f"{relation} {bound:g}", phrase, count))
        need_parts, total_need = [], 0.0
        # The largest figures first: which of the cycle's edges comes first is arbitrary.
        for key, bounds in sorted(needs.items(), key=lambda entry: -sum(entry[1])):
            _, kind, _, text, _, bound = key
            total_need += sum(bounds)
            if kind is ConstraintKind.EPISODE:
                noun = text if len(bounds) == 1 else f"{len(bounds)} {text}s"
                need_parts.append(f"the {noun} need{'s' if len(bounds) == 1 else ''} at least "
                                  f"{_seconds(sum(bounds))}")
            elif kind in (ConstraintKind.THREAT, ConstraintKind.CAUSAL_LINK):
                need_parts.append(f"the {kind.value} ordering [{text}] needs "
                                  f"{_seconds(sum(bounds))}")
            else:
                need_parts.append(f"{text} needs at least {_seconds(sum(bounds))}")
        allow_parts, total_allow = [], 0.0
        for key, bounds in sorted(allows.items(), key=lambda entry: -sum(entry[1])):
            _, kind, _, text, _, bound = key
            total_allow += sum(bounds)
            if kind is ConstraintKind.PROGRAM:
                allow_parts.append(f"{text} allows at most {_seconds(sum(bounds))} between its "
                                   "start and end")
            elif kind is ConstraintKind.EPISODE:
                noun = text if len(bounds) == 1 else f"{len(bounds)} {text}s"
                allow_parts.append(f"the {noun} may last at most {_seconds(sum(bounds))}")
            else:
                allow_parts.append(f"{text} allows at most {_seconds(sum(bounds))}")
        needed = " and ".join(need_parts) or "the orderings need 0 s"
        allowed = " and ".join(allow_parts) or "nothing allows more"
        explanation = (f"{needed}, but {allowed} "
                       f"(short by {_seconds(total_need - total_allow)})")
        guards = frozenset()
        for origin, index, _ in labels:
            if origin == "tpn":
                guards |= self.tpn.constraints[index].guard
        if all(origin == "tpn" for origin, _, _ in labels):
            guards = self.minimise(guards)
        relaxation = None
        if all(origin == "tpn" for origin, _, _ in labels):
            relaxation = self.relax(groups, total_need - total_allow)
        return _Analysis(Conflict(tuple(items), explanation, relaxation, guards), groups,
                         total_need - total_allow)

    def minimise(self, guards: frozenset[tuple[int, int]]) -> frozenset[tuple[int, int]]:
        """Drop each choice whose constraints the inconsistency does not need (deletion filter).

        Sound because adding constraints never restores consistency: if the network of the
        constraints allowed by a subset is inconsistent, every assignment containing it fails.
        """
        kept = set(guards)
        for item in sorted(guards):
            trial_guards = frozenset(kept - {item})
            trial = stnlib.STN(len(self.tpn.events))
            for c in self.tpn.constraints:
                if c.guard <= trial_guards:
                    trial.add(c.end, c.start, c.ub)
                    trial.add(c.start, c.end, -c.lb)
            if not trial.is_consistent():
                kept.discard(item)
        return frozenset(kept)

    def relax(self, groups: dict[tuple, list], deficit: float) -> Relaxation | None:
        """The single source bound whose smallest change makes this candidate's STN consistent."""
        best: tuple | None = None
        for key, members in groups.items():
            origin, kind, span, text, side, bound = key
            # Every instance of the source bound changes with it (3 waters share one duration).
            same_source = [c for c in self.constraints
                           if (c.kind, c.span, c.text) == (kind, span, text)
                           and (c.ub if side == "ub" else c.lb) == bound]
            delta = self._smallest_delta(same_source, side, deficit / len(members),
                                         bound if side == "lb" else math.inf)
            if delta is None:
                continue
            rank = (delta * len(same_source), _KIND_RANK.get(kind, 4))
            if best is None or rank < best[0]:
                best = (rank, kind, span, text, side, bound, delta)
        if best is None:
            return None
        _, kind, span, text, side, bound, delta = best
        return _relaxation(span, text, side, bound, delta)

    def _smallest_delta(self, sources: list[Constraint], side: str, first: float,
                        limit: float) -> float | None:
        ids = {c.id for c in sources}

        def feasible(delta: float) -> bool:
            trial = stnlib.STN(len(self.tpn.events))
            for c in self.constraints:
                ub, lb = c.ub, c.lb
                if c.id in ids:
                    ub, lb = (ub + delta, lb) if side == "ub" else (ub, lb - delta)
                trial.add(c.end, c.start, ub)
                trial.add(c.start, c.end, -lb)
            return trial.is_consistent()

        first = min(first, limit)
        if feasible(first):
            return first
        high = first * 2 if first > 0 else 1.0
        while high < limit and not feasible(high):
            if high > 1e12:
                return None
            high *= 2
        if high >= limit:
            if not feasible(limit):
                return None
            high = limit
        low = first
        for _ in range(50):
            middle = (low + high) / 2
            if feasible(middle):
                high = middle
            else:
                low = middle
        return high

    # -------------------------------------------------------- causal links and threats

    def _resolve(self, term, writers: dict[Fluent, list]) -> Fluent | Const | None:
        if isinstance(term, Fluent) and term not in writers:
            value = self.tpn.initial.get(term)
            return None if value is None else Const(value)
        return term

    def _precedence(self) -> list[int]:
        """Bitsets: bit b of ``after[a]`` says the program itself puts ``a`` no later than ``b``."""
        n = len(self.tpn.events)
        successors: list[list[int]] = [[] for _ in range(n)]
        for c in self.constraints:
            if c.lb >= 0:
                successors[c.start].append(c.end)
            if c.ub <= 0:
                successors[c.end].append(c.start)
        after = [0] * n
        state = [0] * n
        for root in range(n):
            if state[root]:
                continue
            stack = [(root, iter(successors[root]))]
            state[root] = 1
            while stack:
                node, children = stack[-1]
                child = next(children, None)
                if child is None:
                    stack.pop()
                    bits = 1 << node
                    for s in successors[node]:
                        bits |= after[s]
                    after[node] = bits
                    state[node] = 2
                elif state[child] == 0:
                    state[child] = 1
                    stack.append((child, iter(successors[child])))
                # state 1: a zero-length cycle (rigid [0, 0]); its members share bits later.
        return after

    def plan(self) -> None:
        """Find links and orderings for every requirement, or raise _Failure."""
        cycle = self.stn.negative_cycle()
        if cycle is not None:
            raise _Failure(self.describe(cycle))
        writers: dict[Fluent, list[tuple[Episode, int, Value]]] = {}
        for episode in self.episodes:
            for effect in episode.effects:
                event = episode.start if effect.when is ast.When.AT_START else episode.end
                writers.setdefault(effect.fluent, []).append((episode, event, effect.value))
        after = self._precedence()

        def precedes(a: int, b: int) -> bool:
            return a == b or bool((after[a] >> b) & 1)

        requirements: list[tuple[Episode, Condition, int, int, object, object]] = []
        for episode in self.episodes:
            for condition in episode.conditions:
                begin = episode.end if condition.when is ast.When.AT_END else episode.start
                finish = episode.start if condition.when is ast.When.AT_START else episode.end
                left = self._resolve(condition.left, writers)
                right = self._resolve(condition.right, writers)
                if left is None or right is None:
                    missing = condition.left if left is None else condition.right
                    raise _Failure(Conflict(
                        (ConflictItem(_where(condition.span), str(condition),
                                      f"{episode.label} reads {missing}, which has no value"),),
                        f"{episode.label} requires {condition}, but nothing gives {missing} a "
                        "value: it is not set in the initial state and no activity sets it",
                        None, self.assignment))
                if isinstance(left, Const) and isinstance(right, Const):
                    if same_value(left.value, right.value) != condition.positive:
                        raise _Failure(Conflict(
                            (ConflictItem(_where(condition.span), str(condition),
                                          f"{episode.label} requires {condition}"),),
                            f"{episode.label} requires {condition}, which never holds: "
                            f"{condition.left} = {left} and {condition.right} = {right} in the "
                            "initial state and no activity of the sketch changes them (the "
                            "planner never invents activities)",
                            None, self.assignment))
                    continue
                requirements.append((episode, condition, begin, finish, left, right))

        tasks: list[_Task] = []
        claims: dict[Fluent, list[tuple[Value, bool, int, int, Episode]]] = {}
        for episode, condition, begin, finish, left, right in requirements:
            tasks.append(self._support_task(episode, condition, begin, finish, left, right,
                                            writers))
            # Overlapping requirements that contradict each other must be ordered apart.
            for side, other in ((left, right), (right, left)):
                if isinstance(side, Fluent) and isinstance(other, Const):
                    for value, positive, b2, f2, e2 in claims.get(side, ()):
                        clash = (positive and condition.positive
                                 and not same_value(value, other.value)) or \
                                (positive != condition.positive and same_value(value, other.value))
                        if not clash or e2.id == episode.id:
                            continue
                        if precedes(f2, begin) or precedes(finish, b2):
                            continue
                        text = (f"{self.label(e2)} and {self.label(episode)} need {side} "
                                "different over overlapping times")
                        tasks.append(_Task(text, [
                            [(f2, begin, 0.0, ConstraintKind.THREAT, text)],
                            [(finish, b2, 0.0, ConstraintKind.THREAT, text)]], condition.span,
                            side))
                    claims.setdefault(side, []).append((other.value, condition.positive, begin,
                                                        finish, episode))
        self._search(tasks, writers, precedes)

    def _support_task(self, episode: Episode, condition: Condition, begin: int, finish: int,
                      left: Fluent | Const, right: Fluent | Const,
                      writers: dict[Fluent, list]) -> _Task:
        def producers(fluent: Fluent) -> list[_Producer]:
            found = []
            for writer, event, value in writers.get(fluent, ()):
                found.append(_Producer(event, writer.id, value))
            # The nearest earlier activity is the likeliest producer: try it first.
            found.sort(key=lambda p: (p.episode > episode.id, abs(p.episode - episode.id)))
            if fluent in self.tpn.initial:
                found.append(_Producer(self.tpn.start, None, self.tpn.initial[fluent]))
            return found

        def holds(a: Value, b: Value) -> bool:
            return same_value(a, b) == condition.positive

        supports: list[list[tuple[Fluent, _Producer]]] = []
        if isinstance(left, Fluent) and isinstance(right, Fluent):
            for p, q in itertools.product(producers(left), producers(right)):
                if holds(p.value, q.value):
                    supports.append([(left, p), (right, q)])
        else:
            fluent, const = (left, right) if isinstance(left, Fluent) else (right, left)
            for p in producers(fluent):
                if holds(p.value, const.value):
                    supports.append([(fluent, p)])
        text = f"{self.label(episode)} requires {condition}"
        task = _Task(text, [], condition.span, left if isinstance(left, Fluent) else right)
        for support in supports:
            orderings = []
            links = []
            for fluent, producer in support:
                if producer.episode == episode.id and producer.event == finish and \
                        producer.event != begin:
                    break  # an activity's own end effect cannot support its own requirement
                link = _Link(fluent, producer, episode, begin, finish, condition)
                links.append(link)
                # Added even when the program already implies it: the QSP lists every link.
                orderings.append((producer.event, begin, 0.0, ConstraintKind.CAUSAL_LINK,
                                  f"causal link for {text}"))
            else:
                task.options.append(orderings)
                task.links.append(links)
        return task

    def _threat_tasks(self, links: list[_Link], writers, precedes) -> list[_Task]:
        tasks = []
        for link in links:
            # Each link meets every other writer of its attribute: format its half once.
            relies = (f"while {self.label(link.consumer)} relies on "
                      f"{format_value(link.producer.value)}")
            for writer, event, value in writers.get(link.fluent, ()):
                if same_value(value, link.producer.value):
                    continue
                if link.producer.episode == writer.id and link.producer.event == event:
                    continue
                if precedes(link.finish, event):
                    continue  # the program already puts this write after the consumer
                if link.producer.episode is not None and event != link.producer.event and \
                        precedes(event, link.producer.event):
                    continue  # ... or before the producer
                text = f"{self._writes(writer, link.fluent, value)} {relies}"
                options = [[(link.finish, event, 0.0, ConstraintKind.THREAT, text)]]
                if link.producer.episode is not None:
                    options.append([(event, link.producer.event, INSTANT,
                                     ConstraintKind.THREAT, text)])
                tasks.append(_Task(text, options, link.condition.span, link.fluent))
        return tasks

    def _writes(self, writer: Episode, fluent: Fluent, value: Value) -> str:
        """``(move robot-1 3) sets (location robot-1) = 3``, formatted once per write."""
        key = (writer.id, fluent, value)
        text = self._write_texts.get(key)
        if text is None:
            text = self._write_texts[key] = \
                f"{self.label(writer)} sets {fluent} = {format_value(value)}"
        return text

    def _apply(self, orderings, span: ast.Span) -> list[Hashable] | None:
        for start, end, lb, kind, text in orderings:
            index = len(self.added)
            self.added.append(_Added(start, end, lb, kind, text, span))
            # end - start >= lb, i.e. start - end <= -lb.
            cycle = self.stn.try_add(start, end, -lb, ("added", index, "lb"))
            if cycle is not None:
                return cycle
        return None

    def _search(self, tasks: list[_Task], writers, precedes) -> None:
        # Chronological backtracking over an agenda that grows as links create threat tasks. A
        # trail entry holds what to restore: where the agenda stood (position, requirements
        # taken, length), the STN mark with the sizes of added and links, and the option taken.
        agenda: list[_Task] = []
        trail: list[tuple[tuple[int, int, int], tuple, int]] = []
        position = requirement = option = 0
        # The failure recorded deepest in the trail explains the candidate: its task, and the
        # cycle that each of its options closed (labels resolved, undo forgets added ones).
        deepest: tuple[int, list[list[Hashable]], _Task] | None = None
        tried: list[list[Hashable]] = []
        while True:
            base = (position, requirement, len(agenda))
            if position == len(agenda):
                if requirement == len(tasks):
                    return
                agenda.append(tasks[requirement])
                requirement += 1
            task = agenda[position]
            if option == 0 and len(task.options) == 2 and not task.links and \
                    self._meets(task.options[1]) and not self._meets(task.options[0]):
                # Try first the ordering the current schedule already meets: it costs nothing
                # to add, where the other would move events (and may fail after a long repair).
                task.options.reverse()
            if option == 0:
                tried = []
            placed = False
            while option < len(task.options):
                self.attempts += 1
                if self.attempts > self.max_attempts:
                    raise _GaveUp(self.attempts)
                mark = (self.stn.mark(), len(self.added), len(self.links))
                cycle = self._apply(task.options[option], task.span)
                if cycle is None:
                    trail.append((base, mark, option))
                    if task.links:
                        new_links = task.links[option]
                        self.links.extend(new_links)
                        agenda.extend(self._threat_tasks(new_links, writers, precedes))
                    position += 1
                    option = 0
                    placed = True
                    break
                tried.append([(origin, self.added[index] if origin == "added" else index, side)
                              for origin, index, side in cycle])
                self._undo(mark)
                option += 1
            if placed:
                continue
            if deepest is None or len(trail) >= deepest[0]:
                deepest = (len(trail), tried, task)
            if not trail:
                raise self._explain_search(deepest)
            (position, requirement, size), mark, last = trail.pop()
            self._undo(mark)
            del agenda[size:]
            option = last + 1
            tried = []  # the task backed into: its earlier options failed deeper, not here

    def _meets(self, orderings) -> bool:
        meets = self.stn.schedule_meets
        for start, end, lb, _, _ in orderings:
            if not meets(start, end, -lb):
                return False
        return True

    def _undo(self, mark) -> None:
        stn_mark, added, links = mark
        self.stn.undo(stn_mark)
        del self.added[added:]
        del self.links[links:]

    def _explain_search(self, deepest) -> _Failure:
        _, cycles, task = deepest
        if not task.options:
            return _Failure(Conflict(
                (ConflictItem(_where(task.span), "no producer",
                              f"{task.text}, but no activity of the sketch and not the initial "
                              "state makes it true"),),
                f"{task.text}, but nothing in the sketch or the initial state makes it true (the "
                "planner never invents activities)", None, self.assignment))
        # One analysis per option that was tried (a support, or promotion and demotion).
        analyses = [self._analyse(cycle) for cycle in cycles]
        items = tuple(dict.fromkeys(item for a in analyses for item in a.conflict.items))
        details = (f"{task.text}; every way to satisfy it fails:",) + tuple(
            f"option {number}: {a.conflict.explanation}" for number, a in enumerate(analyses, 1))
        guesses: dict[tuple, float] = {}
        for analysis in analyses:
            for (origin, kind, span, text, side, bound), members in analysis.groups.items():
                if origin != "tpn" or (side == "lb" and bound <= 0):
                    continue  # an ordering the planner added, or a lower bound already at 0
                # The cycle's shortfall shared by its instances: the least loosening that could
                # close this cycle, a good first probe.
                guess = analysis.deficit / len(members) if analysis.deficit > 0 else INSTANT
                key = (kind, span, text, side, bound)
                guesses[key] = min(guesses.get(key, math.inf), guess)
        sources = sorted((_Source(*key, guess) for key, guess in guesses.items()),
                         key=lambda source: _KIND_RANK.get(source.kind, 4))
        threat = any(kind is ConstraintKind.THREAT
                     for option in task.options for _, _, _, kind, _ in option)
        users = self._users(task.fluent)
        subject = (f"serialised because they all use {task.fluent}, the {users}" if threat
                   else f"ordered so that {task.text}, the {users} that use {task.fluent}")
        conflict = Conflict(items, f"{subject} do not fit their bounds", None, self.assignment,
                            details)
        return _Failure(conflict, _Contention(subject, tuple(sources)))

    def _users(self, fluent: Fluent) -> str:
        """``3 waters and 3 moves``: the activities reading, then those writing, ``fluent``."""
        readers = [e.activity for e in self.episodes
                   if any(fluent in (c.left, c.right) for c in e.conditions)]
        writers = [e.activity for e in self.episodes
                   if any(x.fluent == fluent for x in e.effects) and e.activity not in readers]
        counts: dict[str, int] = {}
        for activity in readers + writers:
            counts[activity] = counts.get(activity, 0) + 1
        return " and ".join(activity if count == 1 else f"{count} {activity}s"
                            for activity, count in counts.items())

    # -------------------------------------------------------- the plan

    def qsp(self, reward: float) -> QSP:
        tpn = self.tpn
        earliest, latest = self.stn.windows(tpn.start)
        active = set(self.active_events)
        # Adding 0.0 turns the -0.0 of a negated zero distance into 0.0.
        events = tuple(EventWindow(f"e{e.id}", e.name, float(earliest[e.id]) + 0.0,
                                   float(latest[e.id]) + 0.0) for e in tpn.events if e.id in active)
        episodes = tuple(PlannedEpisode(
            f"ep{e.id}", e.activity, e.args, f"e{e.start}", f"e{e.end}", e.lb, e.ub,
            e.contingent, tuple(str(c) for c in e.conditions), tuple(str(x) for x in e.effects),
            _where(e.span)) for e in self.episodes)
        constraints = [PlannedConstraint(f"e{c.start}", f"e{c.end}", c.lb, c.ub, c.kind.value,
                                         _where(c.span), c.text) for c in self.constraints]
        constraints += [PlannedConstraint(f"e{a.start}", f"e{a.end}", a.lb, math.inf,
                                          a.kind.value, _where(a.span), a.text)
                        for a in self.added]
        links = tuple(CausalLink("initial" if link.producer.episode is None
                                 else f"ep{link.producer.episode}", f"ep{link.consumer.id}",
                                 str(link.condition)) for link in self.links)
        chosen = tuple(ChosenBranch(c, a, _where(tpn.choices[c].alternatives[a].span))
                       for c, a in sorted(self.assignment))
        dispatchable = None
        if len(active) <= _DISPATCHABLE_UP_TO:
            dispatchable = stnlib.minimal_dispatchable(self._active_stn(active))
        strong, dynamic = self._controllability(active)
        return QSP(tpn.program, f"e{tpn.start}", f"e{tpn.end}", events, episodes,
                   tuple(constraints), links, chosen, reward, dispatchable, strong, dynamic)

    def _controllability(self, active: set[int]) -> tuple[bool | None, bool | None]:
        """Strong and dynamic controllability of the plan when some duration is contingent."""
        contingent = {e.id for e in self.episodes if e.contingent}
        if not contingent:
            return None, None
        index = {event: i for i, event in enumerate(sorted(active))}
        requirements = [stnlib.Requirement(index[c.start], index[c.end], c.lb, c.ub, c.text)
                        for c in self.constraints if c.episode not in contingent]
        requirements += [stnlib.Requirement(index[a.start], index[a.end], a.lb, None, a.text)
                         for a in self.added]
        links = [stnlib.Contingent(index[e.start], index[e.end], e.lb, e.ub, e.activity)
                 for e in self.episodes if e.id in contingent]
        strong = stnlib.strongly_controllable(len(index), requirements, links).controllable
        dynamic = None
        if len(index) <= _DYNAMIC_CHECK_UP_TO:
            dynamic = stnlib.dynamically_controllable(len(index), requirements,
                                                      links).controllable
        return strong, dynamic

    def _active_stn(self, active: set[int]) -> stnlib.STN:
        order = sorted(active)
        index = {event: i for i, event in enumerate(order)}
        compact = stnlib.STN(len(order))
        for edge in self.stn.edges:
            compact.add(index[edge.x], index[edge.y], edge.weight)
        return compact


class _GaveUp(Exception):
    def __init__(self, attempts: int) -> None:
        super().__init__(f"gave up after {attempts} attempts")
        self.attempts = attempts


def _assignments(tpn: TPN, learned: list[Conflict]):
    """Complete choice assignments, best total reward first (A* with an optimistic bound).

    A partial assignment that contains a learned conflict is dropped with all its completions.
    """
    best_of = {c.id: max((a.reward for a in c.alternatives if a.allowed), default=0.0)
               for c in tpn.choices}
    counter = itertools.count()
    heap = [(-sum(best_of.values()), next(counter), 0.0, frozenset())]
    while heap:
        _, _, reward, assignment = heapq.heappop(heap)
        if any(conflict.choices <= assignment for conflict in learned):
            continue
        assigned = {c for c, _ in assignment}
        pending = [c for c in tpn.choices if c.id not in assigned and c.guard <= assignment]
        if not pending:
            yield reward, assignment
            continue
        choice = pending[0]
        remaining = sum(best_of[c.id] for c in tpn.choices
                        if c.id not in assigned and c.id != choice.id)
        for alternative in choice.alternatives:
            if alternative.allowed:
                child_reward = reward + alternative.reward
                heapq.heappush(heap, (-(child_reward + remaining), next(counter), child_reward,
                                      assignment | {(choice.id, alternative.index)}))


@dataclass(slots=True)
class _Outcome:
    """What one run of the search ends with; ``failure`` is the one that explains it."""

    status: PlanStatus
    candidate: _Candidate | None
    reward: float
    failure: _Failure | None
    learned: list[Conflict]
    candidates: int
    attempts: int


def _solve(tpn: TPN, max_candidates: int, max_attempts: int,
           total_attempts: float = math.inf) -> _Outcome:
    """The choice search, candidate by candidate, within the budgets (no QSP is built)."""
    learned: list[Conflict] = []
    first: _Failure | None = None
    candidates = attempts = 0
    for reward, assignment in _assignments(tpn, learned):
        candidates += 1
        if candidates > max_candidates or attempts >= total_attempts:
            return _Outcome(PlanStatus.GAVE_UP, None, 0.0, first, learned, candidates - 1,
                            attempts)
        candidate = _Candidate(tpn, assignment, min(max_attempts, total_attempts - attempts))
        try:
            candidate.plan()
        except _Failure as failure:
            attempts += max(candidate.attempts, 1)
            if first is None:
                first = failure
            learned.append(failure.conflict)
            if not failure.conflict.choices:
                return _Outcome(PlanStatus.INFEASIBLE, None, 0.0, failure, learned, candidates,
                                attempts)
            continue
        except _GaveUp:
            return _Outcome(PlanStatus.GAVE_UP, None, 0.0, first, learned, candidates,
                            attempts + candidate.attempts)
        return _Outcome(PlanStatus.OK, candidate, reward, None, learned, candidates,
                        attempts + candidate.attempts)
    if first is None:
        # No candidate at all: some choice has no alternative whose guard holds.
        blocked = [c for c in tpn.choices if not any(a.allowed for a in c.alternatives)]
        first = _Failure(Conflict(
            tuple(ConflictItem(_where(c.span), "guards", "no alternative of this choice has a "
                               "guard that holds in the initial state") for c in blocked),
            "no alternative can be taken at " + ", ".join(_where(c.span) for c in blocked)
            + ": every guard is false in the initial state", None, frozenset()))
    return _Outcome(PlanStatus.INFEASIBLE, None, 0.0, first, learned, candidates, attempts)


def plan(tpn: TPN, *, max_candidates: int = 1000, max_attempts: int = 2_000_000,
         relax_attempts: int = 100_000) -> PlanResult:
    """Plan a TPN: choose branches, link every requirement to a producer, order every threat.

    Parameters
    ----------
    tpn
        The expanded sketch (engine.tpn.expand).
    max_candidates
        How many complete choice assignments to try before giving up.
    max_attempts
        How many orderings the link-and-threat search may try per candidate.
    relax_attempts
        How many orderings, over all its planner runs, the search for the smallest relaxation
        of a failed ordering search may try (it re-plans the mission with one bound loosened).

    Returns
    -------
    PlanResult
        ``OK`` with the QSP of the best-rewarded feasible assignment; ``INFEASIBLE`` with the
        Conflict of the best-rewarded candidate when every assignment fails (proven); ``GAVE_UP``
        when a budget ran out first.

    Examples
    --------
    >>> from grammar.parse import parse
    >>> from engine.domain import build_domain
    >>> from engine.tpn import expand
    >>> d = build_domain([parse('''(define-control-program go () (declare (primitive)
    ...   (duration (simple :lower-bound 3 :upper-bound 4))))
    ... (define-control-program main () (with-temporal-constraint
    ...   (simple-temporal :upper-bound 5) (sequence (go) (go))))''', "m.rmpl")])
    >>> result = plan(expand(d))
    >>> result.status.value
    'infeasible'
    >>> print(result.conflict.explanation)  # doctest: +NORMALIZE_WHITESPACE
    the 2 gos need at least 6 s, but main allows at most 5 s between its start and end
    (short by 1 s)
    >>> print(result.conflict.relaxation.text)
    raise the upper bound of main (m.rmpl:3) from 5 to 6
    """
    outcome = _solve(tpn, max_candidates, max_attempts)
    if outcome.status is PlanStatus.OK:
        return PlanResult(PlanStatus.OK, outcome.candidate.qsp(outcome.reward), None,
                          tuple(outcome.learned), outcome.candidates)
    failure = outcome.failure
    conflict = None if failure is None else failure.conflict
    learned = outcome.learned
    if outcome.status is PlanStatus.INFEASIBLE and failure.contention is not None:
        oracle = _Oracle(tpn, max_candidates, max_attempts, relax_attempts)
        final = oracle.explain(conflict, failure.contention)
        learned = [final if k is conflict else k for k in learned]
        conflict = final
    return PlanResult(outcome.status, None, conflict, tuple(learned), outcome.candidates)


# Loosenings are searched to the planner's own quantum (INSTANT, a millisecond) and no further
# than about 30 years.
_FINEST_EXPONENT = -3
_LOOSEST = 1e9


def _grid(k: int, exponent: int) -> float:
    """``k * 10**exponent``, dividing by an exact power for negative exponents (0.1 is inexact)."""
    return float(k * 10 ** exponent) if exponent >= 0 else k / 10 ** -exponent


def _smallest_loosening(feasible: Callable[[float], bool], guess: float,
                       limit: float) -> float | None:
    """The least ``delta`` in ``(0, limit]`` that ``feasible`` accepts, or None when none does.

    ``feasible`` must be monotone (true at some delta, true at every larger one) and false at 0.
    Doubling from ``guess`` brackets the threshold; bisection then narrows it on a coarse
    decimal grid and on each finer one down to 1e-3, probing first the grid point just below
    the best so far, so that a round threshold costs one probe per finer grid and comes out
    exact.

    >>> _smallest_loosening(lambda d: d >= 1.25, 0.1, math.inf)
    1.25
    >>> _smallest_loosening(lambda d: d >= 3, 1, 2) is None
    True
    """
    low, high = 0.0, min(guess, limit)
    while not feasible(high):
        if high >= min(limit, _LOOSEST):
            return None
        low, high = high, min(high * 2, limit)
    exponent = math.ceil(math.log10(high - low))
    while exponent >= _FINEST_EXPONENT:
        unit = _grid(1, exponent)
        k_low, k_high = math.floor(low / unit), math.ceil(high / unit)
        below = True
        while k_high - k_low > 1:
            k = k_high - 1 if below else (k_low + k_high) // 2
            value = _grid(k, exponent)
            if value >= high:
                k_high = k  # feasible already: the bracket's top was above the best so far
            elif value <= low:
                k_low = k
            elif feasible(value):
                k_high, high, below = k, value, False
            else:
                k_low, low = k, value
                if below:
                    break  # the best so far is the smallest feasible point of this grid
        exponent -= 1
    return high


class _Oracle:
    """The whole planner as the judge of a loosened source bound, within an attempts budget."""

    def __init__(self, tpn: TPN, max_candidates: int, max_attempts: int, budget: int) -> None:
        self.tpn = tpn
        self.max_candidates = max_candidates
        self.max_attempts = max_attempts
        self.left = budget

    def feasible(self, source: _Source, delta: float) -> bool:
        """Whether the mission plans with ``source`` loosened by ``delta``; _GaveUp when the
        budget is spent before the planner can tell."""
        if self.left <= 0:
            raise _GaveUp(0)
        loosened = tuple(
            c if not source.matches(c)
            else replace(c, ub=c.ub + delta) if source.side == "ub" else replace(c, lb=c.lb - delta)
            for c in self.tpn.constraints)
        outcome = _solve(replace(self.tpn, constraints=loosened), self.max_candidates,
                         self.max_attempts, self.left)
        self.left -= outcome.attempts
        if outcome.status is PlanStatus.GAVE_UP:
            raise _GaveUp(outcome.attempts)
        return outcome.status is PlanStatus.OK

    def explain(self, conflict: Conflict, contention: _Contention) -> Conflict:
        """The conflict of a failed ordering search with its smallest single relaxation and a
        one-sentence explanation; the options tried stay in ``details``."""
        found: list[tuple[tuple[float, int], _Source, float]] = []
        complete = True
        for source in contention.sources:
            # Every instance of the source bound changes with it (3 waters share one duration):
            # a change is weighed by how many constraints it moves, so a later source need only
            # be searched up to the weight of the best change found so far.
            count = sum(source.matches(c) for c in self.tpn.constraints)
            limit = source.bound if source.side == "lb" else math.inf
            if found:
                limit = min(limit, min(entry[0] for entry in found)[0] / count)
            try:
                delta = _smallest_loosening(lambda d: self.feasible(source, d),
                                            min(source.guess, limit), limit)
            except _GaveUp:
                complete = False
                break
            if delta is not None:
                found.append(((delta * count, _KIND_RANK.get(source.kind, 4)), source, delta))
        relaxation = None
        if found:
            _, best, delta = min(found, key=lambda entry: entry[0])
            relaxation = _relaxation(best.span, best.text, best.side, best.bound, delta)
        subject = contention.subject
        deadlines = [(delta, source) for _, source, delta in found
                     if source.kind is ConstraintKind.PROGRAM and source.side == "ub"]
        if deadlines:
            delta, source = min(deadlines, key=lambda entry: entry[0])
            explanation = (f"{subject} need at least {_seconds(source.bound + delta)}, but "
                           f"{source.text} allows at most {_seconds(source.bound)} between its "
                           f"start and end (short by {_seconds(delta)})")
        elif relaxation is not None:
            explanation = (f"{subject} do not fit their bounds; the smallest fix is to "
                           f"{relaxation.text}")
        elif complete:
            explanation = (f"{subject} do not fit their bounds, and loosening no single one of "
                           "them makes the mission feasible")
        else:
            explanation = (f"{subject} do not fit their bounds (the search for a relaxation ran "
                           "out of attempts)")
        return replace(conflict, explanation=explanation, relaxation=relaxation)

"""Contingent links (STNU): strong and dynamic controllability, on top of engine.planning.stn.

Owns the requirement and contingent links, the verdicts and their reasons. Knows no RMPL, no TPN,
no files. About 700 lines: the dynamic check (Morris-style propagation, the lower-case searches it
resumes, its cap on rounds) is one argument whose parts only make sense read together.
"""

from __future__ import annotations

import enum
import heapq
from collections.abc import Hashable, Iterable, Sequence
from dataclasses import dataclass
from fractions import Fraction
from math import lcm
from numbers import Rational

from engine.planning.stn import INF, STN
from engine.planning.values import bound_text
from grammar.errors import GroundplanError

__all__ = [
    "RequirementLink",
    "ContingentLink",
    "Verdict",
    "Controllability",
    "ControllabilityGaveUp",
    "strongly_controllable",
    "dynamically_controllable",
    "exact_bounds",
]


Bound = Fraction | int | float
"""A bound in any unit: exact as a Fraction or int; a float stands for the decimal its shortest
repr writes (``1.1`` is 11/10), and infinity (a float) is an open bound."""


@dataclass(frozen=True, slots=True)
class RequirementLink:
    """A requirement link ``lb <= t_end - t_start <= ub`` (None: open) with a caller's label."""

    start: int
    end: int
    lb: Bound | None
    ub: Bound | None
    label: Hashable = None


@dataclass(frozen=True, slots=True)
class ContingentLink:
    """A contingent link: nature picks ``t_end - t_start`` in ``[lb, ub]``, ``0 <= lb <= ub``."""

    start: int
    end: int
    lb: Bound
    ub: Bound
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
    rounds: int = 0  # rounds of propagations a dynamic check took (0: decided before any)

    @property
    def controllable(self) -> bool:
        return self.verdict is Verdict.CONTROLLABLE


class ControllabilityGaveUp(GroundplanError):
    """The dynamic controllability check reached its cap on rounds before a fixpoint.

    Not expected (no network tried has needed more than two rounds), but the number of rounds
    is not proven bounded, and an undecided check must not pass for an answer.
    """

    def __init__(self, rounds: int) -> None:
        super().__init__(
            f"dynamic controllability undecided after {rounds} round{'s' * (rounds != 1)} of "
            "propagations: the lower-case reductions and the propagations still tighten each "
            "other\n  hint: report the network; strong controllability (Control.STRONG) is a "
            "stricter check that always decides")
        self.rounds = rounds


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
    requirements = list(requirements)
    bounds = exact_bounds([*requirements, *contingents])
    by_end = {c.end: (c, *bounds[len(requirements) + k]) for k, c in enumerate(contingents)}

    def root(event: int) -> tuple[int, int, int]:
        low = high = 0
        seen = set()
        while event in by_end:
            if event in seen:
                raise ValueError("contingent links form a cycle")
            seen.add(event)
            link, lb, ub = by_end[event]
            low, high, event = low + lb, high + ub, link.start
        return event, low, high

    stn = STN(events)
    for r, (lb, ub) in zip(requirements, bounds):
        s, s_low, s_high = root(r.start)
        e, e_low, e_high = root(r.end)
        # t_end - t_start = (e + w_e) - (s + w_s) must stay in [lb, ub] for every w.
        if ub is not None:
            stn.add(e, s, ub - e_high + s_low, r.label)
        if lb is not None:
            stn.add(s, e, -lb + e_low - s_high, r.label)
    cycle = stn.negative_cycle()
    if cycle is None:
        return Controllability(Verdict.CONTROLLABLE)
    return Controllability(Verdict.NOT_CONTROLLABLE,
                           "no single schedule fits every contingent outcome of: "
                           + ", ".join(str(label) for label in dict.fromkeys(cycle)),
                           tuple(dict.fromkeys(cycle)))


def dynamically_controllable(events: int, requirements: Iterable[RequirementLink],
                             contingents: Sequence[ContingentLink],
                             max_rounds: int | None = None) -> Controllability:
    """Dynamic controllability by Morris' backward propagations (Morris 2014, "Dynamic
    controllability and dispatchability relationships").

    The network is dynamically controllable iff its labelled distance graph has no
    semi-reducible negative cycle. As in Morris 2014, a Dijkstra-like propagation runs
    backwards from each node with a negative incoming edge, stops where the distance turns
    non-negative and adds an ordinary edge there; a negative node met on the way is processed
    first, and meeting one whose propagation is still under way closes a semi-reducible
    negative cycle. Two changes keep it exact and make it fast on plans (``_potential``,
    ``_rounds``); the rounds are capped at ``max_rounds``, and reaching the cap raises
    ControllabilityGaveUp rather than answer.

    Bounds are compared exactly (scaled to integers, ``exact_bounds``). Without contingent links the
    answer is plain consistency.

    Parameters
    ----------
    events
        The number of events, numbered from 0.
    requirements
        The agent's links; a bound of None or infinite is open.
    contingents
        Nature's links, at most one ending at each event.
    max_rounds
        The cap on rounds of propagations, at least 1; None: two more than the contingent
        links.

    Returns
    -------
    Controllability
        On failure, ``reason`` names the contingent links on the negative cycle (as late as
        their upper bound, as early as their lower bound) and the requirements they break;
        ``labels`` holds those contingent labels first, then the requirement labels.
        ``rounds`` says how many rounds of propagations it took.

    Raises
    ------
    ValueError
        When a contingent link's bounds are not ``0 <= lb <= ub < inf`` on known events, or
        two contingent links end at one event.
    ControllabilityGaveUp
        When ``max_rounds`` rounds did not reach a fixpoint.

    Examples
    --------
    >>> c = [ContingentLink(0, 1, 20, 40, "drive")]
    >>> dynamically_controllable(3, [RequirementLink(1, 2, 0, 10)], c).controllable
    True
    >>> late = [RequirementLink(0, 2, 0, 30, "by 30"), RequirementLink(1, 2, 0, 10, "after")]
    >>> dynamically_controllable(3, late, c).labels
    ('drive', 'by 30', 'after')
    """
    _check_contingents(events, contingents)
    graph = _LabelledGraph(events, list(requirements), contingents)
    potential = _potential(graph, events)
    limit = len(graph.contingents) + 2 if max_rounds is None else max_rounds
    rounds, cycle = _rounds(graph, potential, events, limit)
    if cycle is not None:
        return _failure(graph, cycle, rounds)
    return Controllability(Verdict.CONTROLLABLE, rounds=rounds)


def _potential(graph: _LabelledGraph, events: int) -> STN:
    """The ordinary and lower-case edges as an STN, whose schedule (every contingent duration
    at its lower bound) is the feasible potential of the propagations: with it ordinary
    edges of any sign are traversed directly, and only the activation points of contingent
    links (the targets of upper-case edges) start propagations. Its negative cycle is a
    semi-reducible one."""
    potential = STN(events)
    for v, into in enumerate(graph.ordinary):
        for u, (w, why) in into.items():
            potential.add(v, u, w, (u, v, _Kind.ORDINARY, why))
    for c, lower in enumerate(graph.lower):
        if lower is not None:
            a, x, k = lower
            potential.add(c, a, x, (a, c, _Kind.LOWER, k))
    return potential


def _rounds(graph: _LabelledGraph, potential: STN, events: int,
            limit: int) -> tuple[int, list[tuple] | None]:
    """The lower-case reductions whose moat ends at an ordinary event, then a round of
    propagations from every activation point, again while the new edges allow new
    reductions: how many rounds began, and the edges of the semi-reducible negative cycle
    found (None: there is none, the network is dynamically controllable).

    The reductions, which Morris' propagations from those events would find, come from a
    forward search from each contingent end, kept and resumed as edges are added; a round of
    propagations starts from scratch, so the last one is a whole Morris pass over the final
    graph.

    Each round is O(n^3) at worst. Their number is not proven bounded: every round but the
    last tightens an edge, but Morris' one-pass argument orders the propagations by their
    negative nodes, and the forward searches sit outside that order. A second round is
    needed when a propagation's edge into a contingent start opens a new moat from another
    contingent end (the two-round gadgets of tests/engine); no network in the tests, the
    corpus or the benchmarks, nor a hill-climbing search for one, has needed a third.

    Raises
    ------
    ControllabilityGaveUp
        When ``limit`` rounds did not reach a fixpoint.
    """
    cycle = potential.negative_cycle()
    if cycle is not None:
        return 0, cycle
    rounds = 0
    try:
        _reduce_lower_case(graph, potential.schedule())
        while True:
            if rounds == limit:
                raise ControllabilityGaveUp(rounds)
            rounds += 1
            done = [False] * events
            on_stack = [False] * events
            for root in range(events):
                if graph.activation[root] and not done[root]:
                    _propagate(graph, potential, root, done, on_stack)
            if not _reduce_lower_case(graph, potential.schedule()):
                return rounds, None
    except _NegativeCycle as cycle:
        return rounds, cycle.edges


def _reduce_lower_case(graph: _LabelledGraph, schedule: list) -> bool:
    """Morris and Muscettola's lower-case rule over the ordinary edges, with moats: the
    lower-case edge ``A -c:x-> C`` and a path ``C ~> v`` of negative length ``d`` whose proper
    prefixes are all non-negative give the ordinary edge ``A -(x+d)-> v`` (a longer negative
    path is such a moat followed by ordinary edges, so its reduction is implied).

    One search per contingent end, forward over the ordinary edges, keyed by distance minus
    the schedule (every reduced weight is then non-negative); a negative distance is not
    extended, nor an event that no path can bring below zero (``d + min(schedule) -
    schedule[u] >= 0``). The searches are kept and resumed, never restarted: a new edge out
    of an event a search extended re-opens its far end, and an event it pruned is re-opened
    when the schedule (moved by the propagations) no longer proves it useless. Distances
    only decrease, so every path found is real and every reduction sound, and a moat of the
    final graph is found or implied by a tighter reduction and ordinary edges. The new edges
    are implied by the lower-case edge taken as ordinary, so the schedule stays feasible.
    Returns whether any edge tightened."""
    floor = min(schedule, default=0)
    changed = False
    for c, search in graph.searches.items():
        if not search.scanned and not search.pruned:
            search.reopen(c, schedule)  # its first run
        for u in [u for u in search.pruned if search.distance[u] + floor - schedule[u] < 0]:
            search.pruned.discard(u)
            search.reopen(u, schedule)
            graph.stale.add(c)
    while graph.stale:
        c = min(graph.stale)
        graph.stale.discard(c)
        search = graph.searches[c]
        a, x, k = graph.lower[c]
        distance, tree, heap = search.distance, search.tree, search.heap
        for u, v in search.edges:
            search.relax(u, v, graph, schedule)
        search.edges.clear()
        found = []
        while heap:
            key, u = heapq.heappop(heap)
            d = distance[u]
            if d - schedule[u] != key:
                continue  # superseded by a shorter path, or keyed by an older schedule
            if d < 0:
                if u != a:
                    found.append((u, d))
                continue
            if d + floor - schedule[u] >= 0:
                search.pruned.add(u)
                continue
            search.pruned.discard(u)
            graph.scanned_by[u].add(c)
            search.scanned.add(u)
            for v, w in graph.out[u].items():
                reached = d + w
                if reached < distance.get(v, INF):
                    distance[v] = reached
                    tree[v] = (u, graph.ordinary[v][u][1])
                    heapq.heappush(heap, (reached - schedule[v], v))
        if found:
            why = _Reduced(k, dict(tree))
            for u, d in found:
                changed = graph.add_ordinary(a, u, x + d, why) or changed
    return changed


class _Search:
    """The kept state of one contingent end's lower-case search (see _reduce_lower_case)."""

    __slots__ = ("distance", "tree", "heap", "scanned", "pruned", "edges")

    def __init__(self, end: int) -> None:
        self.distance: dict[int, object] = {end: 0}
        self.tree: dict[int, tuple] = {}  # v -> (previous event, why)
        self.heap: list[tuple] = []  # keyed by distance minus the schedule
        self.scanned: set[int] = set()  # extended: a new edge out of one re-opens its end
        self.pruned: set[int] = set()  # not extended: no path could turn negative then
        self.edges: list[tuple[int, int]] = []  # new edges out of scanned events

    def reopen(self, u: int, schedule: list) -> None:
        heapq.heappush(self.heap, (self.distance[u] - schedule[u], u))

    def relax(self, u: int, v: int, graph: _LabelledGraph, schedule: list) -> None:
        reached = self.distance[u] + graph.out[u][v]
        if reached < self.distance.get(v, INF):
            self.distance[v] = reached
            self.tree[v] = (u, graph.ordinary[v][u][1])
            heapq.heappush(self.heap, (reached - schedule[v], v))


def _failure(graph: _LabelledGraph, edges: list[tuple], rounds: int) -> Controllability:
    """The verdict for a semi-reducible negative cycle: the contingent links whose lower- or
    upper-case edges are on it are the cause, the requirements on it are what they break."""
    bounds, cases = _cycle_links(edges, {})
    first = len(graph.links) - len(graph.contingents)
    used = list(dict.fromkeys(bounds))
    broken = list(dict.fromkeys(graph.links[i].label for i in used
                                if i < first and graph.links[i].label is not None))
    if not cases:
        named = tuple(dict.fromkeys(graph.links[i].label for i in used
                                    if graph.links[i].label is not None))
        return Controllability(Verdict.NOT_CONTROLLABLE,
                               "the links are inconsistent even before any outcome: "
                               + ", ".join(map(str, named)), named, rounds)
    described = []
    for k in sorted(cases):
        link = graph.contingents[k]
        ways = ([f"end as early as {bound_text(_exact(link.lb))}"]
                if _Kind.LOWER in cases[k] else []) \
            + ([f"end as late as {bound_text(_exact(link.ub))}"]
               if _Kind.UPPER in cases[k] else [])
        described.append(f"{link.label} (may {' or '.join(ways)})")
    what = ", ".join(map(str, broken)) if broken else "the bounds of the other contingent links"
    causes = [graph.contingents[k].label for k in sorted(cases)]
    # Contingent links whose bounds alone (not their outcomes) are on the cycle come last.
    also = [graph.links[i].label for i in used if i >= first]
    return Controllability(
        Verdict.NOT_CONTROLLABLE,
        f"{', '.join(dict.fromkeys(described))}: no reaction to the outcomes observed meets "
        f"{what}",
        tuple(label for label in dict.fromkeys(causes + broken + also) if label is not None),
        rounds)


class _Kind(enum.Enum):
    """What an edge of the labelled distance graph stands for (for explanations)."""

    ORDINARY = "ordinary"  # a requirement bound, a contingent bound, or a derived wait
    LOWER = "lower"  # the contingent end may come as early as its lower bound
    UPPER = "upper"  # the contingent end may come as late as its upper bound


@dataclass(frozen=True, slots=True)
class _Derived:
    """Where a derived (non-negative) edge ``u -> source`` came from: the shortest path from
    ``u`` with origin ``origin`` in the completed propagation towards ``frame.source``."""

    frame: _Frame
    origin: int


@dataclass(frozen=True, slots=True)
class _Reduced:
    """Where a lower-case reduction ``A -> v`` came from: contingent link ``link``'s lower-case
    edge followed by the shortest path to ``v`` in ``tree`` (v -> (previous event, why))."""

    link: int
    tree: dict


@dataclass(slots=True, eq=False)
class _PathLabel:
    """The shortest known path from an event to a propagation's source whose last edge is the
    upper-case edge of contingent link ``origin``: its ``distance``, the event ``nxt`` after
    the first, that edge's ``kind`` and ``ref``; ``settled`` once popped from the heap.

    Mutable: a shorter path of the same origin overwrites it, and the heap items that carry it
    then no longer match its distance (an evicted label's distance is set to INF for that).
    """

    distance: object
    origin: int
    nxt: int
    kind: _Kind
    ref: object
    settled: bool = False

    def __lt__(self, other: _PathLabel) -> bool:
        # Heap items tie on (key, event, origin) only between a label and one it replaced;
        # either order pops the same live label.
        return (self.distance, self.origin, self.nxt) < (other.distance, other.origin, other.nxt)


class _Frame:
    """One backward propagation towards an activation point ``source`` (Morris' DCbackprop).

    ``labels[u]`` holds at most two ``_PathLabel`` of distinct
    origins: the shortest known path from ``u`` to the source whose last edge is the upper-case
    edge of contingent link ``origin``. Two are enough to know, for every link, the shortest
    path that does not end with that link's own upper-case edge -- the only kind its
    lower-case edge may be followed by. The heap is keyed by distance plus the potential, which
    makes every traversed edge non-negative.
    """

    __slots__ = ("source", "labels", "heap", "pending", "potential", "version", "frontier")

    def __init__(self, source: int, potential: list, version: int) -> None:
        self.source = source
        self.labels: dict[int, list[_PathLabel]] = {}
        self.heap: list[tuple] = []
        self.pending: tuple | None = None  # (event, origin, distance) to relax
        self.potential = potential
        self.version = version  # which schedule of the potential ``potential`` is
        self.frontier: dict[int, int] = {}  # u -> origin of the path that turned non-negative

    def label(self, u: int, origin: int) -> _PathLabel:
        return next(entry for entry in self.labels[u] if entry.origin == origin)

    def offer(self, u: int, distance, origin: int, nxt: int, kind: _Kind, ref) -> None:
        """Record the path ``u -> nxt ~> source`` if it is among ``u``'s two best of distinct
        origins (kept in order of distance)."""
        entries = self.labels.get(u)
        if entries is None:
            entry = _PathLabel(distance, origin, nxt, kind, ref)
            self.labels[u] = [entry]
        else:
            first = entries[0]
            if first.origin == origin:
                if distance >= first.distance:
                    return
                first.distance, first.nxt, first.kind, first.ref = distance, nxt, kind, ref
                entry = first
            elif len(entries) == 1:
                entry = _PathLabel(distance, origin, nxt, kind, ref)
                entries.append(entry)
            else:
                entry = entries[1]
                if entry.origin == origin:
                    if distance >= entry.distance:
                        return
                    entry.distance, entry.nxt, entry.kind, entry.ref = distance, nxt, kind, ref
                elif distance < entry.distance:
                    entry.distance = INF  # evicted: its heap items no longer match it
                    entry = _PathLabel(distance, origin, nxt, kind, ref)
                    entries[1] = entry
                else:
                    return
            if len(entries) == 2 and entries[1].distance < entries[0].distance:
                entries.reverse()
        heapq.heappush(self.heap, (distance + self.potential[u], u, origin, entry))


class _LabelledGraph:
    """The STNU's labelled distance graph: an edge ``u -> v`` of weight ``w`` states
    ``t_v - t_u <= w``. Contingent link ``k`` from A to C over ``[x, y]`` gives the ordinary
    edges ``A -y-> C`` and ``C -(-x)-> A``, the lower-case edge ``A -c:x-> C`` and the upper-case
    edge ``C -C:-y-> A``."""

    def __init__(self, events: int, requirements: list[RequirementLink],
                 contingents: Sequence[ContingentLink]) -> None:
        self.links: list[RequirementLink | ContingentLink] = [*requirements, *contingents]
        self.contingents = list(contingents)
        bounds = exact_bounds(self.links)
        # ordinary[v][u] = (w, why): the tightest ordinary edge u -> v and its provenance (an
        # index into links, a _Derived or a _Reduced).
        self.ordinary: list[dict[int, tuple]] = [{} for _ in range(events)]
        self.out: list[dict[int, object]] = [{} for _ in range(events)]  # out[u][v] = w
        self.lower: list[tuple[int, object, int] | None] = [None] * events
        self.upper: list[list[tuple[int, object, int]]] = [[] for _ in range(events)]
        # The lower-case searches (by contingent end) and those to resume: the ones that a new
        # edge out of an event they scanned (scanned_by[u]) would shorten.
        self.scanned_by: list[set[int]] = [set() for _ in range(events)]
        self.searches: dict[int, _Search] = {}
        self.stale: set[int] = set()
        first_contingent = len(requirements)
        for index, (link, (lb, ub)) in enumerate(zip(self.links, bounds)):
            if ub is not None:
                self.add_ordinary(link.start, link.end, ub, index)
            if lb is not None:
                self.add_ordinary(link.end, link.start, -lb, index)
            if index >= first_contingent:
                k = index - first_contingent
                self.lower[link.end] = (link.start, lb, k)
                if ub > 0:
                    self.upper[link.start].append((link.end, -ub, k))
        self.activation = [bool(self.upper[v]) for v in range(events)]
        self.schedule_version = 0  # counts the moves of the potential's schedule
        self.searches = {c: _Search(c) for c in range(events) if self.lower[c] is not None}
        self.stale = set(self.searches)

    def add_ordinary(self, u: int, v: int, w, why) -> bool:
        """Add the ordinary edge ``u -> v``; whether it is tighter than the one known."""
        known = self.ordinary[v].get(u)
        if known is not None and known[0] <= w:
            return False
        self.ordinary[v][u] = (w, why)
        self.out[u][v] = w
        for c in self.scanned_by[u]:
            search = self.searches[c]
            if 0 <= search.distance[u] and search.distance[u] + w < search.distance.get(v, INF):
                search.edges.append((u, v))
                self.stale.add(c)
        return True


def _exact(bound: Bound | None) -> Fraction | None:
    """A finite bound as the exact number it stands for (None: open)."""
    if bound is None or bound in (INF, -INF):
        return None
    if isinstance(bound, Rational):
        return Fraction(bound)
    return Fraction(repr(float(bound)))


def exact_bounds(links: Sequence[RequirementLink | ContingentLink]
                  ) -> list[tuple[int | None, int | None]]:
    """Every link's ``(lb, ub)`` as Python ints, all scaled by one factor (the least common
    multiple of their exact denominators); None for an open bound.

    Nothing is rounded: 2**53 + 1 stays one more than 2**53, and 1.1 + 2.2 - 3.3 is a
    zero-weight cycle, not a negative one. Only signs and comparisons matter to the verdicts,
    so the scale is not kept.
    """
    pairs = [(_exact(link.lb), _exact(link.ub)) for link in links]
    scale = lcm(1, *(b.denominator for pair in pairs for b in pair if b is not None))
    return [tuple(None if b is None else int(b * scale) for b in pair) for pair in pairs]


class _NegativeCycle(Exception):
    """A semi-reducible negative cycle, as its edges ``(u, v, kind, ref)`` in path order."""

    def __init__(self, edges: list[tuple]) -> None:
        super().__init__()
        self.edges = edges


def _path_from(frame: _Frame, u: int, origin: int) -> list[tuple]:
    edges = []
    while u != frame.source:
        label = frame.label(u, origin)
        edges.append((u, label.nxt, label.kind, label.ref))
        u = label.nxt
    return edges


def _propagate(graph: _LabelledGraph, potential: STN, root: int, done: list[bool],
               on_stack: list[bool]) -> None:
    """Morris' DCbackprop from the activation point ``root``, on an explicit stack.

    Ordinary edges, negative ones included, are traversed directly: the heap key adds a
    feasible potential (a schedule of the ordinary and lower-case edges, kept in ``potential``)
    so that every reduced weight is non-negative. Only upper-case edges start propagations; an
    activation point met with a negative distance is processed first, and one met again while
    its propagation is under way closes a semi-reducible negative cycle. A path that turns
    non-negative stops and becomes an ordinary edge into the source; adding those to
    ``potential`` checks every cycle of ordinary and lower-case edges they close.

    Raises
    ------
    _NegativeCycle
        On a semi-reducible negative cycle.
    """
    stack = [_start(graph, potential, root, on_stack)]
    while stack:
        frame = stack[-1]
        if frame.pending is not None:
            u, origin, distance = frame.pending
            frame.pending = None
            _relax(graph, frame, u, origin, distance)
            continue
        entry = _pop(frame)
        if entry is not None:
            distance, u, origin = entry
            if distance >= 0:
                frame.frontier.setdefault(u, origin)
            elif graph.activation[u] and not done[u]:
                if on_stack[u]:
                    raise _NegativeCycle(_stack_cycle(stack, u, origin))
                frame.pending = (u, origin, distance)
                stack.append(_start(graph, potential, u, on_stack))
            else:
                _relax(graph, frame, u, origin, distance)
            continue
        if _finish(graph, potential, frame):
            graph.schedule_version += 1
        done[frame.source] = True
        on_stack[frame.source] = False
        stack.pop()
        if stack and stack[-1].version != graph.schedule_version:
            # The potential moved since the suspended propagation below began: it starts
            # again with the new one (its keys would no longer order its paths).
            stack[-1] = _start(graph, potential, stack[-1].source, on_stack)


def _start(graph: _LabelledGraph, potential: STN, source: int, on_stack: list[bool]) -> _Frame:
    on_stack[source] = True
    frame = _Frame(source, potential.schedule(), graph.schedule_version)
    for c, w, k in graph.upper[source]:
        frame.offer(c, w, k, source, _Kind.UPPER, k)
    return frame


def _pop(frame: _Frame) -> tuple | None:
    potential, heap = frame.potential, frame.heap
    while heap:
        key, u, origin, entry = heapq.heappop(heap)
        if not entry.settled and entry.distance + potential[u] == key:
            entry.settled = True
            return entry.distance, u, origin
    return None


def _relax(graph: _LabelledGraph, frame: _Frame, u: int, origin: int, distance) -> None:
    """Extend the settled negative path (of length ``distance``) from ``u`` backwards over
    ``u``'s incoming ordinary edges and its usable lower-case edge."""
    source = frame.source
    labels = frame.labels
    for t, (w, why) in graph.ordinary[u].items():
        reached = distance + w
        if t == source:
            if reached < 0:
                raise _NegativeCycle([(source, u, _Kind.ORDINARY, why)]
                                     + _path_from(frame, u, origin))
            continue
        entries = labels.get(t)
        # Most offers lose to a label already known: reject those without a call.
        if entries is not None and (reached >= entries[1].distance if len(entries) == 2
                                    else entries[0].origin == origin
                                    and reached >= entries[0].distance):
            continue
        frame.offer(t, reached, origin, u, _Kind.ORDINARY, why)
    lower = graph.lower[u]
    if lower is None or lower[2] == origin:
        return  # a lower-case edge is never followed by its own link's upper-case edge
    a, x, k = lower
    if a == source:
        if distance + x < 0:
            raise _NegativeCycle([(source, u, _Kind.LOWER, k)] + _path_from(frame, u, origin))
        return
    frame.offer(a, distance + x, origin, u, _Kind.LOWER, k)


def _finish(graph: _LabelledGraph, potential: STN, frame: _Frame) -> bool:
    """Add the frame's non-negative paths as ordinary edges into its source; whether the
    potential had to move for them."""
    source = frame.source
    moved = False
    for u, origin in frame.frontier.items():
        distance = frame.label(u, origin).distance
        why = _Derived(frame, origin)
        if not graph.add_ordinary(u, source, distance, why):
            continue
        moved = moved or frame.potential[u] + distance < frame.potential[source]
        cycle = potential.try_add(source, u, distance, (u, source, _Kind.ORDINARY, why))
        if cycle is not None:
            raise _NegativeCycle(cycle)
    return moved


def _stack_cycle(stack: list[_Frame], u: int, origin: int) -> list[tuple]:
    """The cycle closed when the top propagation reaches ``u``, a source further down the
    stack: from ``u`` to the top source, then from each source to the one below it."""
    edges = _path_from(stack[-1], u, origin)
    for below, above in zip(reversed(stack[:-1]), reversed(stack[1:])):
        edges += _path_from(below, above.source, below.pending[1])
        if below.source == u:
            break
    return edges


def _cycle_links(edges: list[tuple], memo: dict) -> tuple[list[int], dict[int, set[_Kind]]]:
    """The links behind a cycle's edges, derived edges expanded into the paths they stand for:
    the indices of the requirement and contingent bounds used, and for each contingent link
    whether its lower-case or upper-case edge is on the cycle."""
    bounds: list[int] = []
    cases: dict[int, set[_Kind]] = {}
    for u, v, kind, ref in edges:
        if kind is not _Kind.ORDINARY:
            cases.setdefault(ref, set()).add(kind)
        elif isinstance(ref, (_Derived, _Reduced)):
            key = (id(ref), u, v)
            if key not in memo:
                memo[key] = None  # a derived edge never stands for a path through itself
                memo[key] = _cycle_links(_derivation(ref, u, v), memo)
            if memo[key] is not None:
                inner_bounds, inner_cases = memo[key]
                bounds += inner_bounds
                for k, kinds in inner_cases.items():
                    cases.setdefault(k, set()).update(kinds)
        else:
            bounds.append(ref)
    return bounds, cases


def _derivation(ref: _Derived | _Reduced, u: int, v: int) -> list[tuple]:
    """The edges a derived ordinary edge ``u -> v`` stands for."""
    if isinstance(ref, _Derived):
        return _path_from(ref.frame, u, ref.origin)
    path = []
    while v in ref.tree:
        before, why = ref.tree[v]
        path.append((before, v, _Kind.ORDINARY, why))
        v = before
    link_end = path[-1][0] if path else v
    return [(u, link_end, _Kind.LOWER, ref.link)] + path[::-1]

"""Support and threats for one choice assignment: causal links, threat orderings, exact time.

Owns the search that links every requirement of a candidate to a producer and orders every
threat (the semantics of docs/rmpl.md, "What a plan means"), with the closure of the orderings
made kept incrementally; threats are found, filtered and skipped in bulk (numpy columns, a
fluent at a time), so that hundreds of activities on one attribute cost no quadratic loop in
Python. A Candidate holds one choice assignment's state, an _Encoding its writes and links as
numbers, _Threats finds and decides its threats, a _Search backtracks over its decisions. The
values it passes around are engine.planning.labels'. Explanations are engine.planning.explain's;
the choice search and relaxations are engine.planning.planner's and engine.planning.relax's. It
never prints.
"""

from __future__ import annotations

import itertools
import math
import weakref
from collections.abc import Hashable, Sequence
from dataclasses import dataclass, fields
from fractions import Fraction

import numpy as np

from grammar import ast

from engine.planning import stn as stnlib
from engine.planning.labels import (BoundLabel, Failure, FailureKind, GaveUp, Label, Link, Ordering,
                           Side, Task, Threat, Timebase, Write)
from engine.planning.tpn import TPN, Const, Constraint, Episode, Fluent, Requirement
from engine.planning.kinds import ConstraintKind
from engine.planning.values import Value, format_value, same_value

__all__ = ["Candidate"]


def _rows(bitsets: list[int], n: int) -> np.ndarray:
    """Python-int bitsets as the rows of a matrix of 64-bit words (bit b of row a: word b >> 6,
    bit b & 63), stored a column after another: ``_Closure.add`` reads and updates a word of
    every row (a column) per ordering, and reads one row only."""
    words = (n + 63) // 64
    data = b"".join(bits.to_bytes(8 * words, "little") for bits in bitsets)
    return np.frombuffer(data, dtype="<u8").reshape(n, words).astype(np.uint64, order="F")


class _Closure:
    """Which events are ordered, kept closed as orderings are added: bit ``b`` of row ``a`` of
    ``reach`` says ``t_a <= t_b`` in every schedule, of ``strict`` that ``t_b >= t_a + INSTANT``.

    Adding ``a -> b`` joins what follows ``b`` to every event that precedes ``a`` (one row
    operation over the ancestors of ``a``, 64 events a word), so a threat that earlier orderings
    already resolve costs one lookup.
    """

    def __init__(self, after: list[int], strictly: list[int]) -> None:
        n = len(after)
        self.reach = _rows(after, n)
        self.strict = _rows(strictly, n)

    def implies(self, a: int, b: int, strict: bool) -> bool:
        return bool(int((self.strict if strict else self.reach)[a, b >> 6]) >> (b & 63) & 1)

    def implies_many(self, a: np.ndarray, b: np.ndarray, strict: bool) -> np.ndarray:
        """``implies`` for arrays of events at once."""
        matrix = self.strict if strict else self.reach
        return ((matrix[a, b >> 6] >> (b & 63).astype(np.uint64)) & np.uint64(1)).astype(bool)

    def add(self, a: int, b: int, strict: bool) -> None:
        if self.implies(a, b, strict):
            return
        # Columns a and b of both matrices, as 0 or 1 per event (each word column is contiguous).
        one, shift_a, shift_b = np.uint64(1), np.uint64(a & 63), np.uint64(b & 63)
        reach_a = (self.reach[:, a >> 6] >> shift_a) & one
        reach_b = (self.reach[:, b >> 6] >> shift_b) & one
        strictly_b = (self.strict[:, b >> 6] >> shift_b) & one
        # Closed rows: one that reaches b holds what follows b already, one that is strictly
        # before b what follows it at all; only the others change (in a long sequence a few
        # near a, where every ancestor of a would cost a row operation each).
        reaches = np.flatnonzero(reach_a > reach_b)
        before_a = reach_a if strict else (self.strict[:, a >> 6] >> shift_a) & one
        strict_rows = np.flatnonzero(before_a > strictly_b)
        # Only the words that hold something b is before (what follows b strictly is in what
        # follows it): a few when b is the newest link of a growing chain.
        changed = np.flatnonzero(self.reach[b])
        follows, strictly_follows = self.reach[b, changed], self.strict[b, changed]
        _or_into(self.strict, reaches, changed, strictly_follows)
        _or_into(self.strict, strict_rows, changed, follows)
        _or_into(self.reach, reaches, changed, follows)


def _or_into(matrix: np.ndarray, rows: np.ndarray, words: np.ndarray, values: np.ndarray) -> None:
    """``matrix[rows, words] |= values``: a word at a time when they are few (a 1-D gather per
    word costs a quarter of one 2-D gather over all of them)."""
    if not len(rows):
        return
    if len(words) > 8:
        matrix[np.ix_(rows, words)] |= values
        return
    for word, value in zip(words.tolist(), values.tolist()):
        column = matrix[:, word]
        column[rows] |= np.uint64(value)


def _value_key(value: Value) -> tuple:
    """Equal exactly when ``same_value`` says so: booleans apart from numbers, numbers by value."""
    if isinstance(value, bool):
        return (bool, value)
    if isinstance(value, (int, float)):
        return (float, value)
    return (type(value), value)


def _breaking(link: Link) -> tuple[bool, tuple]:
    """How a write breaks ``link``: (True, key) when a write of that value does, (False, key)
    when a write of any value but that one does (``Link.broken_by``, by value keys)."""
    if link.forbidden is not None:
        return True, _value_key(link.forbidden)
    return False, _value_key(link.value)


class _ThreatTable:
    """The threats of a candidate as columns, appended to and never shrunk: the search's agenda
    names them by row, so that the runs an ordering resolves are checked and skipped in bulk
    and a threat object is made only for a decision."""

    # Indices and events fit 32 bits (they count objects in memory): hundreds of thousands of
    # rows are written at once, and half the bytes is half the fresh pages to fault in.
    _COLUMNS = (("link", np.int32), ("write", np.int32), ("finish", np.int32),
                ("event", np.int32), ("producer", np.int32), ("own", bool),
                ("rank", np.float64), ("writer_rank", np.float64))

    def __init__(self) -> None:
        self.size = 0
        self.columns = {name: np.zeros(1024, dtype) for name, dtype in self._COLUMNS}
        self.exact: dict[int, tuple[int, int]] = {}  # ranks a float would round

    def extend(self, order: np.ndarray | None = None, **values: np.ndarray) -> range:
        """Append rows (``producer`` -1: the initial state), taken in ``order`` (a permutation
        of them) when given; the rows made."""
        count = len(values["link"])
        need = self.size + count
        if need > len(self.columns["link"]):
            # Room for as many again: the few rows appended next (a new link's threats) then
            # cost no copy of a large table; untouched zeros cost no memory until written.
            capacity = 2 * need
            for name, column in self.columns.items():
                grown = np.zeros(capacity, column.dtype)
                grown[:self.size] = column[:self.size]
                self.columns[name] = grown
        for name, column in self.columns.items():
            if order is None:
                column[self.size:need] = values[name]
            else:   # straight into the table: no sorted copy of a column that may be large
                np.take(values[name].astype(column.dtype, copy=False), order,
                        out=column[self.size:need], mode="clip")
        rows = range(self.size, need)
        self.size = need
        return rows

    def resolved(self, rows: np.ndarray, closure: _Closure) -> np.ndarray:
        """``_Threats.resolved`` for many rows at once."""
        c = self.columns
        return _resolved(c["finish"][rows], c["event"][rows], c["producer"][rows],
                         c["own"][rows], closure)


def _resolved(finish: np.ndarray, event: np.ndarray, producer: np.ndarray, own: np.ndarray,
              closure: _Closure) -> np.ndarray:
    """Which threats (check ends at ``finish``, write at ``event``, producer's write at
    ``producer`` or -1, the consumer's ``own`` write) the closure resolves already."""
    after = closure.implies_many(finish, event, True)
    if own.any():
        # The consumer's own writes need only come no earlier than the check's end (one at
        # its last instant is not seen there), the others strictly after it: the weaker test
        # is made for the few own writes alone, not both for every row.
        f = np.broadcast_to(finish, after.shape)[own]
        e = np.broadcast_to(event, after.shape)[own]
        after[own] = (e == f) | closure.implies_many(f, e, False)
    linked = producer >= 0
    return after | linked & closure.implies_many(event, np.where(linked, producer, 0), True)


def _resolved_pairs(finish: np.ndarray, event: np.ndarray, producer: np.ndarray,
                    own: np.ndarray, closure: _Closure) -> np.ndarray:
    """``_resolved`` for every link (``finish``, ``producer``: one entry each) against every
    write (``event``) at once: a links-by-writes matrix, ``own`` alike. Taken some links at a
    time, so that the words gathered from the closure stay a few megabytes."""
    out = np.empty(own.shape, bool)
    step = max(1, (1 << 17) // max(1, len(event)))
    for first in range(0, len(finish), step):
        part = slice(first, first + step)
        out[part] = _resolved(finish[part, None], event[None, :], producer[part, None],
                              own[part], closure)
    return out


class _Made:
    """``count`` pairs made by ``make(index)`` when first read, each made once."""

    def __init__(self, count: int, make) -> None:
        self.count = count
        self.make = make
        self.made: dict[int, tuple] = {}

    def get(self, index: int) -> tuple:
        if index < 0:
            index += self.count
        if not 0 <= index < self.count:
            raise IndexError(index)
        pair = self.made.get(index)
        if pair is None:
            pair = self.made[index] = self.make(index)
        return pair

    def part(self, which: int) -> "_MadePart":
        return _MadePart(self, which)


class _Rows(Sequence):
    """``rows`` read through ``make``, each when asked for."""

    def __init__(self, rows: list[int], make) -> None:
        self.rows, self.make = rows, make

    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, index):
        return self.make(self.rows[index])


class _MadePart(Sequence):
    """One side (options or links) of a ``_Made``, read as a sequence."""

    def __init__(self, made: _Made, which: int) -> None:
        self.source, self.which = made, which

    def __len__(self) -> int:
        return self.source.count

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        return self.source.get(index)[self.which]


def _ordered(key: np.ndarray, *ties: np.ndarray, in_order: bool = False) -> np.ndarray:
    """Indices sorted by ``key`` (stable: ``ties``, most significant first, break ties).

    Rows that come in the ties' order already (``in_order``: the threats of one fluent do) need
    one stable sort by the key alone, a radix sort when the key is small whole numbers (a rank
    distance); a sort over every key otherwise.
    """
    if not in_order:
        return np.lexsort(tuple(reversed(ties)) + (key,))
    finite = np.isfinite(key)
    whole = key[finite]
    if not len(whole) or (whole.min() >= 0 and whole.max() < _SMALL and
                          (whole == np.floor(whole)).all()):
        key = np.where(finite, key, _SMALL).astype(np.int16)
    return np.argsort(key, kind="stable")


# Whole numbers below this sort as 16-bit integers (numpy's stable sort is a radix sort there);
# larger and infinite keys stand above them.
_SMALL = 2 ** 15 - 1


def _in_order(columns: tuple[np.ndarray, ...]) -> bool:
    """Whether the rows are sorted by ``columns``, most significant first."""
    if not columns or len(columns[0]) < 2:
        return True
    undecided = np.ones(len(columns[0]) - 1, bool)
    for column in columns:
        step = np.diff(column)
        if (undecided & (step < 0)).any():
            return False
        undecided &= step == 0
    return True


@dataclass(frozen=True, slots=True)
class _LinkColumns:
    """Links as numbers, one array per field (entry i: link i), for every link against every
    write at once: its fluent's code, producer episode (-2: the initial state) and event,
    begin, finish, consumer, whether a write of its ``breaking`` value breaks it (``equal``: a
    negated link) or a write of any other, that value's code, its own ``value``'s code, and the
    row of its producer's write (-1: the initial state)."""

    fluent: np.ndarray
    producer: np.ndarray
    producer_event: np.ndarray
    begin: np.ndarray
    finish: np.ndarray
    consumer: np.ndarray
    equal: np.ndarray
    breaking: np.ndarray
    value: np.ndarray
    write: np.ndarray

    @staticmethod
    def of(matrix: np.ndarray) -> _LinkColumns:
        """The columns of a matrix whose rows are ``_LinkColumns.row`` tuples."""
        columns = dict(zip(_LINK_NAMES, matrix.reshape(-1, len(_LINK_NAMES)).T))
        columns["equal"] = columns["equal"].astype(bool)
        return _LinkColumns(**columns)

    @staticmethod
    def row(fluent: int, producer: int, producer_event: int, begin: int, finish: int,
            consumer: int, equal: bool, breaking: int, value: int, write: int) -> tuple:
        """One link's entries, in the order of the fields (a row of the matrix ``of`` reads)."""
        return (fluent, producer, producer_event, begin, finish, consumer, equal, breaking,
                value, write)


_LINK_NAMES = tuple(f.name for f in fields(_LinkColumns))


# Beyond this many events the orderings are not kept closed (two n-by-n bit matrices).
_CLOSURE_UP_TO = 6000

class Candidate:
    """One complete choice assignment being planned, in integer ticks: its episodes, network,
    writes, the orderings and links decided so far and what they imply. Its threats are a
    ``_Threats``', the search over its decisions a ``_Search``'s."""

    def __init__(self, tpn: TPN, assignment: frozenset[tuple[int, int]], timebase: Timebase,
                 max_attempts: int, checked: frozenset[int] | None = None) -> None:
        self.tpn = tpn
        self.assignment = assignment
        # The episodes whose requirements are checked (None: all): a conflict is proven on the
        # requirements its failure involves alone.
        self.checked = checked
        self.timebase = timebase
        self.instant = timebase.instant
        self.episodes = [e for e in tpn.episodes if e.guard <= assignment]
        self.constraints = [c for c in tpn.constraints if c.guard <= assignment]
        self.active_events = sorted({c.start for c in self.constraints}
                                    | {c.end for c in self.constraints} | {tpn.start, tpn.end})
        self.added: list[Ordering] = []
        self.links: list[Link] = []
        self.max_attempts = max_attempts
        self.attempts = 0
        self.writers: dict[Fluent, list[Write]] = {}
        for episode in self.episodes:
            for effect in episode.effects:
                event = episode.start if effect.when is ast.When.AT_START else episode.end
                self.writers.setdefault(effect.fluent, []).append(
                    Write(episode, event, effect.value))
        # An instant of room on every ordering the network leaves room for: the search's
        # strict orderings (an instant apart) then mostly hold in the schedule already.
        self.stn = stnlib.STN(len(tpn.events), slack=self.instant)
        for c in self.constraints:
            self.add_constraint(self.stn, c)
        self._texts: dict[int, str] = {}
        self._closure: _Closure | None = None
        self._closed = 0  # how many of ``added`` the closure holds
        self.encoding = _Encoding(self.writers)
        self.threats = _Threats(self)

    def add_constraint(self, stn: stnlib.STN, c: Constraint, lb: Fraction | None = None,
                       ub: Fraction | float | None = None) -> None:
        """``c`` (or ``c`` with other bounds) as two labelled STN edges in ticks."""
        ticks = self.timebase.ticks
        stn.add(c.end, c.start, ticks(c.ub if ub is None else ub), BoundLabel(c.id, Side.UPPER))
        stn.add(c.start, c.end, -ticks(c.lb if lb is None else lb), BoundLabel(c.id, Side.LOWER))

    def requirements_of(self, episode: Episode) -> tuple[Requirement, ...]:
        """The requirements of ``episode`` this candidate checks."""
        if self.checked is None or episode.id in self.checked:
            return episode.requirements
        return ()

    def text(self, episode: Episode) -> str:
        """``episode.text``, formatted once: threat texts repeat it quadratically often."""
        text = self._texts.get(episode.id)
        if text is None:
            text = self._texts[episode.id] = episode.text
        return text

    # -------------------------------------------------------- precedence

    def precedence(self, orderings: list[Ordering] = ()) -> tuple[list[int], list[int]]:
        """Bitsets from the program (and ``orderings``): bit b of ``after[a]`` says ``t_a <= t_b``
        always; of ``strictly[a]``, ``t_b >= t_a + INSTANT`` (through an edge at least that long).
        """
        n = len(self.tpn.events)
        ticks = self.timebase.ticks
        successors: list[list[tuple[int, bool]]] = [[] for _ in range(n)]
        for c in self.constraints:
            lb, ub = ticks(c.lb), ticks(c.ub)
            if lb >= 0:
                successors[c.start].append((c.end, lb >= self.instant))
            if ub <= 0:
                successors[c.end].append((c.start, -ub >= self.instant))
        for o in orderings:
            successors[o.start].append((o.end, o.gap >= self.instant))
        after = [0] * n
        strictly = [0] * n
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
                    bits, strict = 1 << node, 0
                    for s, long in successors[node]:
                        bits |= after[s]
                        strict |= after[s] if long else strictly[s]
                    after[node], strictly[node] = bits, strict
                    state[node] = 2
                elif state[child[0]] == 0:
                    state[child[0]] = 1
                    stack.append((child[0], iter(successors[child[0]])))
                # state 1: a zero-length cycle (rigid [0, 0]); its members share bits later.
        return after, strictly

    def closure(self) -> _Closure | None:
        """The closure of the program and every ordering added so far (None when too large)."""
        if len(self.tpn.events) > _CLOSURE_UP_TO:
            return None
        if self._closure is None:
            self._closure = _Closure(*self.precedence(self.added))
            self._closed = len(self.added)
        for o in self.added[self._closed:]:
            self._closure.add(o.start, o.end, o.gap >= self.instant)
        self._closed = len(self.added)
        return self._closure

    def implied(self, a: int, b: int, strict: bool) -> bool:
        """Whether ``t_a <= t_b`` (``strict``: ``t_a + INSTANT <= t_b``) holds already."""
        closure = self._closure
        if closure is not None and self._closed == len(self.added):
            return closure.implies(a, b, strict)
        closure = self.closure()
        if closure is not None:
            return closure.implies(a, b, strict)
        after, strictly = self._static
        return bool(((strictly if strict else after)[a] >> b) & 1)

    # -------------------------------------------------------- requirements

    def resolve(self, term) -> Fluent | Const | None:
        """A fluent nobody writes is its initial value (None: it has none)."""
        if isinstance(term, Fluent) and term not in self.writers:
            value = self.tpn.initial.get(term)
            return None if value is None else Const(value)
        return term

    def support_task(self, episode: Episode, requirement: Requirement, begin: int, finish: int,
                     left: Fluent | Const, right: Fluent | Const) -> Task:
        """Every way to support ``requirement``: one producer per fluent it reads."""
        def producers(fluent: Fluent) -> list[tuple[int | None, int, Value]]:
            found = [(w.episode.id, w.event, w.value) for w in self.writers.get(fluent, ())]
            # The nearest earlier activity is the likeliest producer: try it first; with none
            # earlier in the program, the initial state is likelier than a later activity.
            found.sort(key=lambda p: (p[0] > episode.id, abs(p[0] - episode.id)))
            if fluent in self.tpn.initial:
                later = sum(1 for p in found if p[0] > episode.id)
                found.insert(len(found) - later, (None, self.tpn.start, self.tpn.initial[fluent]))
            return found

        text = f"{self.text(episode)} requires {requirement}"
        fluent_side = left if isinstance(left, Fluent) else right
        task = Task(text, requirement.span, fluent_side, (episode,))
        if isinstance(left, Fluent) and isinstance(right, Fluent):
            pairs = [((left, p), (right, q))
                     for p, q in itertools.product(producers(left), producers(right))
                     if same_value(p[2], q[2]) == requirement.positive]
            supports = [(pair, None) for pair in pairs]
        else:
            const = right if isinstance(left, Fluent) else left
            forbidden = None if requirement.positive else const.value
            writes = self.writers.get(fluent_side, ())
            initial = (None, self.tpn.start, self.tpn.initial.get(fluent_side))
            rows = self._producer_rows(fluent_side, episode.id, begin, const.value,
                                       requirement.positive)
            supports = _Rows(rows, lambda row: ((
                (fluent_side, initial if row < 0 else (writes[row].episode.id, writes[row].event,
                                                        writes[row].value)),), forbidden))
        # An activity's own write at an instant is not there for its check.
        if isinstance(supports, list):
            supports = [(support, forbidden) for support, forbidden in supports
                        if not any(p == episode.id and e == begin for _, (p, e, _) in support)]

        def made(index: int) -> tuple[tuple[Ordering, ...], tuple[Link, ...]]:
            support, forbidden = supports[index]
            # Added even when the program already implies it: the QSP lists every link.
            return (tuple(Ordering(event, begin, self.instant if producer == episode.id else 0,
                                   ConstraintKind.CAUSAL_LINK, f"causal link for {text}",
                                   requirement.span) for _, (producer, event, _) in support),
                    tuple(Link(fluent, producer, event, value, episode, begin, finish,
                               requirement, forbidden)
                          for fluent, (producer, event, value) in support))

        # Most supports of a requirement many activities could meet are never tried: each is
        # made when the search first looks at it.
        options = _Made(len(supports), made)
        task.options, task.links = options.part(0), options.part(1)
        return task

    def _producer_rows(self, fluent: Fluent, episode: int, begin: int, wanted: Value,
                       equal: bool) -> list[int]:
        """The writes of ``fluent`` of ``wanted`` (not ``equal``: of another value) that could
        support a check of ``episode`` at ``begin``, as positions in ``self.writers[fluent]``
        (-1: the initial state), the likeliest first: the nearest earlier activity, then the
        initial state, then later activities, nearest first (ties in the writers' order)."""
        writer, event, code, _ = self.encoding.columns_of(fluent)
        same = code == self.encoding.code(wanted)
        mask = (same if equal else ~same) & ~((writer == episode) & (event == begin))
        found = np.flatnonzero(mask)
        later = writer[found] > episode
        found = found[np.lexsort((np.abs(writer[found] - episode), later))].tolist()
        if fluent in self.tpn.initial and \
                (_value_key(self.tpn.initial[fluent]) == _value_key(wanted)) == equal:
            found.insert(len(found) - int(later.sum()), -1)
        return found

    def requirements(self) -> list[Task]:
        """The support tasks; a requirement that can never hold fails the candidate at once."""
        tasks = []
        for episode in self.episodes:
            for requirement in self.requirements_of(episode):
                begin = episode.end if requirement.when is ast.When.AT_END else episode.start
                finish = episode.start if requirement.when is ast.When.AT_START else episode.end
                left, right = self.resolve(requirement.left), self.resolve(requirement.right)
                if left is None or right is None:
                    raise Failure(FailureKind.NO_VALUE, episode=episode, requirement=requirement)
                if isinstance(left, Const) and isinstance(right, Const):
                    if same_value(left.value, right.value) != requirement.positive:
                        raise Failure(FailureKind.NEVER_HOLDS, episode=episode,
                                      requirement=requirement)
                    self._link_initial(episode, requirement, begin, finish)
                    continue
                tasks.append(self.support_task(episode, requirement, begin, finish, left, right))
        return tasks

    def _link_initial(self, episode: Episode, requirement: Requirement, begin: int,
                      finish: int) -> None:
        """Link a requirement that only attributes nobody writes support to the initial state:
        no write can threaten it, so the link and its ordering are decided at once."""
        forbidden = None
        for term in (requirement.left, requirement.right):
            if not isinstance(term, Fluent):
                continue
            if not requirement.positive:
                other = requirement.right if term is requirement.left else requirement.left
                resolved = self.resolve(other)
                forbidden = resolved.value if isinstance(resolved, Const) else None
            text = f"{self.text(episode)} requires {requirement}"
            ordering = Ordering(self.tpn.start, begin, 0, ConstraintKind.CAUSAL_LINK,
                                f"causal link for {text}", requirement.span)
            self.links.append(Link(term, None, self.tpn.start, self.tpn.initial[term], episode,
                                   begin, finish, requirement, forbidden))
            cycle = self.apply((ordering,))
            if cycle is not None:
                raise Failure(FailureKind.TEMPORAL, cycle=tuple(cycle))

    # -------------------------------------------------------- deciding

    def check_network(self) -> None:
        """Raise Failure when the candidate's own network is inconsistent."""
        cycle = self.stn.negative_cycle()
        if cycle is not None:
            raise Failure(FailureKind.TEMPORAL, cycle=tuple(cycle))

    def support(self, tasks: list[Task]) -> None:
        """Link every requirement of ``tasks`` and order every threat, or raise Failure."""
        # A requirement none of whose supports fits the candidate's own network fails whatever
        # else is decided: found before any search, it names only what it involves.
        for task in tasks:
            cycles = []
            for option in task.options:
                mark = self.mark()
                cycle = self.apply(option)
                self.undo(mark)
                if cycle is None:
                    break
                cycles.append(tuple(cycle))
            else:
                raise Failure(FailureKind.SEARCH, task=task, cycles=tuple(cycles),
                              involved=(task,))
        self._static = self.precedence()
        _Search(self, *self.force(tasks)).run()

    def force(self, tasks: list[Task]) -> tuple[list[Task], np.ndarray]:
        """Take every support that is the only one, and every threat ordering that is the only
        way left, at once (one consistency check, not one repair each); the tasks that remain,
        and the threats to the links taken that are still to be decided (threat table rows)."""
        remaining = []
        for task in tasks:
            if len(task.options) == 1:
                self.added.extend(task.options[0])
                self.links.extend(task.links[0])
            else:
                remaining.append(task)
        program = _Closure(*self._static)
        # Only the threats the program leaves open: each goes after the check or before its
        # producer.
        rows = self.threats.of_links(tuple(self.links), resolved_by=program)
        c = self.threats.table.columns
        event, producer = c["event"][rows], c["producer"][rows]
        linked = producer >= 0
        possible = linked & ~program.implies_many(np.where(linked, producer, 0), event, False)
        # One that could still go before its producer is a decision; the others go after.
        pending = rows[possible]
        for row in rows[~possible].tolist():
            threat = self.threats.threat(row)
            self.added.append(next(o for (o,) in self.threats.threat_task(threat).options
                                   if o.start == threat.link.finish))
        for o in self.added:
            self.stn.add(o.start, o.end, -o.gap, o)
        cycle = self.stn.negative_cycle()
        if cycle is not None:
            raise Failure(FailureKind.TEMPORAL, cycle=tuple(cycle))
        return remaining, pending

    def apply(self, orderings: tuple[Ordering, ...]) -> list[Hashable] | None:
        """Add ``orderings`` until one closes a negative cycle (returned, with the orderings up
        to it left in place for ``undo``)."""
        for o in orderings:
            self.added.append(o)
            # end - start >= gap, i.e. start - end <= -gap.
            cycle = self.stn.try_add(o.start, o.end, -o.gap, o)
            if cycle is not None:
                return cycle
        return None

    def meets(self, option: tuple[Ordering, ...]) -> bool:
        """Whether the current schedule already has every ordering of ``option``."""
        meets = self.stn.schedule_meets
        return all(meets(o.start, o.end, -o.gap) for o in option)

    def mark(self) -> tuple:
        """A point to come back to with ``undo``: the STN's mark, how many orderings and links."""
        return self.stn.mark(), len(self.added), len(self.links)

    def undo(self, mark: tuple) -> None:
        """Take back every ordering, link and edge made since ``mark``."""
        stn_mark, added, links = mark
        self.stn.undo(stn_mark)
        del self.added[added:]
        del self.links[links:]
        self.encoding.cut(links)
        if self._closed > added:
            self._closure = None  # it holds orderings that are gone


class _Encoding:
    """The writes and links of one candidate as small integers and arrays, for the threat
    search's bulk operations: a code per value (equal exactly when ``same_value`` says so), a
    fluent's writes as columns, a link as a row of numbers. Each is made once and kept."""

    def __init__(self, writers: dict[Fluent, list[Write]]) -> None:
        self.writers = writers
        written = [(f, w) for f, writes in writers.items() for w in writes]
        self.writes = [w for _, w in written]
        self.write_row = {(w.episode.id, w.event, f): i for i, (f, w) in enumerate(written)}
        self._codes: dict[tuple, int] = {}
        self._write_columns: dict[Fluent, tuple[np.ndarray, ...]] = {}
        self._link_rows: dict[int, tuple] = {}
        # The rows of the candidate's first links, and how many of them still stand for the
        # links in place (``cut`` lowers it when links are taken back).
        self._link_matrix = np.zeros((0, len(_LINK_NAMES)), np.int64)
        self._links_kept = 0

    def code(self, value: Value) -> int:
        """A small integer per value, equal exactly when ``same_value`` says so."""
        return self._codes.setdefault(_value_key(value), len(self._codes))

    def columns_of(self, fluent: Fluent) -> tuple[np.ndarray, ...]:
        """The writes of ``fluent`` as arrays: episode, event, value code, row in ``writes``."""
        columns = self._write_columns.get(fluent)
        if columns is None:
            writes = self.writers.get(fluent, ())
            columns = self._write_columns[fluent] = (
                np.array([w.episode.id for w in writes], np.int64),
                np.array([w.event for w in writes], np.int64),
                np.array([self.code(w.value) for w in writes], np.int64),
                np.array([self.write_row[(w.episode.id, w.event, fluent)] for w in writes],
                         np.int64))
        return columns

    def link_row(self, link: Link) -> tuple:
        """A link as numbers (``_LinkColumns.row``), made once."""
        row = self._link_rows.get(id(link))
        if row is None:
            equal, _ = _breaking(link)
            row = self._link_rows[id(link)] = _LinkColumns.row(
                fluent=self.code(("fluent", str(link.fluent))),
                producer=-2 if link.producer is None else link.producer,
                producer_event=link.producer_event, begin=link.begin, finish=link.finish,
                consumer=link.consumer.id, equal=equal,
                breaking=self.code(link.forbidden if equal else link.value),
                value=self.code(link.value),
                write=self.write_row.get((link.producer, link.producer_event, link.fluent), -1))
        return row

    def link_columns(self, links: list[Link]) -> _LinkColumns:
        """``links`` (the candidate's, as they stand) as columns, from a matrix of ``link_row``
        kept from call to call: links are only appended and cut back (``cut``), so the rows of
        the links still in place stay and only the links after them are read."""
        keep = min(self._links_kept, len(links))
        matrix = self._link_matrix[:keep]
        if keep < len(links):
            fresh = np.array([self.link_row(link) for link in links[keep:]], np.int64)
            matrix = np.concatenate([matrix, fresh.reshape(-1, len(_LINK_NAMES))])
        self._link_matrix, self._links_kept = matrix, len(links)
        return _LinkColumns.of(matrix)

    def cut(self, count: int) -> None:
        """The candidate's links were cut back to their first ``count``."""
        self._links_kept = min(self._links_kept, count)


class _Threats:
    """The threats of one candidate: every write that could break a link, found in bulk into
    the threat table (a fluent at a time, every link against every write at once), and the
    decisions that order a threat or keep two writes apart. It takes no decision itself."""

    def __init__(self, candidate: Candidate) -> None:
        # Its candidate owns it (``Candidate.threats``): a strong reference back would make
        # every candidate a cycle, freed only by a pass of the garbage collector.
        self.candidate = weakref.proxy(candidate)
        self.encoding = candidate.encoding
        self.table = _ThreatTable()

    def of_links(self, links: tuple[Link, ...], unlinked: bool = False,
                 resolved_by: _Closure | None = None) -> np.ndarray:
        """Every write that could break one of ``links`` (``unlinked``: only writes that produce
        none of them), as rows of the threat table (``links`` are the candidate's); a threat
        between links that are neighbours in the current schedule first, so that ordering each
        link after its predecessor resolves the threats between links further apart through
        the closure. Found a fluent at a time, every link against every write at once; those
        ``resolved_by`` resolves already are left out before they become rows (in a long
        sequence nearly all of the quadratically many pairs)."""
        potential = self.candidate.stn.schedule()
        order = sorted(range(len(links)), key=lambda i: (potential[links[i].begin], i))
        rank = np.empty(len(links), np.float64)
        rank[order] = np.arange(len(links))
        produces: dict[tuple[int | None, int], int] = {}
        # A write that produces no link takes the place of its activity's links (a move's
        # in-transit write at its start sits just before the link its end produces).
        activity_rank: dict[int | None, int] = {}
        by_fluent: dict[Fluent, list[int]] = {}
        for i, link in enumerate(links):
            key = (link.producer, link.producer_event)
            produces[key] = min(produces.get(key, rank[i]), rank[i])
            activity_rank[link.producer] = min(activity_rank.get(link.producer, rank[i]), rank[i])
            by_fluent.setdefault(link.fluent, []).append(i)
        found = []
        for fluent, indices in by_fluent.items():
            episode, event, code, write_row = self.encoding.columns_of(fluent)
            if not len(episode):
                continue
            of = _LinkColumns.of(np.array([self.encoding.link_row(links[i]) for i in indices],
                                          np.int64))
            producer, producer_event, finish, consumer = of.producer, of.producer_event, \
                of.finish, of.consumer
            same = code[None, :] == of.breaking[:, None]
            mask = np.where(of.equal[:, None], same, ~same)
            mask &= ~((episode[None, :] == producer[:, None]) &
                      (event[None, :] == producer_event[:, None]))
            if resolved_by is not None:
                mask &= ~_resolved_pairs(finish, event, np.where(producer == -2, -1,
                                                                 producer_event),
                                         episode[None, :] == consumer[:, None], resolved_by)
            places = list(zip(episode.tolist(), event.tolist()))
            if unlinked:
                mask &= ~np.array([p in produces for p in places])[None, :]
            writer_rank = np.array([produces.get(p, activity_rank.get(p[0], math.inf))
                                    for p in places], np.float64)
            li, wj = np.nonzero(mask)
            found.append((np.asarray(indices, np.int64)[li], wj, write_row[wj], finish[li],
                          event[wj], np.where(producer[li] == -2, -1, producer_event[li]),
                          episode[wj] == consumer[li], rank[np.asarray(indices)[li]],
                          writer_rank[wj]))
        # The threats of one fluent come in (link, write position) order.
        return self._append(found, lambda link, write: (link, write), unresolved=unlinked,
                            in_order=len(found) == 1)

    def _append(self, found: list[tuple[np.ndarray, ...]], order, unresolved: bool = False,
                potential: list | None = None, in_order: bool = False) -> np.ndarray:
        """Append ``found`` (columns: link, write position, write row, finish, event, producer
        event, own, rank, writer rank) to the threat table, nearest in the schedule first
        (ties in ``order(link, write position)`` order); the rows. ``unresolved``: only the
        threats the orderings so far leave open (those resolved stay so while these rows are
        on the agenda: undoing an ordering made before them also takes them off). With
        ``potential`` the ranks are events, ranked by their exact time in that schedule (ticks
        may exceed what a float holds exactly). ``in_order``: ``found`` comes in the order of
        its ties already."""
        if not found:
            return np.zeros(0, np.int64)
        columns = [parts[0] if len(found) == 1 else np.concatenate(parts, axis=-1)
                   for parts in zip(*found)]
        closure = self.candidate.closure() if unresolved else None
        if closure is not None:
            keep = ~_resolved(columns[3], columns[4], columns[5], columns[6], closure)
            columns = [column[..., keep] for column in columns]
        link, position, write, finish, event, producer, own, rank, writer_rank = columns
        if potential is None:
            distance = np.abs(rank - writer_rank)
            distance[np.isnan(distance)] = math.inf
            sort = _ordered(distance, *order(link, position), in_order=in_order)
            rows = self.table.extend(sort, link=link, write=write, finish=finish, event=event,
                                     producer=producer, own=own, rank=rank,
                                     writer_rank=writer_rank)
            return np.arange(rows.start, rows.stop, dtype=np.int64)
        exact = [(potential[a], potential[b])
                 for a, b in zip(rank.tolist(), writer_rank.tolist())]
        ties = list(zip(*(tie.tolist() for tie in order(link, position))))
        sort = np.array(sorted(range(len(exact)), key=lambda i: (
            abs(exact[i][0] - exact[i][1]), ties[i])), np.int64)
        rows = self.table.extend(
            sort, link=link, write=write, finish=finish, event=event, producer=producer, own=own,
            rank=np.array([float(a) for a, _ in exact], np.float64),
            writer_rank=np.array([float(b) for _, b in exact], np.float64))
        self.table.exact.update(zip(rows, (exact[i] for i in sort.tolist())))
        return np.arange(rows.start, rows.stop, dtype=np.int64)

    def link_threats(self, new: tuple[Link, ...]) -> np.ndarray:
        """The threats between ``new`` links (the candidate's last) and the links made
        before them: each link's producer against the other's check, once both links exist
        (nearest in the current schedule first, each preferring the order the schedule has),
        as rows of the threat table."""
        potential = self.candidate.stn.schedule()
        of = self.encoding.link_columns(self.candidate.links)
        fluent, producer, producer_event, begin, finish, consumer, equal, breaking, value, \
            write = (of.fluent, of.producer, of.producer_event, of.begin, of.finish, of.consumer,
                     of.equal, of.breaking, of.value, of.write)
        found = []
        first_new = len(self.candidate.links) - len(new)
        for k in range(len(new)):
            at = first_new + k
            others = np.flatnonzero((fluent == fluent[at]) & (np.arange(len(fluent)) != at))
            same_producer = (producer[others] == producer[at]) & \
                (producer_event[others] == producer_event[at])
            # The other's producer against this link's check, then this producer against the
            # other's check.
            against_new = (producer[others] != -2) & ~same_producer & \
                ((value[others] == breaking[at]) == equal[at])
            against_other = (producer[at] != -2) & ~same_producer & \
                ((value[at] == breaking[others]) == equal[others])
            for direction, chosen in ((0, others[against_new]), (1, others[against_other])):
                count = len(chosen)
                checked = np.full(count, at) if direction == 0 else chosen
                writing = chosen if direction == 0 else np.full(count, at)
                found.append((checked, np.stack([np.full(count, k), chosen,
                                                 np.full(count, direction)]),
                              write[writing], finish[checked], producer_event[writing],
                              np.where(producer[checked] == -2, -1, producer_event[checked]),
                              producer[writing] == consumer[checked], begin[checked],
                              begin[writing]))
        if not found:
            return np.zeros(0, np.int64)
        # The order of the pairs: new link, then the other link, then the direction.
        return self._append(found, lambda link, tie: (tie[0], tie[1], tie[2]),
                                unresolved=True, potential=potential)

    def threat(self, row: int) -> Threat:
        """The threat of a row of the threat table."""
        c = self.table.columns
        rank, writer_rank = self.table.exact.get(
            row, (float(c["rank"][row]), float(c["writer_rank"][row])))
        return Threat(self.candidate.links[int(c["link"][row])],
                      self.encoding.writes[int(c["write"][row])], rank, writer_rank)

    def resolved(self, threat: Threat) -> bool:
        """Whether the orderings so far put the write after the check or before the producer."""
        link, write = threat.link, threat.write
        closure = self.candidate.closure()
        implied = self.candidate.implied if closure is None else closure.implies
        if write.episode.id == link.consumer.id:
            # An own write at the last instant of its check is not seen there.
            if write.event == link.finish or implied(link.finish, write.event, False):
                return True
        elif implied(link.finish, write.event, True):
            return True
        return link.producer is not None and implied(write.event, link.producer_event, True)

    def threat_task(self, threat: Threat) -> Task:
        """The decision of a threat: promote the write after the check, or demote it before the
        producer (first the way that keeps the schedule's order of the links)."""
        link, write = threat.link, threat.write
        own = write.episode.id == link.consumer.id
        name = self.candidate.text
        text = (f"{name(write.episode)} sets {link.fluent} = {format_value(write.value)} "
                f"while {name(link.consumer)} relies on {format_value(link.value)}")
        span = link.requirement.span
        options = [(Ordering(link.finish, write.event, 0 if own else self.candidate.instant,
                             ConstraintKind.THREAT, text, span),)]
        if link.producer is not None:
            demotion = (Ordering(write.event, link.producer_event, self.candidate.instant,
                                 ConstraintKind.THREAT, text, span),)
            if threat.writer_rank == math.inf:
                # A write that produces no link yet goes where the program puts it.
                first = write.episode.id < link.producer
            else:
                first = threat.writer_rank < threat.rank
            options.insert(0 if first else 1, demotion)
        return Task(text, span, link.fluent, (write.episode, link.consumer), options,
                    preferred=threat.writer_rank != math.inf)

    def mutex_tasks(self) -> list[Task]:
        """Writes of different values to one attribute that could still share an instant."""
        tasks = []
        instant = self.candidate.instant
        implied = self.candidate.implied
        name = self.candidate.text
        # A write that produces a link of one value is kept strictly apart from every other
        # write of another value by the link's threats (but for its consumer's own writes).
        kept_apart: dict[tuple[int, int], set[int]] = {}
        for link in self.candidate.links:
            if link.producer is not None and link.forbidden is None:
                kept_apart.setdefault((link.producer, link.producer_event), set()).add(
                    link.consumer.id)

        closure = self.candidate.closure()
        for fluent, writes in self.candidate.writers.items():
            episode, event, code, _ = self.encoding.columns_of(fluent)
            # Every pair at once: ``open_[a, b]`` (a before b in the program's list) when
            # nothing keeps the two writes apart yet.
            open_ = np.triu((episode[:, None] != episode[None, :]) &
                            (code[:, None] != code[None, :]), k=1)
            kept = np.zeros(len(writes), bool)
            inside = np.zeros_like(open_)
            for a, place in enumerate(zip(episode.tolist(), event.tolist())):
                consumers = kept_apart.get(place)
                if consumers is not None:
                    kept[a] = True
                    for consumer in consumers:
                        inside[a] |= episode == consumer
            outside = kept[:, None] & ~inside
            open_ &= ~(outside | outside.T)
            first, second = np.nonzero(open_)
            if closure is not None:
                ordered = closure.implies_many(event[first], event[second], True) | \
                    closure.implies_many(event[second], event[first], True)
                first, second = first[~ordered], second[~ordered]
            for a, b in zip(first.tolist(), second.tolist()):
                a, b = writes[a], writes[b]
                if implied(a.event, b.event, True) or implied(b.event, a.event, True):
                    continue
                text = (f"{name(a.episode)} and {name(b.episode)} set {fluent} to "
                        f"{format_value(a.value)} and {format_value(b.value)}")
                span = a.episode.span
                tasks.append(Task(text, span, fluent, (a.episode, b.episode), [
                    (Ordering(a.event, b.event, instant, ConstraintKind.THREAT, text, span),),
                    (Ordering(b.event, a.event, instant, ConstraintKind.THREAT, text, span),)]))
        return tasks


class _Search:
    """Chronological backtracking over an agenda: the ``pending`` threats to the supports
    taken at once, then a support for every other requirement, each followed by the threats
    between its links and the links before it; then the threats of writes that produce no
    link (neighbours in the current schedule first, so that a few orderings resolve the
    rest through the closure); then writes that could still coincide. A threat stands on
    the agenda as None until reached, its row of the threat table in ``rows`` (-1 for a
    task), so that a run of threats the orderings so far resolve is skipped in one step.

    Owns the agenda and the trail; the decisions it takes go into its candidate."""

    def __init__(self, candidate: Candidate, tasks: list[Task], pending: np.ndarray) -> None:
        self.candidate = candidate
        self.threats = candidate.threats
        self.tasks = tasks
        # A threat's entry is None until it is reached (its row is in ``rows``): hundreds of
        # thousands of them are pushed at once, and most are skipped in runs unread.
        self.agenda: list[Task | None] = []
        self.rows = np.full(max(1024, 2 * len(pending)), -1, np.int64)
        # A trail entry: where the agenda stood (position, requirements taken, length), the
        # candidate's mark, and the option taken.
        self.trail: list[tuple[tuple[int, int, int], tuple, int]] = []
        self.position = self.requirement = self.option = 0
        self.phases: list[int] = []  # where the agenda's threat and write-apart tasks begin
        self.deepest: tuple[int, tuple, Task] | None = None
        self.tried: list[tuple[Label, ...]] = []
        self.push(pending)

    def push(self, entries: list[Task] | np.ndarray) -> None:
        agenda = self.agenda
        need = len(agenda) + len(entries)
        if need > len(self.rows):
            self.rows = np.concatenate([self.rows, np.full(max(need, len(self.rows)), -1,
                                                           np.int64)])
        if isinstance(entries, np.ndarray):
            self.rows[len(agenda):need] = entries
            agenda.extend(itertools.repeat(None, len(entries)))
        else:
            self.rows[len(agenda):need] = -1
            agenda.extend(entries)

    def run(self) -> None:
        """Decide every entry of the agenda, or raise Failure (GaveUp past the budget)."""
        while True:
            base = (self.position, self.requirement, len(self.agenda))
            if self.position == len(self.agenda) and not self._next_requirement():
                if len(self.phases) == 2:
                    return
                self._next_phase()
                continue
            task = self._task_at(base)
            if task is None or self.option == 0 and self._resolved_already(task, base):
                continue
            if self.option == 0:
                self._begin(task)
            if not self._place(task, base):
                self._back_up(task)

    def _next_requirement(self) -> bool:
        """Put the next requirement's support on the agenda; False when none is left."""
        if self.requirement == len(self.tasks):
            return False
        self.push([self.tasks[self.requirement]])
        self.requirement += 1
        return True

    def _next_phase(self) -> None:
        """Put the threats of writes that produce no link on the agenda, or (the second time)
        the writes that could still coincide."""
        self.phases.append(len(self.agenda))
        candidate = self.candidate
        self.push(self.threats.of_links(tuple(candidate.links), unlinked=True,
                                        resolved_by=candidate.closure())
                  if len(self.phases) == 1 else self.threats.mutex_tasks())

    def _task_at(self, base: tuple[int, int, int]) -> Task | None:
        """The task at the agenda's position, a threat made a decision when first reached; None
        when a run of threats the orderings so far resolve was skipped instead."""
        entry = self.agenda[self.position]
        if entry is not None:
            return entry
        run = self._resolved_run(self.position, len(self.agenda)) if self.option == 0 else 0
        if run:
            # The run is skipped as one step (backtracking into it goes on to the step
            # before it).
            self.position += run
            self.trail.append((base, self.candidate.mark(), 2))
            return None
        task = self.agenda[self.position] = self.threats.threat_task(
            self.threats.threat(int(self.rows[self.position])))
        self.rows[self.position] = -1
        return task

    def _resolved_run(self, start: int, end: int) -> int:
        """How many agenda entries from ``start`` on are threats (``rows`` >= 0) that the
        orderings so far resolve, checked a chunk at a time in the closure."""
        rows = self.rows
        closure = self.candidate.closure()
        count = 0
        if closure is None:
            while start + count < end and rows[start + count] >= 0 and \
                    self.threats.resolved(self.threats.threat(int(rows[start + count]))):
                count += 1
            return count
        chunk = 16
        while start + count < end:
            batch = rows[start + count:min(end, start + count + chunk)]
            done = batch >= 0
            done[done] = self.threats.table.resolved(batch[done], closure)
            if not done.all():
                return count + int(np.argmin(done))
            count += len(batch)
            chunk *= 4
        return count

    def _resolved_already(self, task: Task, base: tuple[int, int, int]) -> bool:
        """Whether orderings made since ``task`` was raised resolve it (then it is passed)."""
        candidate = self.candidate
        implied, instant = candidate.implied, candidate.instant
        if task.links or not any(all(implied(o.start, o.end, o.gap >= instant) for o in choice)
                                 for choice in task.options):
            return False
        self.trail.append((base, candidate.mark(), len(task.options)))
        self.position += 1
        return True

    def _begin(self, task: Task) -> None:
        """A task met for the first time: no option tried yet, the likeliest first."""
        self.tried = []
        meets = self.candidate.meets
        if len(task.options) == 2 and not task.links and not task.preferred and \
                meets(task.options[1]) and not meets(task.options[0]):
            # Try first the ordering the current schedule already meets: it costs nothing,
            # where the other would move events (and may fail after a long repair).
            task.options.reverse()

    def _place(self, task: Task, base: tuple[int, int, int]) -> bool:
        """Take the first of ``task``'s options from the current one on that fits; whether
        one did."""
        candidate = self.candidate
        while self.option < len(task.options):
            candidate.attempts += 1
            if candidate.attempts > candidate.max_attempts:
                raise GaveUp(candidate.attempts, f"{candidate.max_attempts} orderings tried "
                             "for one choice assignment (max_attempts)")
            mark = candidate.mark()
            cycle = candidate.apply(task.options[self.option])
            if cycle is None:
                self.trail.append((base, mark, self.option))
                if task.links:
                    candidate.links.extend(task.links[self.option])
                    self.push(self.threats.link_threats(task.links[self.option]))
                self.position += 1
                self.option = 0
                return True
            self.tried.append(tuple(cycle))
            candidate.undo(mark)
            self.option += 1
        return False

    def _back_up(self, task: Task) -> None:
        """Go back to the last decision and on to its next option; with none left, fail with
        the deepest decision none of whose options fitted."""
        if self.deepest is None or len(self.trail) >= self.deepest[0]:
            self.deepest = (len(self.trail), tuple(self.tried), task)
        if not self.trail:
            raise Failure(FailureKind.SEARCH, task=self.deepest[2], cycles=self.deepest[1],
                          involved=tuple(self.threats.threat(int(self.rows[i])) if t is None
                                         else t for i, t in enumerate(self.agenda)))
        (self.position, self.requirement, size), mark, last = self.trail.pop()
        self.candidate.undo(mark)
        del self.agenda[size:]
        while self.phases and size <= self.phases[-1]:
            self.phases.pop()
        self.option = last + 1
        self.tried = []  # the task backed into: its earlier options failed deeper, not here

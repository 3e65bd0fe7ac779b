"""The typed values the planner's modules pass between them and put on STN edges.

Owns the exact timebase (integer ticks), the edge labels (a TPN bound or an ordering the planner
adds), causal links, decisions, threats and the failures of a candidate. Computes nothing.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from fractions import Fraction

from grammar import ast

from engine.planning.tpn import TPN, Episode, Fluent, Requirement
from engine.planning.kinds import ConstraintKind
from engine.planning.values import Value, same_value

__all__ = [
    "INSTANT",
    "Timebase",
    "Side",
    "BoundLabel",
    "Ordering",
    "Label",
    "Link",
    "Task",
    "Write",
    "Threat",
    "FailureKind",
    "Failure",
    "GaveUp",
]

INSTANT = Fraction(1, 1000)
"""The least time between two events that must be strictly ordered (s): two writes of different
values to one attribute, or a write and a requirement it would break at that instant."""


@dataclass(frozen=True, slots=True)
class Timebase:
    """Exact time for one network: ``per_second`` ticks make a second, every bound an integer.

    ``per_second`` is the least common multiple of 1000 (so that INSTANT is one or more ticks)
    and the denominators of every finite bound (all decimals: a power of ten for most sketches).
    """

    per_second: int

    @staticmethod
    def of(tpn: TPN) -> Timebase:
        scale = INSTANT.denominator
        for c in tpn.constraints:
            for bound in (c.lb, c.ub):
                if isinstance(bound, Fraction):
                    scale = math.lcm(scale, bound.denominator)
        return Timebase(scale)

    @property
    def instant(self) -> int:
        return int(INSTANT * self.per_second)

    def ticks(self, seconds: Fraction | float) -> int | float:
        """Seconds as ticks; an open bound (infinity) stays infinite."""
        if isinstance(seconds, float):
            return seconds
        return int(seconds * self.per_second)

    def seconds(self, ticks: int | float) -> Fraction | float:
        return ticks if isinstance(ticks, float) else Fraction(ticks, self.per_second)


class Side(enum.Enum):
    """Which bound of a constraint an STN edge carries."""

    LOWER = "lb"
    UPPER = "ub"


@dataclass(frozen=True, slots=True)
class BoundLabel:
    """The STN edge of one bound of a TPN constraint (``constraint`` is its id)."""

    constraint: int
    side: Side


@dataclass(frozen=True, slots=True)
class Ordering:
    """An ordering the planner adds, ``t_end - t_start >= gap`` (ticks), with its reason."""

    start: int
    end: int
    gap: int
    kind: ConstraintKind
    text: str
    span: ast.Span


Label = BoundLabel | Ordering


@dataclass(frozen=True, slots=True)
class Link:
    """``producer_event`` (of episode ``producer``, None for the initial state) gives ``fluent``
    the ``value`` that ``consumer`` needs from ``begin`` to ``finish``; ``forbidden`` is set for a
    negated requirement, which only a write of that value breaks."""

    fluent: Fluent
    producer: int | None
    producer_event: int
    value: Value
    consumer: Episode
    begin: int
    finish: int
    requirement: Requirement
    forbidden: Value | None = None

    def broken_by(self, value: Value) -> bool:
        if self.forbidden is not None:
            return same_value(value, self.forbidden)
        return not same_value(value, self.value)


@dataclass(slots=True)
class Task:
    """A decision: each option is a tuple of orderings to add, with the links it makes.

    ``fluent`` is the attribute the decision is about; ``episodes`` are those whose presence made
    the decision (their guards belong to any conflict learned from it).
    """

    text: str
    span: ast.Span
    fluent: Fluent
    episodes: tuple[Episode, ...]
    options: list[tuple[Ordering, ...]] = field(default_factory=list)
    links: list[tuple[Link, ...]] = field(default_factory=list)
    preferred: bool = False  # the options come in the order to try them


class FailureKind(enum.Enum):
    """What made a candidate fail; engine.planning.explain turns each into a Conflict."""

    TEMPORAL = "temporal"          # the candidate's own network has a negative cycle
    NO_VALUE = "no value"          # a requirement reads an attribute that never has a value
    NEVER_HOLDS = "never holds"    # a requirement over attributes nobody writes is false
    OVERLOAD = "overload"          # requirements of one attribute cannot fit their window
    SEARCH = "search"              # a decision none of whose options fits
    UNCONTROLLABLE = "uncontrollable"  # contingent durations break the plan


class Failure(Exception):
    """A candidate that cannot be completed and the facts that show it.

    ``cycle``: the labels of a negative cycle (TEMPORAL). ``episode``/``requirement``: the
    requirement that cannot hold. ``task``/``cycles``: the decision whose every option failed,
    with the cycle each closed; ``involved`` every decision the search made on the way (SEARCH).
    ``overload``: the requirements that do not fit (OVERLOAD). ``verdict``: the controllability
    check that failed, naming the contingent durations (UNCONTROLLABLE).
    """

    def __init__(self, kind: FailureKind, *, cycle: tuple[Label, ...] = (),
                 episode: Episode | None = None, requirement: Requirement | None = None,
                 task: Task | None = None, cycles: tuple[tuple[Label, ...], ...] = (),
                 involved: tuple[Task, ...] = (), overload=None, verdict=None) -> None:
        super().__init__(kind.value)
        self.kind = kind
        self.cycle = cycle
        self.episode = episode
        self.requirement = requirement
        self.task = task
        self.cycles = cycles
        self.involved = involved
        self.overload = overload
        self.verdict = verdict


class GaveUp(Exception):
    """A budget ran out before the candidate was decided; ``limit`` says which."""

    def __init__(self, attempts: int, limit: str) -> None:
        super().__init__(limit)
        self.attempts = attempts
        self.limit = limit


@dataclass(frozen=True, slots=True)
class Write:
    """``episode`` writes ``value`` at ``event``."""

    episode: Episode
    event: int
    value: Value


@dataclass(frozen=True, slots=True)
class Threat:
    """A write that could break a link, not yet decided; ``rank`` is the link's place in the
    schedule's order of links, ``writer_rank`` that of the link the write produces (inf: none).
    """

    link: Link
    write: Write
    rank: int
    writer_rank: int | float

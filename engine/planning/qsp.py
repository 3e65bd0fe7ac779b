"""What planning returns: the qualitative state plan (QSP), the Conflict, and their JSON.

Owns the result types and their plain-data view (``to_json``), documented in docs/formats.md,
and the tightening of a QSP by constraints found after planning (a trajectory's timing). It
plans nothing: engine.planning.planner fills these in; the console renders them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction

from engine.planning import stnu
from engine.planning.values import Symbol, Value
from engine.planning.stn import STN, DispatchableNetwork, minimal_dispatchable
from engine.planning.tpn import Episode, Requirement
from engine.planning.kinds import ConstraintKind, PlanStatus

__all__ = [
    "EventWindow",
    "PlannedConstraint",
    "CausalLink",
    "ChosenBranch",
    "QSP",
    "ConflictItem",
    "Relaxation",
    "Conflict",
    "PlanResult",
    "Tightening",
    "tighten",
]


def _number(value: float | Fraction | None) -> float | int | None:
    """JSON has no infinity: open bounds print as null; whole numbers print without ``.0``
    (and exactly, at any size); other exact values print as the nearest float."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return None
    if isinstance(value, Fraction):
        return int(value) if value.denominator == 1 else float(value)
    return int(value) if float(value).is_integer() else float(value)


def _event(event: int) -> str:
    return f"e{event}"


def _episode(episode: int) -> str:
    return f"ep{episode}"


def _value(value: Value) -> object:
    return value.name if isinstance(value, Symbol) else value


@dataclass(frozen=True, slots=True)
class EventWindow:
    """An event and its ``[earliest, latest]`` time (s) relative to the mission start."""

    id: int
    name: str
    earliest: float
    latest: float

    @property
    def label(self) -> str:
        """``e12``: the event as JSON and text name it."""
        return _event(self.id)


@dataclass(frozen=True, slots=True)
class PlannedConstraint:
    """``lb <= t_to - t_from <= ub`` with its kind (program, episode, causal-link, threat, ...)."""

    source_event: int
    target_event: int
    lb: Fraction
    ub: Fraction | float
    kind: ConstraintKind
    source: str
    text: str


@dataclass(frozen=True, slots=True)
class CausalLink:
    """``producer`` (an episode id, or None for the initial state) gives ``consumer`` its
    ``requirement``; the value is protected from the production until the consumer is done."""

    producer: int | None
    consumer: int
    requirement: Requirement

    @property
    def producer_label(self) -> str:
        """``ep3``, or ``initial``."""
        return "initial" if self.producer is None else _episode(self.producer)


@dataclass(frozen=True, slots=True)
class ChosenBranch:
    """The alternative taken at a choice (both 0-based)."""

    choice: int
    alternative: int
    source: str


@dataclass(frozen=True, slots=True)
class QSP:
    """A qualitative state plan: windows, episodes, every constraint, causal links, choices.

    ``episodes`` are the TPN's episodes of the chosen branches, with the bounds planning gave
    them; their requirements and effects stay typed (engine.planning.tpn), text only in JSON.

    ``dispatchable`` is the minimal dispatchable network of the plan when it is small enough to
    compute all-pairs bounds, else None. The controllability verdicts are None when no episode
    is contingent.
    """

    program: str
    start: int
    end: int
    events: tuple[EventWindow, ...]
    episodes: tuple[Episode, ...]
    constraints: tuple[PlannedConstraint, ...]
    causal_links: tuple[CausalLink, ...]
    choices: tuple[ChosenBranch, ...]
    reward: float
    dispatchable: DispatchableNetwork | None = None
    strongly_controllable: bool | None = None
    dynamically_controllable: bool | None = None

    def to_json(self) -> dict:
        """The plan as JSON-ready data (docs/formats.md, "QSP JSON")."""
        data: dict = {
            "status": PlanStatus.OK.value,
            "program": self.program,
            "start": _event(self.start),
            "end": _event(self.end),
            "reward": _number(self.reward),
            "strongly_controllable": self.strongly_controllable,
            "dynamically_controllable": self.dynamically_controllable,
            "events": [{"id": e.label, "name": e.name, "earliest": _number(e.earliest),
                        "latest": _number(e.latest)} for e in self.events],
            "episodes": [{"id": e.label, "activity": e.activity,
                          "args": [_value(a) for a in e.args], "text": e.text,
                          "start": _event(e.start),
                          "end": _event(e.end),
                          "lb": _number(e.lb), "ub": _number(e.ub), "contingent": e.contingent,
                          "requirements": [str(r) for r in e.requirements],
                          "effects": [str(x) for x in e.effects],
                          "source": e.source} for e in self.episodes],
            "constraints": [{"from": _event(c.source_event), "to": _event(c.target_event),
                             "lb": _number(c.lb), "ub": _number(c.ub), "kind": c.kind.value,
                             "source": c.source,
                             "text": c.text} for c in self.constraints],
            "causal_links": [{"producer": link.producer_label,
                              "consumer": _episode(link.consumer),
                              "condition": str(link.requirement)}
                             for link in self.causal_links],
            "choices": [{"choice": c.choice, "alternative": c.alternative, "source": c.source}
                        for c in self.choices],
        }
        if self.dispatchable is not None:
            ids = [e.label for e in self.events]
            leaders = self.dispatchable.leader
            data["dispatchable"] = {
                "rigid": [{"event": ids[i], "leader": ids[int(leaders[i])],
                           "offset": _number(float(self.dispatchable.offset[i]))}
                          for i in range(len(ids)) if int(leaders[i]) != i],
                "edges": [{"from": ids[e.y], "to": ids[e.x], "ub": _number(e.weight)}
                          for e in self.dispatchable.edges],
            }
        return data


@dataclass(frozen=True, slots=True)
class ConflictItem:
    """One source constraint of a conflict: where it is written, the bound that takes part, why."""

    source: str
    bound: str
    text: str
    count: int = 1


@dataclass(frozen=True, slots=True)
class Relaxation:
    """The smallest single change of one source bound that makes the mission feasible."""

    source: str
    bound: str
    old: Fraction
    new: Fraction
    text: str


@dataclass(frozen=True, slots=True)
class Conflict:
    """Constraints that cannot hold together, the explanation with numbers, and a relaxation.

    ``choices`` are the choice assignments the conflict depends on (empty: it holds for every
    assignment, so the mission is infeasible). ``relaxations`` is the smallest set of bound
    changes (in total seconds moved) found to make the mission feasible together: one or several. ``details`` are the sentences behind a one-line
    explanation: when no ordering works, the decision that failed and why each of its options did.
    """

    items: tuple[ConflictItem, ...]
    explanation: str
    relaxation: Relaxation | None
    choices: frozenset[tuple[int, int]] = frozenset()
    details: tuple[str, ...] = ()
    relaxations: tuple[Relaxation, ...] = ()

    def to_json(self) -> dict:
        """``{"status": "infeasible", "conflict": [...], ...}`` (docs/formats.md)."""
        return {
            "status": PlanStatus.INFEASIBLE.value,
            "explanation": self.explanation,
            "conflict": [{"source": i.source, "bound": i.bound, "text": i.text, "count": i.count}
                         for i in self.items],
            "relaxation": None if self.relaxation is None else {
                "source": self.relaxation.source, "bound": self.relaxation.bound,
                "old": _number(self.relaxation.old), "new": _number(self.relaxation.new),
                "text": self.relaxation.text},
            "choices": [{"choice": c, "alternative": a} for c, a in sorted(self.choices)],
            "details": list(self.details),
            "relaxations": [{"source": r.source, "bound": r.bound, "old": _number(r.old),
                             "new": _number(r.new), "text": r.text} for r in self.relaxations],
        }


@dataclass(frozen=True, slots=True)
class PlanResult:
    """A planning outcome: a QSP when ``status`` is OK, else the Conflict that explains why not.

    ``learned`` are the conflicts found while searching the choices; ``candidates`` counts the
    choice assignments tried.
    """

    status: PlanStatus
    qsp: QSP | None
    conflict: Conflict | None
    learned: tuple[Conflict, ...] = ()
    candidates: int = 0

    def __post_init__(self) -> None:
        if (self.status is PlanStatus.OK) != (self.qsp is not None):
            raise ValueError(f"a {self.status.value} plan result "
                             f"{'without' if self.qsp is None else 'with'} a QSP: OK exactly when "
                             "there is a QSP")

    def to_json(self) -> dict:
        """The QSP JSON, or the conflict JSON, with the search figures."""
        if self.qsp is not None:
            data = self.qsp.to_json()
        elif self.conflict is not None:
            data = self.conflict.to_json()
            data["status"] = self.status.value
        else:
            data = {"status": self.status.value, "conflict": [], "relaxation": None}
        data["candidates"] = self.candidates
        data["learned_conflicts"] = [[{"choice": c, "alternative": a} for c, a in sorted(k.choices)]
                                     for k in self.learned]
        return data


# ------------------------------------------------------------------ tightening


@dataclass(frozen=True, slots=True)
class Tightening:
    """A QSP with constraints added after planning: the tightened plan, or the first added
    constraint the plan cannot meet and by how many seconds its bound overreaches."""

    qsp: QSP | None
    failed: PlannedConstraint | None = None
    shortfall: float | None = None


def tighten(qsp: QSP, added: Sequence[PlannedConstraint], *, slack: float = 1e-6) -> Tightening:
    """The QSP with ``added`` constraints joined to its temporal network, windows recomputed.

    The network is every constraint of the plan between its events, with each event also held
    to its planned window, so a tightened window is always inside the planned one. The added
    constraints join one by one; before each, the tightest bounds the network already implies
    on its pair of events (shortest paths) say whether it fits. The dispatchable form and the
    controllability verdicts are recomputed for the tightened network.

    Parameters
    ----------
    qsp
        A planned QSP.
    added
        ``lb <= t_to - t_from <= ub`` constraints between the QSP's events, in seconds.
    slack
        Seconds of round-off an added bound may overreach and still be met (it is then clipped
        to what the network allows).

    Returns
    -------
    Tightening
        With the tightened QSP, or with ``failed`` and ``shortfall`` (seconds) and no QSP.

    Examples
    --------
    >>> windows = (EventWindow(0, "start", 0.0, 0.0), EventWindow(1, "end", 0.0, 10.0))
    >>> move = PlannedConstraint(0, 1, Fraction(2), 10, ConstraintKind.EPISODE, "m.rmpl:1", "go")
    >>> plan = QSP("main", 0, 1, windows, (), (move,), (), (), 0.0)
    >>> flown = PlannedConstraint(0, 1, Fraction(7), math.inf, ConstraintKind.EPISODE, "leg 1", "")
    >>> tight = tighten(plan, [flown]).qsp.events[1]
    >>> tight.earliest, tight.latest
    (7.0, 10.0)
    >>> late = PlannedConstraint(0, 1, Fraction(12), math.inf, ConstraintKind.EPISODE, "leg 1", "")
    >>> tighten(plan, [late]).shortfall
    2.0
    """
    index = {e.id: k for k, e in enumerate(qsp.events)}
    origin = index[qsp.start]
    network = STN(len(index))
    for c in qsp.constraints:
        if c.source_event in index and c.target_event in index:
            network.add_interval(index[c.source_event], index[c.target_event], float(c.lb),
                                 float(c.ub))
    for e in qsp.events:
        network.add_interval(origin, index[e.id], e.earliest, e.latest)
    for c in added:
        first, second = index[c.source_event], index[c.target_event]
        most = network.distances_from(first)[second]             # t_to - t_from <= most
        least = -network.distances_from(first, reverse=True)[second]
        lb, ub = float(c.lb), float(c.ub)
        if lb > most + slack:
            return Tightening(None, c, lb - most)
        if ub < least - slack:
            return Tightening(None, c, least - ub)
        network.add_interval(first, second, min(lb, most), max(ub, least))
    earliest, latest = network.windows(origin)
    events = tuple(dataclasses.replace(e, earliest=max(float(earliest[index[e.id]]), e.earliest),
                                       latest=min(float(latest[index[e.id]]), e.latest))
                   for e in qsp.events)
    dispatchable = minimal_dispatchable(network) if qsp.dispatchable is not None else None
    strong, dynamic = _controllability(qsp, [*qsp.constraints, *added], index)
    return Tightening(dataclasses.replace(
        qsp, events=events, constraints=(*qsp.constraints, *added), dispatchable=dispatchable,
        strongly_controllable=strong, dynamically_controllable=dynamic))


def _controllability(qsp: QSP, constraints: Sequence[PlannedConstraint], index: dict[int, int]
                     ) -> tuple[bool | None, bool | None]:
    """Strong and dynamic controllability with the contingent episodes as contingent links and
    every other constraint as a requirement (None: no contingent episode, or not known)."""
    contingent = [e for e in qsp.episodes if e.contingent]
    if not contingent:
        return None, None
    spans = {(e.start, e.end, e.lb, e.ub) for e in contingent}
    # The exact bounds, not floats: a float would merge 2**53 and 2**53 + 1.
    requirements = [stnu.RequirementLink(index[c.source_event], index[c.target_event],
                                         c.lb, None if c.ub == math.inf else c.ub)
                    for c in constraints
                    if c.source_event in index and c.target_event in index
                    and not (c.kind is ConstraintKind.EPISODE
                             and (c.source_event, c.target_event, c.lb, c.ub) in spans)]
    links = [stnu.ContingentLink(index[e.start], index[e.end], e.lb, e.ub) for e in contingent]
    strong = stnu.strongly_controllable(len(index), requirements, links).controllable
    dynamic = qsp.dynamically_controllable
    if dynamic is not None:
        dynamic = stnu.dynamically_controllable(len(index), requirements, links).controllable
    return strong, dynamic

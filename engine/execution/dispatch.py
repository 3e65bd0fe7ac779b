"""The plan as the executive reads it, and the dispatchers that decide when its events happen.

Owns ``PlanView`` (the one place that knows the QSP's field names: events by index, activities
with their events and destinations, constraints) and the two dispatchers: fast dispatching over
the minimal dispatchable network, and incremental dispatching over the whole STN for plans past
its size limit. A dispatcher keeps the events that happened and each event's window; it knows no
vehicle, no world and no clock of its own (engine.execution.executive drives it).

Dispatching semantics (docs/formats.md, "Execution"): an event may happen when it is enabled
(every event that must precede it has happened) and the clock is inside its window, propagated
from the events that happened.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from grammar import ast

from engine.planning import stn as stnlib
from engine.planning.qsp import QSP
from engine.planning.tpn import Effect, Episode, Fluent
from engine.planning.values import Value
from engine.motion.vehicles import Vehicle

__all__ = [
    "EPSILON",
    "PIN",
    "PlanEvent",
    "PlanActivity",
    "PlanConstraint",
    "PlanView",
    "plan_view",
    "FastDispatcher",
    "IncrementalDispatcher",
]

# Times closer than this (s) are the same instant.
EPSILON = 1e-6
# How loosely an event that happened is pinned in a network (s), far below EPSILON.
PIN = 1e-9


# ------------------------------------------------------------------ the plan, as read


@dataclass(frozen=True, slots=True)
class PlanEvent:
    """One event: its index (0-based, the dispatchable network's), id, name and planned window."""

    index: int
    id: str
    name: str
    earliest: float
    latest: float


@dataclass(frozen=True, slots=True)
class PlanActivity:
    """One activity between two events (indices), with its program's arguments.
    ``destination`` is the place a move drives the vehicle to (the value its effect gives the
    vehicle's location), else None."""

    id: str
    activity: str
    text: str
    args: tuple[Value, ...]
    start: int
    end: int
    lb: float
    ub: float
    contingent: bool
    effects: tuple[Effect, ...]
    destination: int | None


@dataclass(frozen=True, slots=True)
class PlanConstraint:
    """``lb <= t[target] - t[source] <= ub`` between two event indices, with its text."""

    source: int
    target: int
    lb: float
    ub: float
    text: str


@dataclass(frozen=True)
class PlanView:
    """The plan as the executive reads it: indexed events, activities, constraints, and the
    minimal dispatchable network when the planner computed one."""

    events: tuple[PlanEvent, ...]
    activities: tuple[PlanActivity, ...]
    constraints: tuple[PlanConstraint, ...]
    start: int
    end: int
    dispatchable: stnlib.DispatchableNetwork | None

    def stn(self) -> stnlib.STN:
        """Every constraint as one STN, each edge labelled with its constraint's text."""
        network = stnlib.STN(len(self.events))
        for c in self.constraints:
            network.add_interval(c.source, c.target, c.lb, c.ub, label=c.text)
        return network


def plan_view(qsp: QSP, vehicle: Vehicle) -> PlanView:
    """Read a QSP: events by index, each activity's events, and which activities are moves.

    A move is an activity with an ``at :end`` effect on the vehicle's location
    (``Vehicle.location``, e.g. ``(location robot1)``); its destination is the place id it writes.
    """
    index = {e.id: i for i, e in enumerate(qsp.events)}
    events = tuple(PlanEvent(i, e.label, e.name, float(e.earliest), float(e.latest))
                   for i, e in enumerate(qsp.events))
    activities = tuple(PlanActivity(ep.label, ep.activity, ep.text, tuple(ep.args),
                                    index[ep.start], index[ep.end], float(ep.lb), float(ep.ub),
                                    bool(ep.contingent), tuple(ep.effects),
                                    _destination(ep, vehicle.location))
                       for ep in qsp.episodes)
    constraints = tuple(PlanConstraint(index[c.source_event], index[c.target_event], float(c.lb),
                                       float(c.ub), f"{c.text} ({c.source})")
                        for c in qsp.constraints)
    return PlanView(events, activities, constraints, index[qsp.start], index[qsp.end],
                    qsp.dispatchable)


def _destination(episode: Episode, location: Fluent | None) -> int | None:
    """The place id the episode's last ``at :end`` effect on ``location`` writes, if any."""
    destination = None
    for effect in episode.effects:
        if effect.when is ast.When.AT_END and effect.fluent == location and \
                isinstance(effect.value, int) and not isinstance(effect.value, bool):
            destination = effect.value
    return destination


# ------------------------------------------------------------------ dispatching


class FastDispatcher:
    """Fast dispatching over a minimal dispatchable network (Muscettola, Morris, Tsamardinos 1998).

    Each rigid component moves as one: its leader, which must be its earliest member (every
    ``offset`` >= 0), happens first and the others at their offsets after it. Windows are
    absolute times; executing a leader tightens only its neighbours in the network. A leader's
    predecessors are the leaders its non-positive edges reach (``t_x - t_y <= w <= 0`` makes
    ``x`` precede ``y``, or coincide with it): an activity's end is never left behind the events
    that wait for it.

    Raises
    ------
    ValueError
        When some component's leader is not its earliest member (a negative offset).
    """

    def __init__(self, network: stnlib.DispatchableNetwork, size: int) -> None:
        self.leader = np.asarray(network.leader, dtype=int)
        self.offset = np.asarray(network.offset, dtype=float)
        if (self.offset < 0).any():
            raise ValueError("a rigid component is led by a member that is not its earliest")
        self.lower = np.full(size, -math.inf)
        self.upper = np.full(size, math.inf)
        self.executed: dict[int, float] = {}
        self.out: list[list[tuple[int, float]]] = [[] for _ in range(size)]   # y -> (x, w)
        self.into: list[list[tuple[int, float]]] = [[] for _ in range(size)]  # x -> (y, w)
        self.predecessors: list[list[int]] = [[] for _ in range(size)]
        for edge in network.edges:
            self.out[edge.y].append((edge.x, edge.weight))
            self.into[edge.x].append((edge.y, edge.weight))
            if edge.weight <= 0:
                self.predecessors[edge.y].append(edge.x)
        self.members: dict[int, list[int]] = {}
        for e in range(size):
            self.members.setdefault(int(self.leader[e]), []).append(e)

    def window(self, event: int) -> tuple[float, float]:
        """The absolute times ``[earliest, latest]`` the event may still happen in."""
        lead = int(self.leader[event])
        return (self.lower[lead] + self.offset[event], self.upper[lead] + self.offset[event])

    def enabled(self, event: int) -> bool:
        """Whether every event that must precede it (its component's leader) has happened."""
        return all(p in self.executed for p in self.predecessors[int(self.leader[event])])

    def component(self, event: int) -> list[tuple[int, float]]:
        """The events that happen with ``event`` when it happens at time 0, with their offsets."""
        lead = int(self.leader[event])
        return [(m, float(self.offset[m] - self.offset[event])) for m in self.members[lead]]

    def execute(self, event: int, time: float) -> None:
        """Record that ``event`` happened at ``time`` and tighten its neighbours' windows."""
        lead = int(self.leader[event])
        self.executed[event] = time
        if sum(m in self.executed for m in self.members[lead]) > 1:
            return
        t = time - float(self.offset[event])
        self.lower[lead] = self.upper[lead] = t
        for x, w in self.out[lead]:
            self.upper[x] = min(self.upper[x], t + w)
        for y, w in self.into[lead]:
            self.lower[y] = max(self.lower[y], t - w)


class IncrementalDispatcher:
    """Dispatching over the whole STN, propagating on demand (for plans past the size limit).

    An event that happened is pinned to its time; windows are the shortest-path bounds from the
    start event (two Dijkstra passes), recomputed after the next event happens and only when
    asked for. An event is enabled when no event still to happen must precede it, by the
    tightest bound the network implies (one Dijkstra pass from the event).
    """

    def __init__(self, network: stnlib.STN, start: int) -> None:
        self.network = network
        self.start = start
        self.executed: dict[int, float] = {}
        self._windows: tuple[np.ndarray, np.ndarray] | None = None
        self.predecessors: list[list[int]] = [[] for _ in range(network.size)]
        # The edges that alone force an order (ties are settled by the full test in enabled).
        for edge in network.edges:
            if edge.weight < 0:
                self.predecessors[edge.y].append(edge.x)

    def window(self, event: int) -> tuple[float, float]:
        if self._windows is None:
            self._windows = self.network.windows(self.start)
        earliest, latest = self._windows
        base = self.executed.get(self.start, 0.0)
        return float(earliest[event]) + base, float(latest[event]) + base

    def enabled(self, event: int) -> bool:
        # An event x still to happen holds ``event`` back when it must come first: t_x < t_e,
        # or t_x <= t_e without being forced to coincide (ties between events that must
        # coincide go to the lower index).
        if not all(p in self.executed for p in self.predecessors[event]):
            return False
        after = self.network.distances_from(event)                 # bounds on t_x - t_e
        before = self.network.distances_from(event, reverse=True)  # bounds on t_e - t_x
        for x in range(self.network.size):
            if x == event or x in self.executed:
                continue
            if after[x] < 0 or (after[x] == 0 and (before[x] > 0 or x < event)):
                return False
        return True

    def component(self, event: int) -> list[tuple[int, float]]:
        return [(event, 0.0)]

    def execute(self, event: int, time: float) -> None:
        self.executed[event] = time
        if event == self.start:
            return
        base = self.executed.get(self.start, 0.0)
        # Pinned to within PIN of its time: an exact pin can close a cycle that is negative by
        # a float rounding (1e-15) and make the network look inconsistent.
        self.network.add_interval(self.start, event, time - base - PIN, time - base + PIN,
                                  label=f"event {event} happened at {time:.3f} s")
        self._windows = None

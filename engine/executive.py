"""The executive: dispatch a QSP's events, drive the simulated vehicle, monitor, replan, step.

Owns the plan as the executive reads it (``PlanView``: the one place that knows the QSP's field
names), the dispatchers (fast dispatching over the minimal dispatchable network, and incremental
dispatching over the whole STN for plans too large for one), the monitor and its replans, the
stepping interface (``step``, ``run``, ``pause``, ``resume``, ``abort``) and the execution's
record (``Execution``, written as execution.json and executed.csv). The vehicle, the disturbances
and the objects' state live in engine.simulation; the tracking QP in engine.mpc. Nothing here
prints.

Dispatching semantics (docs/formats.md, "Execution"): the start event happens at time 0. An event
happens at the first instant when it is enabled (every event that must precede it has happened),
the clock is inside its window (propagated from the events that happened), and, when it ends an
activity, the activity is done in the world. The windows are propagated after each event.
"""

from __future__ import annotations

import enum
import io
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from shapely.geometry import LineString, Point, Polygon

from engine import stn as stnlib
from engine.domain import Domain
from engine.values import Value
from engine.dsg import SceneGraph, symbol
from engine.executive_model import ExecutiveModel
from engine.files import write_atomic
from engine.mpc import Tracker, safe_polygon
from engine.qsp import QSP
from engine.simulation import (Disturbance, DisturbanceKind, FreeSpace, NoRouteError,
                               SimulatedVehicle, VehicleState, WorldState, door_blocker,
                               effect_target)
from engine.vehicles import Vehicle

__all__ = [
    "PlanEvent",
    "PlanActivity",
    "PlanConstraint",
    "PlanView",
    "plan_view",
    "FastDispatcher",
    "IncrementalDispatcher",
    "ExecutionStatus",
    "ReplanKind",
    "Replan",
    "DispatchedEvent",
    "StepReport",
    "Execution",
    "Settings",
    "Executive",
    "start_execution",
    "write_execution",
    "plot_execution",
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
    """One activity between two events (indices). ``destination`` is the place a move drives
    the vehicle to (the value its effect gives the vehicle's location), else None."""

    id: str
    activity: str
    text: str
    start: int
    end: int
    lb: float
    ub: float
    contingent: bool
    effects: tuple[str, ...]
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


def _format_arg(value: object) -> str:
    # Scene-graph node ids (64-bit symbols) read as the console shows them, P(12).
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 2 ** 32:
        return symbol(value)
    return getattr(value, "name", None) or str(value)


def plan_view(qsp: QSP, vehicle: Vehicle) -> PlanView:
    """Read a QSP: events by index, each activity's events, and which activities are moves.

    A move is an activity with an ``at :end`` effect on the vehicle's location variable (its
    ``rmpl_vars``, e.g. ``robot1.location``); its destination is the place id it writes.
    """
    index = {e.id: i for i, e in enumerate(qsp.events)}
    events = tuple(PlanEvent(i, e.label, e.name, float(e.earliest), float(e.latest))
                   for i, e in enumerate(qsp.events))
    location = tuple(vehicle.rmpl_vars[0].split(".", 1)) if vehicle.rmpl_vars else ()
    activities = []
    for ep in qsp.episodes:
        destination = None
        for effect in ep.effects:
            target = effect_target(effect) if ":end" in effect else None
            if target is not None and (target[0], target[1]) == location and isinstance(
                    target[2], int) and not isinstance(target[2], bool):
                destination = target[2]
        text = f"({ep.activity} {' '.join(_format_arg(a) for a in ep.args)})"
        activities.append(PlanActivity(ep.label, ep.activity, text, index[ep.start], index[ep.end],
                                       float(ep.lb), float(ep.ub), bool(ep.contingent),
                                       tuple(ep.effects), destination))
    constraints = tuple(PlanConstraint(index[c.source_event], index[c.target_event], float(c.lb),
                                       float(c.ub), f"{c.text} ({c.source})")
                        for c in qsp.constraints)
    return PlanView(events, tuple(activities), constraints, index[qsp.start], index[qsp.end],
                    qsp.dispatchable)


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


# ------------------------------------------------------------------ the record


class ExecutionStatus(enum.Enum):
    """Where an execution stands."""

    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"


class ReplanKind(enum.Enum):
    """What a replan changed: the vehicle's path, or the schedule of the plan."""

    TRAJECTORY = "trajectory"
    PLAN = "plan"


@dataclass(frozen=True, slots=True)
class Replan:
    """A replan at ``time``: why, and what it changed."""

    time: float
    reason: str
    what: ReplanKind

    def to_json(self) -> dict:
        return {"time": round(self.time, 3), "reason": self.reason, "what": self.what.value}


@dataclass(frozen=True, slots=True)
class DispatchedEvent:
    """An event that happened: its id and name, its time, and the activity it starts or ends."""

    id: str
    name: str
    time: float
    activity: str | None

    def to_json(self) -> dict:
        return {"id": self.id, "time": round(self.time, 3), "activity": self.activity}


@dataclass(frozen=True)
class StepReport:
    """What one step did: the time and vehicle state at its end, the events dispatched, the
    activities started and finished, the replans, the execution's status after it, and how
    many events are still to happen."""

    time: float
    state: VehicleState
    events: tuple[DispatchedEvent, ...]
    started: tuple[str, ...]
    finished: tuple[str, ...]
    replans: tuple[Replan, ...]
    status: ExecutionStatus
    reason: str
    remaining: int = 0

    def to_json(self) -> dict:
        return {"time": round(self.time, 3), "state": self.state.to_json(),
                "events": [e.to_json() for e in self.events], "started": list(self.started),
                "finished": list(self.finished), "replans": [r.to_json() for r in self.replans],
                "status": self.status.value, "reason": self.reason, "remaining": self.remaining}


@dataclass(frozen=True)
class Execution:
    """A whole execution: its outcome, every event and replan, the final state of the objects,
    and the executed trajectory (``samples``: columns t, x, y, vx, vy, ax, ay; ``regions``)."""

    status: ExecutionStatus
    reason: str
    events: tuple[DispatchedEvent, ...]
    replans: tuple[Replan, ...]
    final_state: Mapping[str, Mapping[str, object]]
    seed: int
    disturbances: tuple[Disturbance, ...]
    samples: np.ndarray
    regions: tuple[str, ...]
    planned: tuple[np.ndarray, ...]
    steps: tuple[StepReport, ...] = ()

    @property
    def succeeded(self) -> bool:
        return self.status is ExecutionStatus.SUCCEEDED

    def to_json(self) -> dict:
        """The execution.json document (docs/formats.md, "Execution")."""
        return {"status": self.status.value, "reason": self.reason,
                "events": [e.to_json() for e in self.events],
                "replans": [r.to_json() for r in self.replans],
                "final_state": {o: dict(a) for o, a in self.final_state.items()},
                "seed": self.seed, "disturbances": [str(d) for d in self.disturbances],
                "duration": round(float(self.samples[-1, 0]), 3) if len(self.samples) else 0.0,
                "samples": int(len(self.samples))}

    def csv(self) -> str:
        """executed.csv: ``t,x,y,vx,vy,ax,ay,region``, one row per control step."""
        out = io.StringIO()
        out.write("t,x,y,vx,vy,ax,ay,region\n")
        for row, region in zip(self.samples, self.regions):
            out.write(",".join(f"{v:.4f}" for v in row) + f",{region}\n")
        return out.getvalue()


def plot_execution(axes, execution: Execution, *, colour: str = "#d62728") -> list:
    """Draw an execution on matplotlib ``axes``: each planned route dashed (replans included),
    the executed path solid, the vehicle's last position a dot. Returns the artists added."""
    artists = []
    for k, route in enumerate(execution.planned):
        artists += axes.plot(route[:, 0], route[:, 1], linestyle="--", linewidth=0.8,
                             color="#1f4e9c", label="planned" if k == 0 else None)
    if len(execution.samples):
        xy = execution.samples[:, 1:3]
        artists += axes.plot(xy[:, 0], xy[:, 1], linewidth=1.2, color=colour, label="executed")
        artists += axes.plot(xy[-1, 0], xy[-1, 1], marker="o", markersize=5, color=colour,
                             linestyle="none")
    return artists


def write_execution(execution: Execution, folder: Path) -> dict[str, Path]:
    """Write execution.json and executed.csv into ``folder`` (atomically)."""
    return {
        "execution.json": write_atomic(folder / "execution.json",
                                       (json.dumps(execution.to_json(), indent=2) + "\n").encode()),
        "executed.csv": write_atomic(folder / "executed.csv", execution.csv().encode()),
    }


# ------------------------------------------------------------------ the executive


@dataclass(frozen=True)
class Settings:
    """The executive's tuning: control step (s), MPC horizon (steps), how far off the path
    (m) triggers a replan, how close (m) and slow (m/s) counts as arrived, how far (m) the
    vehicle sees a closed door, the safety margin (m) beyond the vehicle's radius."""

    dt: float = 0.1
    horizon: int = 15
    tolerance: float = 0.5
    arrival: float = 0.2
    settled_speed: float = 0.15
    sensing: float = 3.0
    margin: float = 0.05
    push: float = 1.0
    max_time: float | None = None


@dataclass
class _Leg:
    """The reference of one move (the one place engine.trajectory's Trajectory will replace):
    a free-space polyline from where the move began to its goal, with its arc length."""

    activity: PlanActivity
    goal: np.ndarray
    route: np.ndarray
    length: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        steps = np.linalg.norm(np.diff(self.route, axis=0), axis=1)
        self.length = np.concatenate([[0.0], np.cumsum(steps)])

    @property
    def total(self) -> float:
        return float(self.length[-1])

    def project(self, point: np.ndarray) -> tuple[float, float]:
        """Arc length of the nearest point of the route, and the distance to it."""
        a, b = self.route[:-1], self.route[1:]
        d = b - a
        span = np.maximum((d * d).sum(axis=1), 1e-12)
        s = np.clip(((point - a) * d).sum(axis=1) / span, 0.0, 1.0)
        nearest = a + s[:, None] * d
        gaps = np.linalg.norm(nearest - point, axis=1)
        k = int(np.argmin(gaps))
        return float(self.length[k] + s[k] * math.sqrt(span[k])), float(gaps[k])

    def at(self, s: np.ndarray) -> np.ndarray:
        s = np.clip(s, 0.0, self.total)
        return np.stack([np.interp(s, self.length, self.route[:, i]) for i in range(2)], axis=1)

    def direction(self, s: float) -> np.ndarray:
        k = int(np.clip(np.searchsorted(self.length, s, side="right") - 1, 0,
                        len(self.route) - 2))
        d = self.route[k + 1] - self.route[k]
        return d / max(float(np.linalg.norm(d)), 1e-12)


_FREE_SPACES: list[tuple[ExecutiveModel, float, FreeSpace]] = []


def _free_space(model: ExecutiveModel, clearance: float) -> FreeSpace:
    """The model's free space for a vehicle of this clearance: a copy of one kept for the last
    few models, since every execution of a mission needs the same."""
    for kept, kept_clearance, free in _FREE_SPACES:
        if kept is model and kept_clearance == clearance:
            return free.copy()
    free = FreeSpace(model.obstacles, model.bounds, clearance)
    _FREE_SPACES.append((model, clearance, free))
    del _FREE_SPACES[:-4]
    return free.copy()


def _travel_time(distance: float, speed: float, accel: float) -> float:
    """Least time to cover ``distance`` from rest to rest at top ``speed`` and ``accel``."""
    if distance <= 0:
        return 0.0
    if distance >= speed * speed / accel:
        return distance / speed + speed / accel
    return 2.0 * math.sqrt(distance / accel)


class Executive:
    """Runs one plan in simulation, one event at a time.

    Parameters
    ----------
    view
        The plan (``plan_view``).
    model
        The executive's model: vehicles, obstacles, start, map bounds.
    places
        The position (x, y) of each place a move may drive to.
    standing
        Where the vehicle should stand when a move ends at a place: the interest region of the
        target at that place (a move to a place without one ends on the place itself).
    initial_state
        The RMPL objects' attributes before the mission (object -> accessor -> value).
    seed
        Seeds every random draw (activity durations, noise): the same seed, the same run.
    disturbances
        What goes wrong (engine.simulation.Disturbance).
    doors
        The polygon of each closed door, by its ``block:A/B`` text.
    settings
        The executive's tuning.
    """

    def __init__(self, view: PlanView, model: ExecutiveModel, places: Mapping[int, np.ndarray],
                 initial_state: Mapping[str, Mapping[str, Value]], *, seed: int = 0,
                 disturbances: Sequence[Disturbance] = (), doors: Mapping[str, Polygon] = {},
                 standing: Mapping[int, Polygon] = {}, settings: Settings = Settings()) -> None:
        self.view, self.model, self.settings = view, model, settings
        self.places = {k: np.asarray(v, dtype=float) for k, v in places.items()}
        self.standing = dict(standing)
        self.seed, self.disturbances = int(seed), tuple(disturbances)
        self.rng = np.random.default_rng(self.seed)
        vehicle = model.vehicles[0]
        self.vehicle = vehicle
        self.top_speed = float(np.min(np.abs(vehicle.velocity_bounds)))
        self.top_accel = float(np.min(np.abs(vehicle.accel_bounds)))
        fraction = next((d.value for d in self.disturbances if d.kind is DisturbanceKind.SLOW),
                        1.0)
        noise = next((d.value for d in self.disturbances if d.kind is DisturbanceKind.NOISE), 0.0)
        self.plant = SimulatedVehicle(np.array(model.start), vehicle.velocity_bounds,
                                      vehicle.accel_bounds, fraction=fraction, noise=noise,
                                      rng=np.random.default_rng([self.seed, 1]))
        self.free = _free_space(model, vehicle.radius + settings.margin)
        self._routes: dict[tuple, np.ndarray] = {}
        self.closed_doors = dict(doors)
        self.sensed: set[str] = set()
        self.tracker = Tracker(vehicle.velocity_bounds, vehicle.accel_bounds, settings.dt,
                               settings.horizon)
        self.believed_fraction = 1.0
        self._ratios: list[float] = []
        self.pushes_left = sum(d.kind is DisturbanceKind.PUSH for d in self.disturbances)
        self.dispatcher = self._dispatcher(view)
        self.world = WorldState(initial_state)
        self.starts = {a.start: a for a in view.activities}
        self.ends = {a.end: a for a in view.activities}
        self.running: dict[str, float] = {}    # activity id -> when it started
        self.done_at: dict[str, float] = {}    # non-move activity id -> when it is done
        self.finished: set[str] = set()
        self.leg: _Leg | None = None
        self.planned: list[np.ndarray] = []
        self.pending_rigid: dict[int, float] = {}
        self.time = 0.0
        self.status = ExecutionStatus.RUNNING
        self.reason = ""
        self.paused = False
        self.events: list[DispatchedEvent] = []
        self.replans: list[Replan] = []
        self.history: list[StepReport] = []
        self._samples: list[tuple[float, ...]] = []
        self._regions: list[str] = []
        self._step_events: list[DispatchedEvent] = []
        self._step_started: list[str] = []
        self._step_finished: list[str] = []
        self._step_replans: list[Replan] = []
        self.deadline = max((e.latest for e in view.events if math.isfinite(e.latest)),
                            default=math.inf)
        self.max_time = settings.max_time if settings.max_time is not None else (
            self.deadline + 60.0 if math.isfinite(self.deadline) else 24 * 3600.0)
        self._record()

    # ------------------------------------------------------------ public

    def step(self, n: int = 1) -> StepReport:
        """Run until ``n`` more dispatch instants have passed (or the execution ends).

        Returns what happened over those instants (their events, activities, replans), the
        time and vehicle state at the end.
        """
        for _ in range(max(1, n)):
            if self.status is not ExecutionStatus.RUNNING:
                break
            self._to_next_event()
        return self._report()

    def run(self) -> Execution:
        """Step until the execution ends or is paused; the execution so far."""
        while self.status is ExecutionStatus.RUNNING and not self.paused:
            self.step()
        return self.execution()

    def pause(self) -> None:
        """Make ``run`` stop after the step it is in (``step`` still works)."""
        self.paused = True

    def resume(self) -> Execution:
        """Clear a pause and run on to the end."""
        self.paused = False
        return self.run()

    def abort(self, reason: str = "aborted by the operator") -> StepReport:
        """Stop the vehicle safely and end the execution as failed."""
        if self.status is ExecutionStatus.RUNNING:
            self._fail(reason)
        return self._report()

    def execution(self) -> Execution:
        """The record so far (final once ``status`` is not RUNNING)."""
        return Execution(self.status, self.reason, tuple(self.events), tuple(self.replans),
                         self.world.to_json(), self.seed, self.disturbances,
                         np.array(self._samples, dtype=float).reshape(-1, 7),
                         tuple(self._regions), tuple(self.planned), tuple(self.history))

    def tick(self) -> VehicleState:
        """One control step: dispatch what is due now, else track, simulate and monitor for one
        control step (or up to the next thing due). The step's news go to the next report."""
        if self.status is ExecutionStatus.RUNNING and not self._dispatch_now() \
                and self.status is ExecutionStatus.RUNNING:
            if len(self.dispatcher.executed) == len(self.view.events):
                self._succeed()
            else:
                self._control_step(self._next_wakeup())
                self._monitor()
        return self.plant.state

    def replan(self, reason: str = "asked for by the operator") -> StepReport:
        """Replan now: a new path from where the vehicle is for the move under way, and the
        schedule checked against what the moves still need (recomputed when it must be)."""
        if self.status is ExecutionStatus.RUNNING:
            if self.leg is not None:
                self._replan_trajectory(reason, recompute=True)
            else:
                self._check_schedule(reason, recompute=True)
        return self._report()

    def current(self) -> StepReport:
        """Where the execution stands now, with nothing new to report."""
        return StepReport(self.time, self.plant.state, (), (), (), (), self.status, self.reason,
                          self._remaining())

    def _remaining(self) -> int:
        return len(self.view.events) - len(self.dispatcher.executed)

    @property
    def state(self) -> VehicleState:
        return self.plant.state

    # ------------------------------------------------------------ dispatching

    def _dispatcher(self, view: PlanView):
        # Fast dispatching needs each rigid component led by its earliest member; a network
        # led otherwise (or none, past the planner's size limit) is dispatched over the STN.
        network = view.dispatchable
        if network is not None and not (np.asarray(network.offset) < 0).any():
            return FastDispatcher(network, len(view.events))
        return IncrementalDispatcher(view.stn(), view.start)

    def _to_next_event(self) -> None:
        """Advance the clock to the next instant an event happens, and dispatch there."""
        while self.status is ExecutionStatus.RUNNING:
            if self._dispatch_now():
                return
            if self.status is not ExecutionStatus.RUNNING:
                return
            if len(self.dispatcher.executed) == len(self.view.events):
                self._succeed()
                return
            if self.time > self.max_time:
                self._fail(f"no event could happen for too long (clock at {self.time:.1f} s)")
                return
            self._control_step(self._next_wakeup())
            self._monitor()

    def _ready(self, event: int) -> bool:
        # The cheap tests first: the full enabling test may search the whole network.
        d = self.dispatcher
        if self.status is not ExecutionStatus.RUNNING or event in d.executed \
                or event in self.pending_rigid:
            return False
        earliest, latest = d.window(event)
        activity = self.ends.get(event)
        if activity is not None and activity.contingent and self.time < earliest - EPSILON \
                and self._activity_done(activity):
            # Nature chose the end: it is observed, and it came before the schedule allows.
            self._fail(f"{activity.text} ended at {self.time:.2f} s, before its window opens at "
                       f"{earliest:.2f} s: its duration is contingent and the schedule "
                       f"cannot wait for it")
            return False
        if self.time < earliest - EPSILON or self.time > latest + EPSILON:
            return False
        if any(offset < -EPSILON for _, offset in d.component(event)):
            return False     # the component begins with an earlier member
        if activity is not None and not self._activity_done(activity):
            return False
        return d.enabled(event)

    def _dispatch_now(self) -> bool:
        """Dispatch every event that can happen now; whether any did."""
        happened = False
        for event, at in sorted(self.pending_rigid.items(), key=lambda kv: kv[1]):
            if at <= self.time + EPSILON:
                del self.pending_rigid[event]
                activity = self.ends.get(event)
                if activity is not None and not self._activity_done(activity):
                    self._fail(f"{activity.text} is not done at {self.time:.2f} s, when the plan "
                               f"fixes its end")
                    return happened
                self._happen(event, at)
                happened = True
        progress = True
        while progress and self.status is ExecutionStatus.RUNNING:
            progress = False
            for event in range(len(self.view.events)):
                if self._ready(event):
                    component = self.dispatcher.component(event)
                    self._happen(event, self.time)
                    for member, offset in component:
                        if member == event or member in self.dispatcher.executed:
                            continue
                        if offset > EPSILON:
                            self.pending_rigid[member] = self.time + offset
                        else:
                            self._happen(member, self.time)
                    happened = progress = True
        if self.status is ExecutionStatus.RUNNING:
            self._check_windows()
        return happened

    def _happen(self, event: int, time: float) -> None:
        # An event dispatched within EPSILON of its window happens on the window's edge, so
        # that the record (and the pinned network) meets the window exactly.
        earliest, latest = self.dispatcher.window(event)
        time = float(min(max(time, earliest), latest)) if earliest <= latest else float(time)
        self.dispatcher.execute(event, time)
        info = self.view.events[event]
        finished = self.ends.get(event)
        started = self.starts.get(event)
        label = (finished or started).text if (finished or started) else None
        record = DispatchedEvent(info.id, info.name, float(time), label)
        self.events.append(record)
        self._step_events.append(record)
        if finished is not None:
            self._finish(finished)
        if started is not None:
            self._start(started)

    def _start(self, activity: PlanActivity) -> None:
        self.running[activity.id] = self.time
        self._step_started.append(activity.text)
        for effect in activity.effects:
            self.world.apply(effect, "start")
        if activity.destination is not None:
            self._begin_leg(activity)
        else:
            high = activity.ub if math.isfinite(activity.ub) else activity.lb + 1.0
            self.done_at[activity.id] = self.time + float(self.rng.uniform(activity.lb, high))

    def _finish(self, activity: PlanActivity) -> None:
        self.running.pop(activity.id, None)
        self.finished.add(activity.id)
        self._step_finished.append(activity.text)
        for effect in activity.effects:
            self.world.apply(effect, "end")
        if self.leg is not None and self.leg.activity.id == activity.id:
            self.leg = None

    def _activity_done(self, activity: PlanActivity) -> bool:
        if activity.id not in self.running:
            return False
        if activity.destination is not None:
            if self.leg is None or self.leg.activity.id != activity.id:
                return False
            s = self.plant.state
            return (float(np.linalg.norm(s.position - self.leg.goal)) <= self.settings.arrival
                    and float(np.linalg.norm(s.velocity)) <= self.settings.settled_speed)
        return self.time >= self.done_at[activity.id] - EPSILON

    def _next_wakeup(self) -> float:
        """The next time something is due: a window opening, an activity done, a rigid event."""
        due = [self.time + self.settings.dt]
        due += [at for at in self.pending_rigid.values()]
        due += [at for aid, at in self.done_at.items() if aid in self.running]
        d = self.dispatcher
        for event in range(len(self.view.events)):
            if event in d.executed:
                continue
            earliest, _ = d.window(event)
            if earliest > self.time + EPSILON:
                due.append(earliest)
        # What is due within EPSILON of now was dealt with now (the same instant).
        return min(d for d in due if d > self.time + EPSILON)

    def _check_windows(self) -> None:
        """A window that has closed on an event still to happen: reschedule, or fail."""
        d = self.dispatcher
        for event in range(len(self.view.events)):
            if event in d.executed or event in self.pending_rigid:
                continue
            _, latest = d.window(event)
            if self.time > latest + EPSILON:
                info = self.view.events[event]
                activity = self.ends.get(event)
                what = (f"{activity.text} overran: it is not done by {latest:.2f} s"
                        if activity is not None and activity.id in self.running
                        else f"{info.name} can no longer happen by {latest:.2f} s")
                self._check_schedule(what, recompute=True)
                return

    # ------------------------------------------------------------ moving

    def _begin_leg(self, activity: PlanActivity) -> None:
        goal = self._goal(activity.destination)
        if goal is None:
            self._fail(f"{activity.text}: the scene graph has no place {activity.destination}")
            return
        try:
            route = self._route(self.plant.state.position, goal)
        except NoRouteError:
            self._fail(f"{activity.text}: no free path leads from "
                       f"({self.plant.state.position[0]:.1f}, "
                       f"{self.plant.state.position[1]:.1f}) to its goal at "
                       f"({goal[0]:.1f}, {goal[1]:.1f})" + self._closed_text())
            return
        self.leg = _Leg(activity, goal, route)
        self.planned.append(route)

    def _route(self, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """A free-space route, kept while the free space stays as it is."""
        key = (tuple(np.round(start, 9)), tuple(np.round(goal, 9)), self.free.version)
        if key not in self._routes:
            self._routes[key] = self.free.route(start, goal)
        return self._routes[key]

    def _goal(self, place: int) -> np.ndarray | None:
        """Where a move to ``place`` ends: the free point of the place's interest region nearest
        the place, or the place itself (moved off a blocked cell) when it has none."""
        position = self.places.get(place)
        if position is None:
            return None
        return self.free.nearest_free(position, self.standing.get(place))

    def _closed_text(self) -> str:
        """Why no path: the doors seen closed, else the passages too narrow for the vehicle."""
        if self.sensed:
            return f" (closed: the door {', the door '.join(sorted(self.sensed))})"
        return (f" (for a vehicle of radius {self.vehicle.radius:g} m, kept "
                f"{self.settings.margin:g} m further from obstacles: every way there is narrower "
                f"than {2 * self.free.clearance:.2f} m)")

    def _reference(self, leg: _Leg) -> tuple[np.ndarray, np.ndarray]:
        """Where to be at the next N control steps: along the route at a speed that can stop
        at the goal (the reference the tracker follows)."""
        s0, _ = leg.project(self.plant.state.position)
        dt, n = self.settings.dt, self.settings.horizon
        speed = self.top_speed * self.believed_fraction * 0.95
        accel = self.top_accel * self.believed_fraction * 0.8
        s, arcs, speeds = s0, [], []
        v = float(np.linalg.norm(self.plant.state.velocity))
        for _ in range(n):
            remaining = leg.total - s
            v = min(speed, v + accel * dt, math.sqrt(max(0.0, 2 * accel * remaining)))
            s = min(leg.total, s + v * dt)
            arcs.append(s)
            speeds.append(v)
        arcs_a = np.array(arcs)
        positions = leg.at(arcs_a)
        directions = np.array([leg.direction(a) for a in arcs_a])
        return positions, directions * np.array(speeds)[:, None]

    def _control_step(self, until: float) -> None:
        dt = min(self.settings.dt, until - self.time)
        s = self.plant.state
        command = np.zeros(2)
        if self.leg is not None:
            reference, velocity = self._reference(self.leg)
            region = safe_polygon(self.free, s.position,
                                  self.top_speed * self.settings.dt * self.settings.horizon + 0.5)
            solved = self.tracker.solve(s.position, s.velocity, reference, velocity, region)
            command = solved if solved is not None else self._brake(s.velocity, dt)
        elif float(np.linalg.norm(s.velocity)) > 1e-9:
            command = self._brake(s.velocity, dt)
        before = s.velocity
        state = self.plant.advance(command, dt)
        self.time = state.time
        self._observe_actuator(command, (state.velocity - before) / dt if dt > 0 else command)
        self._record()

    def _brake(self, velocity: np.ndarray, dt: float) -> np.ndarray:
        return np.clip(-velocity / max(dt, 1e-9), -self.top_accel, self.top_accel)

    def _observe_actuator(self, command: np.ndarray, achieved: np.ndarray) -> None:
        asked = float(np.linalg.norm(command))
        if asked < 0.3 * self.top_accel:
            return
        self._ratios.append(min(1.0, float(np.linalg.norm(achieved)) / asked))
        del self._ratios[:-10]

    def _record(self) -> None:
        s = self.plant.state
        self._samples.append((s.time, *s.position, *s.velocity, *s.acceleration))
        self._regions.append(self._region_of(s.position))

    def _region_of(self, position: np.ndarray) -> str:
        """The region a sample lies in: until the model carries safe regions, the interest
        region the vehicle stands in (empty when none)."""
        point = Point(float(position[0]), float(position[1]))
        for region in self.model.interest_regions:
            if region.polygon.contains(point):
                return region.name
        return ""

    # ------------------------------------------------------------ monitoring

    def _monitor(self) -> None:
        if self.status is not ExecutionStatus.RUNNING:
            return
        self._sense_doors()
        if self.status is not ExecutionStatus.RUNNING or self.leg is None:
            return
        self._maybe_push()
        _, off = self.leg.project(self.plant.state.position)
        if off > self.settings.tolerance:
            self._replan_trajectory(f"{off:.2f} m off the path of {self.leg.activity.text} "
                                    f"(tolerance {self.settings.tolerance:g} m)")
            return
        if len(self._ratios) >= 5:
            observed = float(np.median(self._ratios))
            if observed < 0.9 * self.believed_fraction:
                self.believed_fraction = observed
                self.tracker = Tracker(self.vehicle.velocity_bounds * observed,
                                       self.vehicle.accel_bounds * observed, self.settings.dt,
                                       self.settings.horizon)
                self._replan(f"the actuator delivers {observed:.0%} of the commanded "
                             f"acceleration: tracking at the reduced bounds",
                             ReplanKind.TRAJECTORY)
                self._ratios.clear()
                self._check_schedule(f"the actuator delivers {observed:.0%} of its bounds",
                                     recompute=True)
                return
        self._check_arrival_window()

    def _check_arrival_window(self) -> None:
        """Whether the move under way can still end inside its window."""
        leg = self.leg
        s, _ = leg.project(self.plant.state.position)
        remaining = _travel_time(leg.total - s, self.top_speed * self.believed_fraction,
                                 self.top_accel * self.believed_fraction)
        _, latest = self.dispatcher.window(leg.activity.end)
        if self.time + remaining > latest + EPSILON:
            self._check_schedule(f"{leg.activity.text} needs {remaining:.1f} s more and cannot "
                                 f"end by {latest:.2f} s", recompute=True)

    def _sense_doors(self) -> None:
        position = Point(*self.plant.state.position)
        for name, polygon in self.closed_doors.items():
            if name in self.sensed or polygon.distance(position) > self.settings.sensing:
                continue
            self.sensed.add(name)
            self.free.close(polygon)
            if self.leg is not None and LineString(self.leg.route).distance(polygon) <= \
                    self.free.clearance + self.free.cell:
                self._replan_trajectory(f"the door {name} is closed", recompute=True)
                if self.status is not ExecutionStatus.RUNNING:
                    return

    def _maybe_push(self) -> None:
        leg = self.leg
        if self.pushes_left <= 0 or leg.total < 4.0:
            return
        s, _ = leg.project(self.plant.state.position)
        if s < leg.total / 2:
            return
        normal = leg.direction(s) @ np.array([[0.0, 1.0], [-1.0, 0.0]])
        here = self.plant.state.position
        for size in (self.settings.push, 0.8 * self.settings.push, 0.6 * self.settings.push):
            for side in (1.0, -1.0):
                offset = side * size * normal
                if self.free.segment_free(here, here + offset):
                    self.pushes_left -= 1
                    self.plant.push(offset)
                    self._record()
                    return

    def _replan_trajectory(self, reason: str, recompute: bool = False) -> None:
        leg = self.leg
        try:
            route = self._route(self.plant.state.position, leg.goal)
        except NoRouteError:
            self._fail(f"{reason}: no free path leads from here to the goal of "
                       f"{leg.activity.text}" + self._closed_text())
            return
        self.leg = _Leg(leg.activity, leg.goal, route)
        self.planned.append(route)
        self._replan(reason, ReplanKind.TRAJECTORY)
        self._check_schedule(reason, recompute)

    def _replan(self, reason: str, what: ReplanKind) -> None:
        replan = Replan(float(self.time), reason, what)
        self.replans.append(replan)
        self._step_replans.append(replan)

    # ------------------------------------------------------------ rescheduling

    def _leg_estimates(self) -> dict[str, tuple[float, str]]:
        """The least time each move still to finish needs, and how that was found."""
        speed = self.top_speed * self.believed_fraction
        accel = self.top_accel * self.believed_fraction
        estimates = {}
        position = self.plant.state.position
        for activity in self.view.activities:
            if activity.destination is None or activity.id in self.finished:
                continue
            if self.leg is not None and self.leg.activity.id == activity.id:
                s, _ = self.leg.project(position)
                remaining = self.leg.total - s
                estimates[activity.id] = (self.time - self.running[activity.id]
                                          + _travel_time(remaining, speed, accel),
                                          f"{activity.text} has {remaining:.1f} m to go")
        # Moves not begun yet: their legs from one destination to the next, in plan order.
        pending = [a for a in sorted(self.view.activities,
                                     key=lambda a: self.view.events[a.start].earliest)
                   if a.destination is not None and a.id not in self.running
                   and a.id not in self.finished]
        here = self.leg.goal if self.leg is not None else position
        for activity in pending:
            goal = self._goal(activity.destination)
            if goal is None:
                continue
            try:
                route = self._route(here, goal)
            except NoRouteError:
                estimates[activity.id] = (math.inf, f"no free path leads to the goal of "
                                                    f"{activity.text}" + self._closed_text())
                here = goal
                continue
            length = float(np.linalg.norm(np.diff(route, axis=0), axis=1).sum())
            estimates[activity.id] = (_travel_time(length, speed, accel),
                                      f"{activity.text} is {length:.1f} m")
            here = goal
        return estimates

    def _check_schedule(self, cause: str, recompute: bool) -> None:
        """After a change in what the moves need, make sure some schedule still holds them, and
        when ``recompute`` (the change lasts: a weaker actuator, a closed door) adopt the
        schedule recomputed from now, so that every window says what is still possible."""
        if self.status is not ExecutionStatus.RUNNING:
            return
        network = self._remaining_network(self._leg_estimates(), cause)
        if network is None:
            return
        cycle = network.negative_cycle()
        if cycle is not None:
            self._fail(self._impossible(cause, cycle))
        elif recompute:
            self._adopt(network, cause)

    def _remaining_network(self, estimates: dict[str, tuple[float, str]],
                           cause: str = "") -> stnlib.STN | None:
        """The plan's STN with the past pinned, the moves' estimates and the clock; None (after
        failing) when some move can no longer reach its goal at all."""
        unreachable = [text for need, text in estimates.values() if not math.isfinite(need)]
        if unreachable:
            self._fail(f"{cause + '; ' if cause else ''}{unreachable[0]}")
            return None
        network = self.view.stn()
        start = self.view.start
        for event, at in self.dispatcher.executed.items():
            if event != start:
                network.add_interval(start, event, at - PIN, at + PIN,
                                     label=f"{self.view.events[event].name} happened at "
                                           f"{at:.2f} s")
        speed = self.top_speed * self.believed_fraction
        for activity in self.view.activities:
            if activity.id in estimates:
                need, how = estimates[activity.id]
                network.add_interval(activity.start, activity.end, need, None,
                                     label=f"{how}: at least {need:.1f} s at {speed:.2f} m/s")
        for event in range(len(self.view.events)):
            if event not in self.dispatcher.executed:
                network.add_interval(start, event, self.time, None,
                                     label=f"it is now {self.time:.1f} s")
        return network

    def _impossible(self, cause: str, cycle: list) -> str:
        """Why no schedule fits: the moves' total need against the time left, then the
        constraints on the cycle that fails (in the order the cycle runs)."""
        estimates = self._leg_estimates()
        driving = sum(need for need, _ in estimates.values())
        left = self.deadline - self.time
        headline = (f"the moves still to make need at least {driving:.1f} s at "
                    f"{self.top_speed * self.believed_fraction:.2f} m/s, and the plan leaves "
                    f"{left:.1f} s until its deadline at {self.deadline:g} s"
                    if math.isfinite(self.deadline) else "no schedule fits")
        reasons = "; ".join(str(label) for label in dict.fromkeys(cycle))
        return f"{cause}: {headline} (the constraints that conflict: {reasons})"

    def _adopt(self, network: stnlib.STN, cause: str) -> None:
        executed = dict(self.dispatcher.executed)
        dispatcher = IncrementalDispatcher(network, self.view.start)
        dispatcher.executed = executed
        self.dispatcher = dispatcher
        self._replan(f"{cause}: the schedule of what is left was recomputed from "
                     f"{self.time:.1f} s", ReplanKind.PLAN)

    # ------------------------------------------------------------ ending

    def _succeed(self) -> None:
        self.status = ExecutionStatus.SUCCEEDED
        self.reason = (f"every event happened inside its window; the mission ended at "
                       f"{self.time:.2f} s")

    def _fail(self, reason: str) -> None:
        """Stop safely: brake to a standstill, then end as failed."""
        self.leg = None
        for _ in range(1000):
            s = self.plant.state
            if float(np.linalg.norm(s.velocity)) <= 1e-6:
                break
            command = self._brake(s.velocity, self.settings.dt)
            state = self.plant.advance(command, self.settings.dt)
            self.time = state.time
            self._record()
        self.status = ExecutionStatus.FAILED
        self.reason = reason

    def _report(self) -> StepReport:
        report = StepReport(self.time, self.plant.state, tuple(self._step_events),
                            tuple(self._step_started), tuple(self._step_finished),
                            tuple(self._step_replans), self.status, self.reason,
                            self._remaining())
        self._step_events, self._step_started = [], []
        self._step_finished, self._step_replans = [], []
        self.history.append(report)
        return report


def initial_values(domain: Domain) -> dict[str, dict[str, Value]]:
    """The objects' attributes before the mission, keyed by accessor (as effects name them)."""
    values: dict[str, dict[str, Value]] = {}
    for name, info in domain.objects.items():
        slots = domain.classes[info.class_name].slots
        values[name] = {(slots[slot].accessor or slot) if slot in slots else slot: value
                        for slot, value in info.values.items()}
    return values


def start_execution(qsp: QSP, model: ExecutiveModel, scene: SceneGraph, domain: Domain, *,
                    seed: int = 0, disturbances: Sequence[Disturbance] = (),
                    settings: Settings = Settings()) -> Executive:
    """An executive ready to run ``qsp`` on ``model`` in ``scene``, from the domain's state.

    Raises
    ------
    engine.simulation.DisturbanceError
        For a ``block`` that names no door of the scene.
    """
    view = plan_view(qsp, model.vehicles[0])
    places = {a.destination: np.array(scene.nodes[a.destination].position[:2])
              for a in view.activities
              if a.destination is not None and a.destination in scene.nodes}
    doors = {f"{d.rooms[0]}/{d.rooms[1]}": door_blocker(scene, *d.rooms)
             for d in disturbances if d.kind is DisturbanceKind.BLOCK}
    standing = {}
    for region in model.interest_regions:
        place = scene.place_of(region.object_id)
        if place is not None:
            standing.setdefault(place, region.polygon)
    return Executive(view, model, places, initial_values(domain), seed=seed,
                     disturbances=disturbances, doors=doors, standing=standing,
                     settings=settings)

"""The executive: run a plan in simulation one event at a time, monitor it, replan, step.

Owns the ``Executive`` (the clock, the dispatch loop over engine.execution.dispatch's
dispatchers, the activities under way, the legs flown, what is done about the monitor's
findings: trajectory and schedule replans; the stepping interface ``step``, ``run``, ``pause``,
``resume``, ``abort``); engine.mission.prepare_execution builds one for a mission. The plan as
read and the dispatchers are engine.execution.dispatch's; what is seen and found wrong
engine.execution.monitoring's (the executive's ``Monitor``); the legs, the reference and the
safe regions engine.execution.tracking's; the tracking QP engine.motion.mpc's; the schedule
check and the planner's replans engine.execution.replanning's; the record
engine.execution.record's; the vehicle, disturbances and objects' state
engine.execution.simulation's. Nothing here prints.

Dispatching semantics (docs/formats.md, "Execution"): the start event happens at time 0. An event
happens at the first instant when it is enabled (every event that must precede it has happened),
the clock is inside its window (propagated from the events that happened), and, when it ends an
activity, the activity is done in the world. The windows are propagated after each event.

Replanning: a vehicle off its path by more than the tolerance, an actuator found weaker or a door
found closed on the way replans the trajectory (engine.motion.trajectory's region-graph planner,
from the vehicle's position and velocity through every move still to make); then the schedule is
checked against the legs' durations. When it no longer holds, or the change lasts (a weaker
actuator, a closed door), or a window can no longer be met, the activity planner plans what is
left from now (``what: plan``); when it finds no plan the execution fails with its explanation.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon

from grammar import ast

from engine.execution.dispatch import (EPSILON, FastDispatcher, IncrementalDispatcher,
                                       PlanActivity, PlanView, plan_view)
from engine.planning.domain import Domain
from engine.grounding.model import ExecutiveModel
from engine.execution.monitoring import ClosedDoor, Concern, Monitor
from engine.motion.mpc import Tracker
from engine.planning.qsp import QSP
from engine.planning.kinds import PlanStatus
from engine.execution.record import (DispatchedEvent, Execution, Replan, ReplanKind, StepReport,
                                     TargetMargin)
from engine.execution.kinds import ExecutionStatus
from engine.execution.replanning import (MoveEstimate, RemainingStep, impossible,
                                         remaining_network, reschedule, travel_time)
from engine.execution.simulation import (Disturbance, DisturbanceKind, SimulatedVehicle, VehicleState,
                               WorldState)
from engine.execution.tracking import (Leg, MoveTarget, RegionMap, brake_point, braked, cut_legs,
                                       replan_legs, scaled)
from engine.motion.trajectory import Trajectory
from engine.planning.values import Value

__all__ = ["Settings", "Executive", "signed_margin"]


@dataclass(frozen=True)
class Settings:
    """The executive's tuning: control step (s), MPC horizon (steps), how far off the path
    (m) triggers a replan, how close (m) to its goal and slow (m/s) counts as arrived (a move
    to a target's standing area arrives inside the area, however far from the goal), the
    stiffness (1/s^2) and damping (1/s) that hold the vehicle on its spot while it works at a
    target, how far (m) the
    vehicle sees a closed door, the margin (m) beyond its radius it keeps from a closed door,
    the size of a push (m), how far (s) the reference may run ahead of the vehicle, every how
    many control steps the tracking QP is solved, and when (s) to give up waiting for events."""

    dt: float = 0.1
    horizon: int = 15
    tolerance: float = 0.5
    arrival: float = 0.2
    settled_speed: float = 0.15
    hold_stiffness: float = 25.0
    hold_damping: float = 10.0
    sensing: float = 3.0
    margin: float = 0.05
    push: float = 1.0
    lead: float = 0.5
    solve_every: int = 2
    max_time: float | None = None


@dataclass(slots=True)
class _HeldPlan:
    """The tracker's plan between solves: the leg it was solved on, when (``due``) and where
    (``expected``) it puts the vehicle next, the accelerations still to apply and the position
    after each."""

    leg: Leg
    due: float
    expected: np.ndarray
    commands: list[np.ndarray]
    positions: list[np.ndarray]


@dataclass(frozen=True, slots=True)
class _Station:
    """Where the vehicle stands after a move into a target's standing area: the leg's goal it
    holds, the area and the target's name."""

    goal: np.ndarray
    area: Polygon
    target: str


@dataclass(slots=True)
class _AtTarget:
    """An activity under way at a target: the station, when it began, the least margin so far."""

    activity: PlanActivity
    station: _Station
    began: float
    margin: float


def signed_margin(area: Polygon, position: np.ndarray) -> float:
    """The distance (m) from ``position`` to the edge of ``area``: positive inside, negative
    outside."""
    point = shapely.Point(float(position[0]), float(position[1]))
    depth = float(area.boundary.distance(point))
    return depth if area.covers(point) else -depth


@dataclass(frozen=True, slots=True)
class _CarriedLeg:
    """The leg of the move under way when a schedule replan came: the new plan's move to the
    same ``destination`` takes it over, its clock as it was (``began``)."""

    destination: int
    leg: Leg
    began: float


class Executive:
    """Runs one plan in simulation, one event at a time.

    Parameters
    ----------
    view
        The plan (``plan_view``).
    model
        The executive's model: vehicles, obstacles, safe regions and their graph, start, bounds.
    places
        The position (x, y) of each place a move may drive to.
    initial_state
        The RMPL objects' attributes before the mission (object -> accessor -> value).
    seed
        Seeds every random draw (contingent durations, noise): the same seed, the same run.
    disturbances
        What goes wrong (engine.execution.simulation.Disturbance).
    doors
        The polygon of each closed door, by its ``block:A/B`` text.
    standing
        Where the vehicle should stand when a move ends at a place: the interest region of the
        target at that place (a move to a place without one ends near the place itself).
    trajectory
        The planned trajectory of the tour (engine.motion.trajectory), one leg per move in plan order;
        without it the legs are planned when the first move begins.
    programs, domain
        The prior RMPL domain and the mission's domain, for schedule replans by the planner;
        without them the schedule of what is left is recomputed over the plan's own STN.
    settings
        The executive's tuning.
    """

    def __init__(self, view: PlanView, model: ExecutiveModel, places: Mapping[int, np.ndarray],
                 initial_state: Mapping[str, Mapping[str, Value]], *, seed: int = 0,
                 disturbances: Sequence[Disturbance] = (), doors: Mapping[str, Polygon] = {},
                 standing: Mapping[int, Polygon] = {}, trajectory: Trajectory | None = None,
                 programs: Sequence[ast.Program] = (), domain: Domain | None = None,
                 settings: Settings = Settings()) -> None:
        self.view, self.model, self.settings = view, model, settings
        self.places = {k: np.asarray(v, dtype=float) for k, v in places.items()}
        self.standing = dict(standing)
        self.target_names = {place: next((r.name for r in model.interest_regions
                                          if r.polygon is area or r.polygon.equals(area)),
                                         f"the target at place {place}")
                             for place, area in self.standing.items()}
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
        self.regions = RegionMap(model.safe_regions, model.region_graph,
                                 vehicle.radius + settings.margin)
        space = model.configuration_spaces.get(vehicle.name)
        self.free = space.free if space is not None else None
        self.monitor = Monitor(settings.tolerance, settings.sensing, self.top_speed,
                               self.top_accel, doors)
        self.tracker = self._new_tracker()
        self.pushes_left = sum(d.kind is DisturbanceKind.PUSH for d in self.disturbances)
        self.programs, self.domain = tuple(programs), domain
        self.world = WorldState(initial_state)
        # The vehicle's location's value when the move under way began: a schedule replan plans
        # that move again from there.
        self.location = vehicle.location
        self.move_origin: Value | None = None
        self.plan_index = 0
        self.rescheduled: list[QSP] = []
        self._adopt_view(view)
        self.leg: Leg | None = None            # the motion of the move under way
        self.leg_move: PlanActivity | None = None
        self.leg_began = 0.0                   # when the leg's clock read 0
        self._carried: _CarriedLeg | None = None
        self.legs: list[Leg] = list(cut_legs(trajectory)) if trajectory is not None else []
        self.planned: list[np.ndarray] = ([trajectory.positions.copy()]
                                          if trajectory is not None else [])
        # When an activity other than a move that was under way is done, by (program, args):
        # the new plan of a schedule replan takes it over.
        self._carried_done: dict[tuple, float] = {}
        self._held: _HeldPlan | None = None
        self.station: _Station | None = None   # the spot held between moves, at a target
        # The activities under way at a target, by (program, args): a schedule replan's plan
        # takes them over.
        self.at_target: dict[tuple, _AtTarget] = {}
        self.margins: list[TargetMargin] = []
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

    def _adopt_view(self, view: PlanView) -> None:
        """Make ``view`` the plan in force: its dispatcher, its activities' events."""
        self.view = view
        network = view.dispatchable
        # Fast dispatching needs each rigid component led by its earliest member; a network
        # led otherwise (or none, past the planner's size limit) is dispatched over the STN.
        if network is not None and not (np.asarray(network.offset) < 0).any():
            self.dispatcher = FastDispatcher(network, len(view.events))
        else:
            self.dispatcher = IncrementalDispatcher(view.stn(), view.start)
        self.starts = {a.start: a for a in view.activities}
        self.ends = {a.end: a for a in view.activities}
        self.running: dict[str, float] = {}    # activity id -> when it started
        self.done_at: dict[str, float] = {}    # non-move activity id -> when it is done
        self.finished: set[str] = set()
        self.pending_rigid: dict[int, float] = {}

    def _new_tracker(self) -> Tracker:
        bounds = self.monitor.believed_fraction
        return Tracker(self.vehicle.velocity_bounds * bounds, self.vehicle.accel_bounds * bounds,
                       self.settings.dt, self.settings.horizon,
                       rows=2 * (self.regions.max_rows + 2) if self.regions.regions else 1)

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
                         tuple(self._regions), tuple(self.planned), tuple(self.history),
                         tuple(self.rescheduled), tuple(self.margins))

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

    def replan(self, reason: str = "asked for by the operator", *,
               schedule: bool = False) -> StepReport:
        """Replan now: a new trajectory for the leg under way from the vehicle's state, and the
        schedule checked against the legs (replanned by the planner when it no longer holds);
        with ``schedule``, the planner plans what is left whatever the check says."""
        if self.status is ExecutionStatus.RUNNING:
            if self.leg is not None:
                self._replan_trajectory(reason)
            if schedule:
                self._reschedule(reason)
            elif self.leg is None:
                self._check_schedule(reason)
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
        record = DispatchedEvent(info.id, info.name, float(time), label, self.plan_index)
        self.events.append(record)
        self._step_events.append(record)
        if finished is not None:
            self._finish(finished)
        if started is not None:
            self._start(started)

    def _start(self, activity: PlanActivity) -> None:
        self.running[activity.id] = self.time
        self._step_started.append(activity.text)
        carried = self._carried
        continuing = carried is not None and carried.destination == activity.destination
        if activity.destination is not None and self.location is not None and not continuing:
            self.move_origin = self.world.get(self.location.obj, self.location.accessor)
        for effect in activity.effects:
            self.world.apply(effect, ast.When.AT_START)
        if activity.destination is not None:
            self.station = None
            self._begin_leg(activity)
            return
        key = (activity.activity, activity.args)
        if key in self.at_target:
            # Under way when a schedule replan came: the new plan's activity takes it over.
            self.at_target[key].activity = activity
        elif self.station is not None:
            margin = signed_margin(self.station.area, self.plant.state.position)
            self.at_target[key] = _AtTarget(activity, self.station, self.time, margin)
        if (activity.activity, activity.args) in self._carried_done:
            self.done_at[activity.id] = self._carried_done.pop((activity.activity, activity.args))
        else:
            self.done_at[activity.id] = self.time + self._duration(activity)

    def _duration(self, activity: PlanActivity) -> float:
        """How long an activity other than a move lasts. A contingent one's duration is the
        world's: drawn from the seed, uniformly inside its bounds. A controllable one's is the
        executive's to choose, as a dispatcher does: the earliest end its window allows."""
        if activity.contingent:
            high = activity.ub if math.isfinite(activity.ub) else activity.lb + 1.0
            return float(self.rng.uniform(activity.lb, high))
        earliest, _ = self.dispatcher.window(activity.end)
        return max(activity.lb, earliest - self.time)

    def _finish(self, activity: PlanActivity) -> None:
        began = self.running.pop(activity.id, self.time)
        self.finished.add(activity.id)
        self._step_finished.append(activity.text)
        for effect in activity.effects:
            self.world.apply(effect, ast.When.AT_END)
        watch = self.at_target.pop((activity.activity, activity.args), None)
        if watch is not None:
            self.margins.append(TargetMargin(activity.text, self.plan_index, watch.station.target,
                                             watch.began, self.time, watch.margin))
        if self.leg_move is not None and self.leg_move.id == activity.id:
            area = self.standing.get(activity.destination)
            if area is not None and not area.is_empty:
                self.station = _Station(self.leg.goal.copy(), area,
                                        self.target_names[activity.destination])
                self.margins.append(TargetMargin(
                    activity.text, self.plan_index, self.station.target,
                    began, self.time,
                    signed_margin(area, self.plant.state.position)))
            self.leg, self.leg_move = None, None

    def _activity_done(self, activity: PlanActivity) -> bool:
        if activity.id not in self.running:
            return False
        if activity.destination is not None:
            if self.leg_move is None or self.leg_move.id != activity.id:
                return False
            s = self.plant.state
            if float(np.linalg.norm(s.velocity)) > self.settings.settled_speed:
                return False
            if float(np.linalg.norm(s.position - self.leg.goal)) > self.settings.arrival:
                return False
            # At a target, near the leg's end is not enough: the activity that follows is done
            # from there, so the vehicle must be inside the target's standing area.
            area = self.standing.get(activity.destination)
            return area is None or area.is_empty or signed_margin(area, s.position) >= 0.0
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
        """A window that has closed on an event still to happen: the planner plans again."""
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
                self._reschedule(what)
                return

    # ------------------------------------------------------------ moving

    def _pending_moves(self) -> list[PlanActivity]:
        """The moves not begun yet, in plan order."""
        events = self.view.events
        return sorted((a for a in self.view.activities if a.destination is not None
                       and a.id not in self.running and a.id not in self.finished),
                      key=lambda a: (events[a.start].earliest, events[a.end].earliest))

    def _target(self, activity: PlanActivity) -> MoveTarget:
        """Where a move ends: the largest piece of its place's interest region, else a small
        square on the place."""
        region = self.standing.get(activity.destination)
        if region is not None and not region.is_empty:
            pieces = list(getattr(region, "geoms", [region]))
            return MoveTarget(activity.text, max(pieces, key=lambda p: p.area))
        x, y = self.places.get(activity.destination, self.plant.state.position)
        return MoveTarget(activity.text, shapely.box(x - 0.15, y - 0.15, x + 0.15, y + 0.15))

    def _begin_leg(self, activity: PlanActivity) -> None:
        if activity.destination not in self.places and activity.destination not in self.standing:
            self._fail(f"{activity.text}: the scene graph has no place {activity.destination}")
            return
        if self._carried is not None and self._carried.destination == activity.destination:
            self.leg, self.leg_began = self._carried.leg, self._carried.began
            self._carried = None
            self.leg_move = activity
            return
        self._carried = None
        here = self.plant.state.position
        if self.legs:
            gap = float(np.linalg.norm(self.legs[0].start - here))
            if gap <= self.settings.tolerance:
                self.leg, self.leg_move, self.leg_began = self.legs.pop(0), activity, self.time
                return
            self.leg_move = activity
            self._replan_trajectory(f"{activity.text} begins {gap:.2f} m from where its planned "
                                    f"leg does")
            return
        self.leg_move = activity
        self._replan_trajectory(None)

    def _reference(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Where to be at the next N control steps (positions, velocities), and the half-planes
        each predicted position must keep to: the leg at its own timing, held back to at most
        ``lead`` seconds ahead of where the vehicle is along it."""
        leg, s = self.leg, self.plant.state
        along, _ = leg.progress(s.position)
        clock = self.time - self.leg_began
        if clock > along + self.settings.lead and along < leg.duration:
            self.leg_began = self.time - (along + self.settings.lead)
            clock = along + self.settings.lead
        n, dt = self.settings.horizon, self.settings.dt
        positions, velocities, owners = leg.at(clock + dt * np.arange(0, n + 1))
        owners = owners.copy()
        holding = self.regions.holding(s.position)
        if holding and int(owners[0]) not in holding:
            sequence = leg.sequence()
            on_leg = [r for r in holding if r in sequence]
            owners[0] = on_leg[0] if on_leg else holding[0]
        normals, offsets = self.regions.rows(owners, self.tracker.rows)
        return positions[1:], velocities[1:], normals, offsets

    def _control_step(self, until: float) -> None:
        dt = min(self.settings.dt, until - self.time)
        s = self.plant.state
        command = np.zeros(2)
        if self.leg is not None:
            command = self._track(s, dt)
        elif self.station is not None:
            command = self._hold(s)
        elif float(np.linalg.norm(s.velocity)) > 1e-9:
            command = self._brake(s.velocity, dt)
        before = s.velocity
        state = self._advance(command, dt)
        self.monitor.observe_actuator(command, (state.velocity - before) / dt if dt > 0
                                      else command, state.velocity)

    def _track(self, s: VehicleState, dt: float) -> np.ndarray:
        """The tracker's command. The QP is solved every ``solve_every`` control steps; in
        between, its plan's next acceleration is applied while the vehicle is where the plan
        put it (within 2 cm), on the same leg, at a full control step."""
        held = self._held
        if held is not None and held.leg is self.leg and dt == self.settings.dt and \
                abs(held.due - self.time) < EPSILON and \
                float(np.linalg.norm(held.expected - s.position)) <= 0.02 and held.commands:
            held.due, held.expected = self.time + dt, held.positions.pop(0)
            return held.commands.pop(0)
        reference, velocity, normals, offsets = self._reference()
        solved = self.tracker.solve(s.position, s.velocity, reference, velocity, normals,
                                    offsets)
        if solved is None:
            self._held = None
            return self._brake(s.velocity, dt)
        every = self.settings.solve_every
        predicted = list(self.tracker.predicted()[1:every + 1])
        self._held = _HeldPlan(self.leg, self.time + dt, predicted.pop(0),
                               list(self.tracker.planned()[1:every]), predicted)
        return solved

    def _brake(self, velocity: np.ndarray, dt: float) -> np.ndarray:
        return np.clip(-velocity / max(dt, 1e-9), -self.top_accel, self.top_accel)

    def _hold(self, s: VehicleState) -> np.ndarray:
        """Keep to the station's spot while working there (a spring and a damper): noise or a
        slow stop would otherwise carry the vehicle out of the standing area."""
        accel = self.top_accel * self.monitor.believed_fraction
        command = (self.settings.hold_stiffness * (self.station.goal - s.position)
                   - self.settings.hold_damping * s.velocity)
        return np.clip(command, -accel, accel)

    def _advance(self, command: np.ndarray, dt: float) -> VehicleState:
        """Apply ``command`` for ``dt`` seconds and record the new state. The acceleration
        delivered goes on the row the step starts from (it is held from that row's time to the
        next, as in trajectory.csv)."""
        state = self.plant.advance(command, dt)
        self.time = state.time
        self._samples[-1] = (*self._samples[-1][:5], *state.acceleration)
        self._record()
        return state

    def _record(self) -> None:
        """A row for the vehicle's state now; its acceleration is the next step's (0 until
        then)."""
        s = self.plant.state
        self._samples.append((s.time, *s.position, *s.velocity, 0.0, 0.0))
        self._regions.append(self._region_of(s.position))
        for watch in self.at_target.values():
            watch.margin = min(watch.margin, signed_margin(watch.station.area, s.position))

    def _region_of(self, position: np.ndarray) -> str:
        """The safe region the vehicle is in (the leg's own when it is in that one), as
        trajectory.csv names regions; empty when it is in none."""
        holding = self.regions.holding(position)
        if not holding:
            return ""
        if self.leg is not None:
            _, _, owner = self.leg.at(np.array([self.time - self.leg_began]))
            if int(owner[0]) in holding:
                return str(int(owner[0]))
        return str(holding[0])

    # ------------------------------------------------------------ monitoring

    def _monitor(self) -> None:
        """After a control step: the doors in sight, a push, and what the monitor finds."""
        if self.status is not ExecutionStatus.RUNNING:
            return
        door = self.monitor.door_in_sight(self.plant.state.position)
        while door is not None:
            self._close_door(door)
            if self.status is not ExecutionStatus.RUNNING:
                return
            door = self.monitor.door_in_sight(self.plant.state.position)
        self._check_stations()
        if self.leg is None or self.status is not ExecutionStatus.RUNNING:
            return
        self._maybe_push()
        _, latest = self.dispatcher.window(self.leg_move.end)
        finding = self.monitor.check(self.leg, self.leg_move.text, self.plant.state.position,
                                     self.time, latest)
        if finding is None:
            return
        if finding.concern is Concern.OFF_PATH:
            self._replan_trajectory(finding.reason)
        elif finding.concern is Concern.WEAKER_ACTUATOR:
            self.tracker = self._new_tracker()
            self._replan_trajectory(finding.reason, lasting=True)
        else:
            self._reschedule(finding.reason)

    def _check_stations(self) -> None:
        """An activity at a target counts only when the vehicle is inside the target's standing
        area throughout: leaving it fails the execution (what is done outside was not done)."""
        for watch in self.at_target.values():
            position = self.plant.state.position
            margin = signed_margin(watch.station.area, position)
            if margin < 0.0:
                self._fail(f"{watch.activity.text}: the {self.vehicle.name} left the standing "
                           f"area of {watch.station.target} by {-margin:.3f} m at "
                           f"{self.time:.2f} s, during the activity (at "
                           f"({position[0]:.2f}, {position[1]:.2f}))")
                return

    def _close_door(self, door: ClosedDoor) -> None:
        """A door seen closed: the safe regions it cuts, and every leg through them replanned."""
        changed = set(self.regions.close(door.polygon))
        if len(self.regions.regions) and self.regions.max_rows + 2 > self.tracker.rows // 2:
            self.tracker = self._new_tracker()
        legs = ([self.leg] if self.leg is not None else []) + self.legs
        if any(changed & set(leg.sequence()) for leg in legs):
            self._replan_trajectory(f"the door {door.name} is closed", lasting=True)

    def _maybe_push(self) -> None:
        """A ``push`` disturbance: past half of a long enough leg, a shove sideways."""
        leg = self.leg
        if self.pushes_left <= 0 or leg.duration < 3.0 or self.free is None:
            return
        along, _ = leg.progress(self.plant.state.position)
        if along < leg.duration / 2:
            return
        _, velocity, _ = leg.at(np.array([along]))
        heading = velocity[0] / max(float(np.linalg.norm(velocity[0])), 1e-9)
        normal = np.array([-heading[1], heading[0]])
        here = self.plant.state.position
        for size in (self.settings.push, 0.8 * self.settings.push, 0.6 * self.settings.push):
            for side in (1.0, -1.0):
                there = here + side * size * normal
                # A shove the vehicle's body survives, to a spot a safe region holds.
                if self.regions.holding(there) and self.free.covers(LineString([here, there])):
                    self.pushes_left -= 1
                    self.plant.push(there - here)
                    self._record()
                    return

    # ------------------------------------------------------------ trajectory replans

    def _replan_trajectory(self, reason: str | None, lasting: bool = False) -> None:
        """A new trajectory from the vehicle's state; then the schedule checked against it.

        After a passing upset (a push, a drift off the path) only the leg under way is
        replanned, back to the goal it had, so that the rest of the route still begins where
        it ends. After a lasting change (a weaker actuator, a closed door) the move under way
        and every move not begun are. ``reason`` None: the first plan of the legs (no
        trajectory was given), not a replan.
        """
        only_this = not lasting and self.leg is not None
        moves = ([self.leg_move] if self.leg_move is not None else []) + (
            [] if only_this else self._pending_moves())
        targets = [self._target(m) for m in moves]
        if only_this:
            x, y = self.leg.goal
            targets = [MoveTarget(moves[0].text, shapely.box(x - 0.05, y - 0.05, x + 0.05,
                                                             y + 0.05))]
        s = self.plant.state
        # The new route starts at rest where a full brake along the velocity leaves the
        # vehicle, and the leg under way brakes there first: a route that must turn back (from
        # a closed door, a push toward a wall) may have no start at full speed. When no region
        # holds that point, the route starts at rest where the vehicle is (the tracker brakes).
        fraction = self.monitor.believed_fraction
        accel = self.top_accel * fraction
        stop = brake_point(s.position, s.velocity, accel)
        stopping = self.regions.holding(stop) if float(np.linalg.norm(s.velocity)) > 1e-9 else []
        start = stop if stopping else s.position
        result = replan_legs(self.regions, start, np.zeros(2), targets,
                             scaled(self.vehicle, fraction), self.model.bounds)
        if not result.status.solved or result.trajectory is None:
            self._fail(f"{reason + ': ' if reason else ''}no trajectory from "
                       f"({s.position[0]:.2f}, {s.position[1]:.2f}): {result.message}"
                       + self.monitor.closed_text())
            return
        legs = list(cut_legs(result.trajectory))
        if stopping:
            common = [r for r in self.regions.holding(s.position) if r in stopping]
            legs[0] = braked(legs[0], s.position, s.velocity, accel, (common or stopping)[0])
        if self.leg_move is not None:
            self.leg, self.leg_began = legs.pop(0), self.time
        if not only_this:
            self.legs = legs
        self.planned.append(result.trajectory.positions.copy())
        if reason is not None:
            self._replan(f"{reason}: {len(moves)} leg{'s' if len(moves) != 1 else ''} replanned "
                         f"by {result.method.value} from ({s.position[0]:.2f}, "
                         f"{s.position[1]:.2f})", ReplanKind.TRAJECTORY)
            if lasting:
                self._reschedule(reason)
            else:
                self._check_schedule(reason)

    def _replan(self, reason: str, what: ReplanKind) -> None:
        replan = Replan(float(self.time), reason, what)
        self.replans.append(replan)
        self._step_replans.append(replan)

    # ------------------------------------------------------------ schedule replans

    def _leg_estimates(self) -> dict[str, MoveEstimate]:
        """The least time each move still to finish needs (its leg's duration), and how that
        was found."""
        estimates = {}
        speed = self.top_speed * self.monitor.believed_fraction
        accel = self.top_accel * self.monitor.believed_fraction
        if self.leg is not None:
            along, _ = self.leg.progress(self.plant.state.position)
            left = self.leg.duration - along
            estimates[self.leg_move.id] = MoveEstimate(
                self.time - self.running[self.leg_move.id] + left,
                f"{self.leg_move.text} has {left:.1f} s to go")
        position = self.leg.goal if self.leg is not None else self.plant.state.position
        for k, activity in enumerate(self._pending_moves()):
            if k < len(self.legs):
                leg = self.legs[k]
                estimates[activity.id] = MoveEstimate(leg.duration, f"the leg of {activity.text} "
                                                                    f"takes {leg.duration:.1f} s")
                position = leg.goal
            else:
                goal = self._target(activity).target.centroid.coords[0]
                distance = float(np.linalg.norm(np.asarray(goal) - position))
                estimates[activity.id] = MoveEstimate(
                    travel_time(distance, speed, accel),
                    f"{activity.text} is {distance:.1f} m in a straight line")
                position = np.asarray(goal)
        return estimates

    def _check_schedule(self, cause: str) -> None:
        """Whether the schedule still holds what the moves need; when it does not, the planner
        plans what is left."""
        if self.status is not ExecutionStatus.RUNNING:
            return
        network = remaining_network(self.view, self.dispatcher.executed, self._leg_estimates(),
                                    self.time)
        if network.negative_cycle() is not None:
            self._reschedule(cause)

    def _reschedule(self, cause: str) -> None:
        """Plan what is left from now with the activity planner and dispatch the new plan; fail
        with the planner's explanation when there is none. The activities under way come first
        in the new plan, each needing at least the time it has left (the new plan takes them
        over as they are); the finished ones are not planned again."""
        if self.status is not ExecutionStatus.RUNNING:
            return
        estimates = self._leg_estimates()
        if self.domain is None:
            self._recompute_schedule(cause, estimates)
            return
        events = self.view.events
        left = sorted((a for a in self.view.activities if a.id not in self.finished),
                      key=lambda a: (a.id not in self.running, events[a.start].earliest,
                                     events[a.end].earliest))
        steps = [self._step_left(a, estimates) for a in left]
        horizon = self.deadline - self.time
        if horizon < 0:
            self._fail(f"{cause}: the deadline at {self.deadline:g} s has passed")
            return
        outcome = reschedule(self.programs, self.domain, self._planning_world(), steps, horizon,
                             f"replan-{self.plan_index + 1}.rmpl")
        result = outcome.result
        if result.status is not PlanStatus.OK:
            explanation = result.conflict.explanation if result.conflict else result.status.value
            self._fail(f"{cause}: the planner finds no plan for what is left from "
                       f"{self.time:.1f} s: {explanation}")
            return
        self._adopt_replan(result.qsp, left)
        end = self.view.events[self.view.end]
        self._replan(f"{cause}: the planner planned the {len(self.view.activities)} activities "
                     f"left from {self.time:.1f} s (the mission can end from "
                     f"{self.time + end.earliest:.1f} s)", ReplanKind.PLAN)

    def _recompute_schedule(self, cause: str, estimates: dict[str, MoveEstimate]) -> None:
        """No planner to ask: the schedule of what is left recomputed over the plan's own STN,
        with the past pinned and the moves' needs."""
        network = remaining_network(self.view, self.dispatcher.executed, estimates, self.time)
        cycle = network.negative_cycle()
        if cycle is not None:
            self._fail(impossible(cause, cycle))
            return
        executed = dict(self.dispatcher.executed)
        self.dispatcher = IncrementalDispatcher(network, self.view.start)
        self.dispatcher.executed = executed
        self._replan(f"{cause}: the schedule of what is left was recomputed from "
                     f"{self.time:.1f} s", ReplanKind.PLAN)

    def _step_left(self, activity: PlanActivity, estimates: dict[str, MoveEstimate]
                   ) -> RemainingStep:
        """An activity still to do, with the least seconds it needs from now and why (no
        seconds: its own bounds)."""
        step = functools.partial(RemainingStep, activity.activity, activity.args)
        if activity.id in self.running and activity.destination is None:
            left = max(0.0, self.done_at[activity.id] - self.time)
            return step(left, f"{activity.text}, under way, has {left:.2f} s left")
        if self.leg_move is not None and activity.id == self.leg_move.id:
            # The move under way goes on from here: the time its leg has left.
            along, _ = self.leg.progress(self.plant.state.position)
            left = self.leg.duration - along
            return step(left, f"{activity.text}, under way, has {left:.2f} s of its leg left")
        if activity.id in estimates:
            return step(estimates[activity.id].seconds, estimates[activity.id].how)
        return step()

    def _planning_world(self) -> dict[str, dict[str, Value]]:
        """The objects' attributes as the planner is to see them now."""
        world = {name: dict(values) for name, values in self.world.values.items()}
        if self.leg_move is not None and self.location is not None and \
                self.move_origin is not None:
            # The move under way is planned again from where it began: in the plan's terms the
            # vehicle is still there (a move may require that it is not in transit).
            world.setdefault(self.location.obj, {})[self.location.accessor] = self.move_origin
        return world

    def _adopt_replan(self, qsp: QSP, left: list[PlanActivity]) -> None:
        """Make the planner's new plan the one in force, taking over what is under way."""
        if self.leg is not None:
            self._carried = _CarriedLeg(self.leg_move.destination, self.leg, self.leg_began)
        self._carried_done = {(a.activity, a.args): self.done_at[a.id] for a in left
                              if a.id in self.running and a.destination is None}
        self.leg, self.leg_move = None, None
        self.plan_index += 1
        self.rescheduled.append(qsp)
        # The replan's RMPL writes each argument as its value (a place as its id): the
        # activities keep the text the mission's plan gave them.
        texts = {(a.activity, a.args): a.text for a in left}
        view = plan_view(qsp, self.vehicle)
        view = dataclasses.replace(view, activities=tuple(
            dataclasses.replace(a, text=texts.get((a.activity, a.args), a.text))
            for a in view.activities))
        self._adopt_view(view)

    # ------------------------------------------------------------ ending

    def _succeed(self) -> None:
        self.status = ExecutionStatus.SUCCEEDED
        self.reason = (f"every event happened inside its window; the mission ended at "
                       f"{self.time:.2f} s")

    def _fail(self, reason: str) -> None:
        """Stop safely: brake to a standstill, then end as failed."""
        self.leg, self.leg_move = None, None
        for _ in range(1000):
            s = self.plant.state
            if float(np.linalg.norm(s.velocity)) <= 1e-6:
                break
            self._advance(self._brake(s.velocity, self.settings.dt), self.settings.dt)
        # The activities at a target under way did not get done.
        self.margins += [TargetMargin(w.activity.text, self.plan_index, w.station.target,
                                      w.began, None, w.margin) for w in self.at_target.values()]
        self.at_target.clear()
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

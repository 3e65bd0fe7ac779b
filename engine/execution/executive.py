"""The executive: run a plan in simulation one event at a time, monitor it, replan, step.

Owns the ``Executive`` (the clock, the dispatch loop over engine.execution.dispatch's dispatchers, the
activities under way, the monitor and its replans, the stepping interface ``step``, ``run``,
``pause``, ``resume``, ``abort``); engine.mission.prepare_execution builds one for a mission.
The plan as read and the dispatchers are engine.execution.dispatch's; the legs, the reference and the safe
regions engine.execution.tracking's; the tracking QP engine.motion.mpc's; the planner's replans
engine.execution.replanning's; the record engine.execution.record's; the vehicle, disturbances and
objects' state engine.execution.simulation's. Nothing here prints.

Dispatching semantics (docs/formats.md, "Execution"): the start event happens at time 0. An event
happens at the first instant when it is enabled (every event that must precede it has happened),
the clock is inside its window (propagated from the events that happened), and, when it ends an
activity, the activity is done in the world. The windows are propagated after each event.

Replanning: a vehicle off its path by more than the tolerance, an actuator found weaker or a door
found closed on the way replans the trajectory (engine.motion.trajectory's region-graph planner, from
the vehicle's position and velocity through every move still to make); then the schedule is
checked against the legs' durations. When it no longer holds, or the change lasts (a weaker
actuator, a closed door), or a window can no longer be met, the activity planner plans what is
left from now (``what: plan``); when it finds no plan the execution fails with its explanation.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon

from grammar import ast

from engine.execution.dispatch import (EPSILON, FastDispatcher, IncrementalDispatcher,
                                       PlanActivity, PlanView)
from engine.planning.domain import Domain
from engine.grounding.model import ExecutiveModel
from engine.execution.monitoring import Monitoring
from engine.motion.mpc import Tracker
from engine.planning.qsp import QSP
from engine.execution.record import DispatchedEvent, Execution, ExecutionStatus, Replan, StepReport
from engine.execution.simulation import (Disturbance, DisturbanceKind, SimulatedVehicle, VehicleState,
                               WorldState)
from engine.execution.tracking import Leg, MoveTarget, RegionMap, cut_legs
from engine.motion.trajectory import Trajectory
from engine.planning.values import Value

__all__ = ["Settings", "Executive"]


@dataclass(frozen=True)
class Settings:
    """The executive's tuning: control step (s), MPC horizon (steps), how far off the path
    (m) triggers a replan, how close (m) and slow (m/s) counts as arrived, how far (m) the
    vehicle sees a closed door, the margin (m) beyond its radius it keeps from a closed door,
    the size of a push (m), how far (s) the reference may run ahead of the vehicle, every how
    many control steps the tracking QP is solved, and when (s) to give up waiting for events."""

    dt: float = 0.1
    horizon: int = 15
    tolerance: float = 0.5
    arrival: float = 0.2
    settled_speed: float = 0.15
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


class Executive(Monitoring):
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
        Seeds every random draw (activity durations, noise): the same seed, the same run.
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
        self.closed_doors = dict(doors)
        self.sensed: set[str] = set()
        self.believed_fraction = 1.0
        self.tracker = self._new_tracker()
        self._ratios: list[float] = []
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
        self._carried: tuple[int, Leg, float] | None = None   # a leg a new plan takes over
        self.legs: list[Leg] = list(cut_legs(trajectory)) if trajectory is not None else []
        self.planned: list[np.ndarray] = ([trajectory.positions.copy()]
                                          if trajectory is not None else [])
        # When an activity other than a move that was under way is done, by (program, args):
        # the new plan of a schedule replan takes it over.
        self._carried_done: dict[tuple, float] = {}
        self._held: _HeldPlan | None = None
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
        bounds = self.believed_fraction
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
                         tuple(self.rescheduled))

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
        continuing = self._carried is not None and self._carried[0] == activity.destination
        if activity.destination is not None and self.location is not None and not continuing:
            self.move_origin = self.world.get(self.location.obj, self.location.accessor)
        for effect in activity.effects:
            self.world.apply(effect, ast.When.AT_START)
        if activity.destination is not None:
            self._begin_leg(activity)
        elif (activity.activity, activity.args) in self._carried_done:
            self.done_at[activity.id] = self._carried_done.pop((activity.activity, activity.args))
        else:
            high = activity.ub if math.isfinite(activity.ub) else activity.lb + 1.0
            self.done_at[activity.id] = self.time + float(self.rng.uniform(activity.lb, high))

    def _finish(self, activity: PlanActivity) -> None:
        self.running.pop(activity.id, None)
        self.finished.add(activity.id)
        self._step_finished.append(activity.text)
        for effect in activity.effects:
            self.world.apply(effect, ast.When.AT_END)
        if self.leg_move is not None and self.leg_move.id == activity.id:
            self.leg, self.leg_move = None, None

    def _activity_done(self, activity: PlanActivity) -> bool:
        if activity.id not in self.running:
            return False
        if activity.destination is not None:
            if self.leg_move is None or self.leg_move.id != activity.id:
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
        if self._carried is not None and self._carried[0] == activity.destination:
            _, self.leg, self.leg_began = self._carried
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
        elif float(np.linalg.norm(s.velocity)) > 1e-9:
            command = self._brake(s.velocity, dt)
        before = s.velocity
        state = self.plant.advance(command, dt)
        self.time = state.time
        self._observe_actuator(command, (state.velocity - before) / dt if dt > 0 else command,
                               state.velocity)
        self._record()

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

    def _observe_actuator(self, command: np.ndarray, achieved: np.ndarray,
                          velocity: np.ndarray) -> None:
        # Only a step well below the believed speed limit says what the actuator delivers: at
        # the limit, an acceleration asked for is rightly not given.
        asked = float(np.linalg.norm(command))
        if asked < 0.3 * self.top_accel or float(np.abs(velocity).max()) > \
                0.5 * self.top_speed * self.believed_fraction:
            return
        self._ratios.append(min(1.0, float(np.linalg.norm(achieved)) / asked))
        del self._ratios[:-10]

    def _record(self) -> None:
        s = self.plant.state
        self._samples.append((s.time, *s.position, *s.velocity, *s.acceleration))
        self._regions.append(self._region_of(s.position))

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

"""The executive's monitor and its replans: deviation, actuator, doors, windows; the trajectory
replanned through engine.execution.tracking, the schedule checked and replanned through engine.execution.replanning.

Owns ``Monitoring``, the part of engine.execution.executive.Executive that watches the execution after each
control step and decides what to replan: a vehicle more than the tolerance off its path (the leg
under way replanned back to its goal), an actuator found weaker or a door found closed on the way
(every leg still to fly replanned, then the schedule by the planner), a move that can no longer
end inside its window (the schedule by the planner). The schedule is checked against what the
moves still need (an STN of the plan with the past pinned) and replanned by the activity planner
from the current state and time, the finished activities kept; with no plan the execution fails
with the planner's explanation. It dispatches nothing: the Executive (its subclass) owns the
clock, the dispatcher, the vehicle and the record, and provides ``_fail``, ``_pending_moves``,
``_target``, ``_adopt_view`` and ``_new_tracker``.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry import LineString, Point

from engine.planning import stn as stnlib
from engine.execution.dispatch import EPSILON, PIN, IncrementalDispatcher, plan_view
from engine.planning.qsp import PlanStatus
from engine.execution.record import ExecutionStatus, Replan, ReplanKind
from engine.execution.replanning import RemainingStep, reschedule
from engine.execution.tracking import MoveTarget, brake_point, braked, cut_legs, replan_legs, scaled

__all__ = ["Monitoring"]


def _travel_time(distance: float, speed: float, accel: float) -> float:
    """Least time to cover ``distance`` from rest to rest at top ``speed`` and ``accel``."""
    if distance <= 0:
        return 0.0
    if distance >= speed * speed / accel:
        return distance / speed + speed / accel
    return 2.0 * math.sqrt(distance / accel)


class Monitoring:
    """The monitor and the replans of an Executive (see the module's docstring)."""

    # ------------------------------------------------------------ monitoring

    def _monitor(self) -> None:
        if self.status is not ExecutionStatus.RUNNING:
            return
        self._sense_doors()
        if self.status is not ExecutionStatus.RUNNING or self.leg is None:
            return
        self._maybe_push()
        _, off = self.leg.progress(self.plant.state.position)
        if off > self.settings.tolerance:
            self._replan_trajectory(f"{off:.2f} m off the path of {self.leg_move.text} "
                                    f"(tolerance {self.settings.tolerance:g} m)")
            return
        if len(self._ratios) >= 5:
            observed = float(np.median(self._ratios))
            if observed < 0.9 * self.believed_fraction:
                self.believed_fraction = observed
                self.tracker = self._new_tracker()
                self._ratios.clear()
                self._replan_trajectory(f"the actuator delivers {observed:.0%} of the commanded "
                                        f"acceleration", lasting=True)
                return
        self._check_arrival_window()

    def _check_arrival_window(self) -> None:
        """Whether the move under way can still end inside its window."""
        along, _ = self.leg.progress(self.plant.state.position)
        remaining = self.leg.duration - along
        _, latest = self.dispatcher.window(self.leg_move.end)
        if self.time + remaining > latest + EPSILON:
            self._reschedule(f"{self.leg_move.text} needs {remaining:.1f} s more and cannot end "
                             f"by {latest:.2f} s")

    def _sense_doors(self) -> None:
        position = Point(*self.plant.state.position)
        for name, polygon in self.closed_doors.items():
            if name in self.sensed or polygon.distance(position) > self.settings.sensing:
                continue
            self.sensed.add(name)
            changed = set(self.regions.close(polygon))
            if len(self.regions.regions) and self.regions.max_rows + 2 > self.tracker.rows // 2:
                self.tracker = self._new_tracker()
            legs = ([self.leg] if self.leg is not None else []) + self.legs
            if any(changed & set(leg.sequence()) for leg in legs):
                self._replan_trajectory(f"the door {name} is closed", lasting=True)
                if self.status is not ExecutionStatus.RUNNING:
                    return

    def _maybe_push(self) -> None:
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

    def _closed_text(self) -> str:
        if self.sensed:
            return f" (closed: the door {', the door '.join(sorted(self.sensed))})"
        return ""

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
        accel = self.top_accel * self.believed_fraction
        stop = brake_point(s.position, s.velocity, accel)
        stopping = self.regions.holding(stop) if float(np.linalg.norm(s.velocity)) > 1e-9 else []
        braking = bool(stopping)
        if braking:
            common = [r for r in self.regions.holding(s.position) if r in stopping]
            owner = (common or stopping)[0]
        start, start_velocity = (stop if braking else s.position), np.zeros(2)
        result = replan_legs(self.regions, start, start_velocity, targets,
                             scaled(self.vehicle, self.believed_fraction), self.model.bounds)
        if not result.status.solved or result.trajectory is None:
            self._fail(f"{reason + ': ' if reason else ''}no trajectory from "
                       f"({s.position[0]:.2f}, {s.position[1]:.2f}): {result.message}"
                       + self._closed_text())
            return
        legs = list(cut_legs(result.trajectory))
        if braking:
            legs[0] = braked(legs[0], s.position, s.velocity, accel, owner)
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

    # ------------------------------------------------------------ rescheduling

    def _leg_estimates(self) -> dict[str, tuple[float, str]]:
        """The least time each move still to finish needs (its leg's duration), and how that
        was found."""
        estimates = {}
        speed = self.top_speed * self.believed_fraction
        accel = self.top_accel * self.believed_fraction
        if self.leg is not None:
            along, _ = self.leg.progress(self.plant.state.position)
            left = self.leg.duration - along
            estimates[self.leg_move.id] = (self.time - self.running[self.leg_move.id] + left,
                                           f"{self.leg_move.text} has {left:.1f} s to go")
        position = self.leg.goal if self.leg is not None else self.plant.state.position
        for k, activity in enumerate(self._pending_moves()):
            if k < len(self.legs):
                leg = self.legs[k]
                estimates[activity.id] = (leg.duration, f"the leg of {activity.text} takes "
                                                        f"{leg.duration:.1f} s")
                position = leg.goal
            else:
                goal = self._target(activity).target.centroid.coords[0]
                distance = float(np.linalg.norm(np.asarray(goal) - position))
                estimates[activity.id] = (_travel_time(distance, speed, accel),
                                          f"{activity.text} is {distance:.1f} m in a straight line")
                position = np.asarray(goal)
        return estimates

    def _check_schedule(self, cause: str) -> None:
        """Whether the schedule still holds what the moves need; when it does not, the planner
        plans what is left."""
        if self.status is not ExecutionStatus.RUNNING:
            return
        if self._remaining_network(self._leg_estimates()).negative_cycle() is not None:
            self._reschedule(cause)

    def _remaining_network(self, estimates: dict[str, tuple[float, str]]) -> stnlib.STN:
        """The plan's STN with the past pinned, the moves' estimates and the clock."""
        network = self.view.stn()
        start = self.view.start
        for event, at in self.dispatcher.executed.items():
            if event != start:
                network.add_interval(start, event, at - PIN, at + PIN,
                                     label=f"{self.view.events[event].name} happened at "
                                           f"{at:.2f} s")
        for activity in self.view.activities:
            if activity.id in estimates:
                need, how = estimates[activity.id]
                network.add_interval(activity.start, activity.end, need, None,
                                     label=f"{how}: at least {need:.1f} s")
        for event in range(len(self.view.events)):
            if event not in self.dispatcher.executed:
                network.add_interval(start, event, self.time, None,
                                     label=f"it is now {self.time:.1f} s")
        return network

    def _impossible(self, cause: str, cycle: list) -> str:
        """Why no schedule fits, without a planner: the constraints on the cycle that fails."""
        reasons = "; ".join(str(label) for label in dict.fromkeys(cycle))
        return f"{cause}: no schedule fits (the constraints that conflict: {reasons})"

    def _reschedule(self, cause: str) -> None:
        """Plan what is left from now with the activity planner and dispatch the new plan; fail
        with the planner's explanation when there is none. The activities under way come first
        in the new plan, each needing at least the time it has left (the new plan takes them
        over as they are); the finished ones are not planned again."""
        if self.status is not ExecutionStatus.RUNNING:
            return
        estimates = self._leg_estimates()
        if self.domain is None:
            # No planner to ask: the schedule of what is left is recomputed over the plan's own
            # STN, with the past pinned and the moves' needs.
            network = self._remaining_network(estimates)
            cycle = network.negative_cycle()
            if cycle is not None:
                self._fail(self._impossible(cause, cycle))
                return
            executed = dict(self.dispatcher.executed)
            self.dispatcher = IncrementalDispatcher(network, self.view.start)
            self.dispatcher.executed = executed
            self._replan(f"{cause}: the schedule of what is left was recomputed from "
                         f"{self.time:.1f} s", ReplanKind.PLAN)
            return
        events = self.view.events
        left = sorted((a for a in self.view.activities if a.id not in self.finished),
                      key=lambda a: (a.id not in self.running, events[a.start].earliest,
                                     events[a.end].earliest))

        def need(activity) -> float | None:
            if activity.id in self.running and activity.destination is None:
                return max(0.0, self.done_at[activity.id] - self.time)
            if self.leg_move is not None and activity.id == self.leg_move.id:
                # The move under way goes on from here: the time its leg has left.
                along, _ = self.leg.progress(self.plant.state.position)
                return self.leg.duration - along
            return estimates[activity.id][0] if activity.id in estimates else None

        steps = [RemainingStep(a.activity, a.args, need(a)) for a in left]
        horizon = self.deadline - self.time
        if horizon < 0:
            self._fail(f"{cause}: the deadline at {self.deadline:g} s has passed")
            return
        world = {name: dict(values) for name, values in self.world.values.items()}
        if self.leg_move is not None and self.location is not None and \
                self.move_origin is not None:
            # The move under way is planned again from where it began: in the plan's terms the
            # vehicle is still there (a move may require that it is not in transit).
            world.setdefault(self.location.obj, {})[self.location.accessor] = self.move_origin
        outcome = reschedule(self.programs, self.domain, world, steps, horizon,
                             f"replan-{self.plan_index + 1}.rmpl")
        result = outcome.result
        if result.status is not PlanStatus.OK:
            explanation = result.conflict.explanation if result.conflict else result.status.value
            self._fail(f"{cause}: the planner finds no plan for what is left from "
                       f"{self.time:.1f} s: {explanation}")
            return
        if self.leg is not None:
            self._carried = (self.leg_move.destination, self.leg, self.leg_began)
        self._carried_done = {(a.activity, a.args): self.done_at[a.id] for a in left
                              if a.id in self.running and a.destination is None}
        self.leg, self.leg_move = None, None
        self.plan_index += 1
        self.rescheduled.append(result.qsp)
        self._adopt_view(plan_view(result.qsp, self.vehicle))
        end = self.view.events[self.view.end]
        self._replan(f"{cause}: the planner planned the {len(self.view.activities)} activities "
                     f"left from {self.time:.1f} s (the mission can end from "
                     f"{self.time + end.earliest:.1f} s)", ReplanKind.PLAN)

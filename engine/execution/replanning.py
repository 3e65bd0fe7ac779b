"""Schedule replans: whether the schedule still holds, and the activity planner run again from
where an execution stands.

Owns the check (``remaining_network``: the plan's STN with the past pinned, the moves' least
times and the clock) and the remaining problem, written as RMPL (through grammar.emit, so that
a conflict names lines of the text planned): the objects' attributes now as the initial state,
the activities not finished as ``main``'s steps in their planned order, and the time left until the mission's deadline as ``main``'s
upper bound. Each step's least time from now (a move's new leg, what is left of an activity
under way) reaches the planner through the expansion's episode-bounds hook, with its reason, so
that a conflict names the step and why, as a mission's names its legs.
engine.planning.planner plans it as it plans a mission. It decides nothing about
when to replan (engine.execution.executive does) and dispatches nothing.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass

from grammar import ast
from grammar.emit import emit
from grammar.parse import parse

from engine.execution.dispatch import PIN, PlanView
from engine.planning import stn as stnlib
from engine.planning.domain import Domain, build_domain
from engine.planning.planner import plan
from engine.planning.qsp import PlanResult
from engine.planning.tpn import TPN, Episode, EpisodeBounds, expand
from engine.planning.values import Symbol, Value

__all__ = ["MoveEstimate", "travel_time", "remaining_network", "impossible", "RemainingStep",
           "Reschedule", "reschedule"]


@dataclass(frozen=True, slots=True)
class MoveEstimate:
    """The least seconds a move still to finish needs, and how that was found."""

    seconds: float
    how: str


def travel_time(distance: float, speed: float, accel: float) -> float:
    """Least time to cover ``distance`` from rest to rest at top ``speed`` and ``accel``."""
    if distance <= 0:
        return 0.0
    if distance >= speed * speed / accel:
        return distance / speed + speed / accel
    return 2.0 * math.sqrt(distance / accel)


def remaining_network(view: PlanView, executed: Mapping[int, float],
                      estimates: Mapping[str, MoveEstimate], now: float) -> stnlib.STN:
    """The plan's STN with the events that happened pinned to their times, each move held to
    its estimate (by activity id) and every event still to happen held after ``now``."""
    network = view.stn()
    start = view.start
    for event, at in executed.items():
        if event != start:
            network.add_interval(start, event, at - PIN, at + PIN,
                                 label=f"{view.events[event].name} happened at {at:.2f} s")
    for activity in view.activities:
        if activity.id in estimates:
            need = estimates[activity.id]
            network.add_interval(activity.start, activity.end, need.seconds, None,
                                 label=f"{need.how}: at least {need.seconds:.1f} s")
    for event in range(len(view.events)):
        if event not in executed:
            network.add_interval(start, event, now, None, label=f"it is now {now:.1f} s")
    return network


def impossible(cause: str, cycle: Sequence[Hashable]) -> str:
    """Why no schedule fits, without a planner: the constraints on the cycle that fails."""
    reasons = "; ".join(str(label) for label in dict.fromkeys(cycle))
    return f"{cause}: no schedule fits (the constraints that conflict: {reasons})"


@dataclass(frozen=True)
class RemainingStep:
    """One activity still to do: its program, its arguments, and the least seconds it needs
    from now (None: the activity's own bounds) with the reason, such as "the new 12.30 m leg
    from (3.10, 8.00) to plant-2 at 1.00 m/s"."""

    activity: str
    args: tuple[Value, ...]
    lower: float | None = None
    reason: str = ""


class _StepBounds:
    """The expansion's episode-bounds hook: the k-th episode of an activity on its arguments is
    the k-th step that calls it (``main`` takes the steps in order), and gets that step's least
    time, rounded down to the hundredth so that it stays below what can be done. The pairing is
    made once, at the first episode asked about."""

    def __init__(self, steps: Sequence[RemainingStep]) -> None:
        self.steps = tuple(steps)
        self.by_episode: dict[int, RemainingStep] | None = None

    def _pair(self, tpn: TPN) -> dict[int, RemainingStep]:
        waiting: dict[tuple, list[RemainingStep]] = {}
        for step in reversed(self.steps):
            waiting.setdefault((step.activity, step.args), []).append(step)
        paired = {}
        for episode in sorted(tpn.episodes, key=lambda e: e.id):
            same = waiting.get((episode.activity, episode.args))
            if same:
                paired[episode.id] = same.pop()
        return paired

    def __call__(self, tpn: TPN, episode: Episode) -> EpisodeBounds | None:
        if self.by_episode is None:
            self.by_episode = self._pair(tpn)
        step = self.by_episode.get(episode.id)
        if step is None or step.lower is None or step.lower <= 0:
            return None
        return EpisodeBounds(math.floor(step.lower * 100) / 100, None,
                             step.reason or f"what is left of {episode.text}")


@dataclass(frozen=True)
class Reschedule:
    """A schedule replan's outcome: the planner's result and the RMPL it planned."""

    result: PlanResult
    text: str
    file: str


def _literal(value: Value) -> ast.Expression:
    if isinstance(value, bool):
        return ast.Boolean(value)
    if isinstance(value, int):
        return ast.Integer(value)
    if isinstance(value, float):
        return ast.Float(value)
    if isinstance(value, Symbol):
        return ast.Keyword(value.name[1:]) if value.name.startswith(":") else ast.Variable(
            value.name)
    return ast.String(str(value))


def _initial_state(domain: Domain, world: Mapping[str, Mapping[str, Value]]) -> ast.InitialState:
    objects = []
    for name in sorted(world):
        info = domain.objects.get(name)
        if info is None:
            continue
        cls = domain.classes[info.class_name]
        initargs = []
        for accessor, value in sorted(world[name].items()):
            slot = cls.slot_for_accessor(accessor) or cls.slots.get(accessor)
            if slot is not None and slot.initarg is not None:
                initargs.append(ast.InitArg(slot.initarg, _literal(value)))
        objects.append(ast.ObjectDefinition(name, info.class_name, tuple(initargs)))
    return ast.InitialState("now", (), tuple(objects))


def _seconds(value: float) -> int | float:
    """Seconds as RMPL writes them: whole when whole, else to the millisecond."""
    value = round(value, 3)
    return int(value) if float(value).is_integer() else value


def reschedule(programs: Sequence[ast.Program], domain: Domain,
               world: Mapping[str, Mapping[str, Value]], steps: Sequence[RemainingStep],
               horizon: float, file: str) -> Reschedule:
    """Plan what is left: ``steps`` one after another (slack between them) within ``horizon``
    seconds from now, from the objects' attributes ``world``.

    Parameters
    ----------
    programs
        The prior domain (classes and control programs) the mission was planned with.
    domain
        That domain with the mission's initial state (for the objects' classes).
    world
        object -> accessor -> value, now.
    steps
        The activities not finished, in their planned order.
    horizon
        The seconds left until the mission's deadline (infinite: no upper bound).
    file
        The name the planned text goes by in a conflict's explanation.
    """
    names = sorted({a.name for step in steps for a in step.args if isinstance(a, Symbol)
                    and a.name in domain.objects})
    body = [ast.Call(step.activity, tuple(_literal(a) for a in step.args)) for step in steps]
    upper = _seconds(math.floor(horizon * 1000) / 1000) if math.isfinite(horizon) else None
    main = ast.ControlProgram("main", tuple(names), ast.WithTemporalConstraint(
        ast.Sequence(tuple(body), slack=True), lower=0, upper=upper))
    text = emit(ast.Program((_initial_state(domain, world), main)))
    generated = parse(text, file)
    result = plan(expand(build_domain([*programs, generated]),
                         episode_bounds=_StepBounds(steps)))
    return Reschedule(result, text, file)

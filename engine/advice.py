"""Advice for an infeasible mission: the smallest change of its bounds that makes the whole
mission run, through the trajectory and a nominal execution, and the stage that set the figure.

Owns the rounds (ask the planner, try its relaxation on a copy of the mission, raise each
activity's least duration to what the stage that fell short measured, ask again) and the Advice
they end in. It runs no stage and writes nothing: engine.mission hands it the planner and the
trial, and applies what it returns.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from fractions import Fraction

from engine.planning.explain import bound_text
from engine.planning.qsp import Relaxation
from engine.planning.tpn import TPN, Episode, EpisodeBounds
from engine.planning.values import exact_seconds

__all__ = ["Setter", "Floor", "Trial", "Advice", "RaisedBounds", "floor_of", "advise",
           "MAX_ROUNDS"]

MAX_ROUNDS = 6
"""How many relaxations a mission's advice tries; each round strictly raises a least duration."""


class Setter(enum.Enum):
    """The stage whose needs set the figure of a relaxation."""

    PLAN = "the plan"
    TRAJECTORY = "the trajectory"
    EXECUTION = "a nominal execution"


@dataclass(frozen=True, slots=True)
class Floor:
    """An activity's least duration as a later stage measured it (s), and the words that name it
    where a conflict would name the bound's file:line."""

    seconds: Fraction
    reason: str


def floor_of(seconds: float, reason: str) -> Floor:
    """A measured duration rounded up to the millisecond: never below what the stage took, and
    a decimal the planner's timebase holds exactly."""
    return Floor(Fraction(math.ceil(round(seconds * 1000, 6)), 1000), reason)


@dataclass(frozen=True)
class Trial:
    """What a copy of the mission did: whether it ran to a successful execution, else the stage
    that fell short (None: one the bounds cannot help, such as no safe path), why, and the least
    durations that stage measured, by the TPN episode they belong to."""

    succeeded: bool
    stage: Setter | None = None
    message: str = ""
    floors: Mapping[int, Floor] = field(default_factory=dict)

    def raised(self, floors: Mapping[int, Floor]) -> dict[int, Floor]:
        """The measured durations that are longer than ``floors`` already make them."""
        return {episode: floor for episode, floor in self.floors.items()
                if episode not in floors or floor.seconds > floors[episode].seconds}


@dataclass(frozen=True)
class Advice:
    """The relaxations that make the whole mission succeed when applied (``verified``), or the
    last ones tried and why they fall short; ``setter`` is the stage that set their figures,
    ``rounds`` how many relaxations were tried."""

    relaxations: tuple[Relaxation, ...]
    setter: Setter
    rounds: int
    verified: bool
    message: str = ""

    def reason(self, relaxation: Relaxation) -> str:
        """``the trajectory needs 63.25 s``: which stage the new bound is for."""
        if relaxation.new >= relaxation.old:
            return f"{self.setter.value} needs {bound_text(relaxation.new)} s"
        return f"{self.setter.value} needs it at most {bound_text(relaxation.new)} s"

    def worded(self, relaxation: Relaxation) -> Relaxation:
        """``relaxation`` with its text saying what it is for, or why it does not hold."""
        if self.verified:
            return Relaxation(relaxation.source, relaxation.bound, relaxation.old,
                              relaxation.new, f"{relaxation.text}: {self.reason(relaxation)}")
        return Relaxation(relaxation.source, relaxation.bound, relaxation.old, relaxation.new,
                          f"{relaxation.text}, though the mission still fails then: "
                          f"{self.message}")

    def to_json(self) -> dict:
        """The ``advice`` of the ``mission --json`` document (docs/formats.md)."""
        return {"verified": self.verified, "set_by": self.setter.name.lower(),
                "rounds": self.rounds, "message": self.message,
                "relaxations": [{"source": r.source, "bound": r.bound, "old": bound_text(r.old),
                                 "new": bound_text(r.new), "text": self.worded(r).text,
                                 "needs": self.reason(r)} for r in self.relaxations]}


@dataclass(frozen=True)
class RaisedBounds:
    """The TPN expansion's episode-bounds hook ``base`` with each measured floor on top."""

    base: Callable[[TPN, Episode], EpisodeBounds | None]
    floors: Mapping[int, Floor]

    def __call__(self, tpn: TPN, episode: Episode) -> EpisodeBounds | None:
        bounds = self.base(tpn, episode)
        floor = self.floors.get(episode.id)
        if floor is None or floor.seconds <= episode.lb or (
                bounds is not None and exact_seconds(bounds.lower) >= floor.seconds):
            return bounds
        return EpisodeBounds(float(floor.seconds), None if bounds is None else bounds.upper,
                             floor.reason)


def advise(failed: Trial, relax: Callable[[Mapping[int, Floor]], tuple[Relaxation, ...]],
           trial: Callable[[tuple[Relaxation, ...]], Trial]) -> Advice:
    """The rounds: from how the mission itself fell short (``failed``), ask the planner for the
    relaxations with every floor measured so far (``relax``), try them on a copy of the mission
    (``trial``), and raise the floors by what the stage that fell short measured, until a trial
    succeeds, no floor rises, or MAX_ROUNDS relaxations were tried.
    """
    floors: dict[int, Floor] = {}
    setter, outcome, relaxations = Setter.PLAN, failed, ()
    for rounds in range(MAX_ROUNDS + 1):
        raised = outcome.raised(floors)
        # Only the mission itself may fall short at the plan: that is what the planner relaxes.
        if rounds or outcome.stage is not Setter.PLAN:
            if outcome.stage in (None, Setter.PLAN) or not raised:
                return Advice(relaxations, setter, rounds, False, outcome.message)
            floors.update(raised)
            setter = outcome.stage
        if rounds == MAX_ROUNDS:
            break
        relaxations = relax(floors)
        if not relaxations:
            return Advice((), setter, rounds, False, "no relaxation of the plan's bounds makes "
                          "room for what the later stages need")
        outcome = trial(relaxations)
        if outcome.succeeded:
            return Advice(relaxations, setter, rounds + 1, True, "")
    return Advice(relaxations, setter, MAX_ROUNDS, False,
                  f"{outcome.message} (after {MAX_ROUNDS} relaxations tried)")

"""The executive's monitor: what it has seen of the execution and what it finds wrong.

Owns ``Monitor``: the doors seen closed, the actuator's observed strength (the fraction of the
commanded acceleration it delivers, believed once it is seen to be weaker), and the checks run
after each control step: a vehicle more than the tolerance off its leg, an actuator found
weaker, a move that can no longer end inside its window. Each check returns a ``Finding``; the
monitor changes nothing but its own state: engine.execution.executive acts on what it finds.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from shapely.geometry import Point, Polygon

from engine.execution.dispatch import EPSILON
from engine.execution.tracking import Leg

__all__ = ["Concern", "Finding", "ClosedDoor", "Monitor"]


class Concern(enum.Enum):
    """What the monitor found: each asks for its own replan."""

    OFF_PATH = "off-path"
    WEAKER_ACTUATOR = "weaker-actuator"
    LATE = "late"


@dataclass(frozen=True, slots=True)
class Finding:
    """Something wrong with the execution, and the sentence that says what."""

    concern: Concern
    reason: str


@dataclass(frozen=True, slots=True)
class ClosedDoor:
    """A closed door the vehicle has seen: its ``block:A/B`` name and its polygon."""

    name: str
    polygon: Polygon


class Monitor:
    """Watches an execution through the inputs it is handed.

    Parameters
    ----------
    tolerance
        How far (m) off its leg the vehicle may be.
    sensing
        How far (m) the vehicle sees a closed door.
    top_speed, top_accel
        The vehicle's full speed (m/s) and acceleration (m/s^2) on its weakest axis.
    doors
        The polygon of each closed door, by its ``block:A/B`` text.
    """

    def __init__(self, tolerance: float, sensing: float, top_speed: float, top_accel: float,
                 doors: Mapping[str, Polygon]) -> None:
        self.tolerance, self.sensing = float(tolerance), float(sensing)
        self.top_speed, self.top_accel = float(top_speed), float(top_accel)
        self.closed_doors = dict(doors)
        self.sensed: set[str] = set()
        self.believed_fraction = 1.0
        self._ratios: list[float] = []

    def door_in_sight(self, position: np.ndarray) -> ClosedDoor | None:
        """The next closed door seen for the first time from ``position`` (then seen)."""
        here = Point(*position)
        for name, polygon in self.closed_doors.items():
            if name not in self.sensed and polygon.distance(here) <= self.sensing:
                self.sensed.add(name)
                return ClosedDoor(name, polygon)
        return None

    def closed_text(self) -> str:
        """`` (closed: the door A/B, ...)`` for an explanation, or "" when none was seen."""
        if self.sensed:
            return f" (closed: the door {', the door '.join(sorted(self.sensed))})"
        return ""

    def observe_actuator(self, command: np.ndarray, achieved: np.ndarray,
                         velocity: np.ndarray) -> None:
        """One control step's commanded and achieved accelerations, at ``velocity``."""
        # Only a step well below the believed speed limit says what the actuator delivers: at
        # the limit, an acceleration asked for is rightly not given.
        asked = float(np.linalg.norm(command))
        if asked < 0.3 * self.top_accel or float(np.abs(velocity).max()) > \
                0.5 * self.top_speed * self.believed_fraction:
            return
        self._ratios.append(min(1.0, float(np.linalg.norm(achieved)) / asked))
        del self._ratios[:-10]

    def check(self, leg: Leg, move: str, position: np.ndarray, now: float,
              latest: float) -> Finding | None:
        """What is wrong with the move ``move`` flying ``leg``, the vehicle at ``position`` at
        time ``now`` and the move's end due by ``latest``: the first of a drift off the leg, a
        weaker actuator (then believed), a window the leg's remaining time overruns."""
        along, off = leg.progress(position)
        if off > self.tolerance:
            return Finding(Concern.OFF_PATH, f"{off:.2f} m off the path of {move} "
                                             f"(tolerance {self.tolerance:g} m)")
        if len(self._ratios) >= 5:
            observed = float(np.median(self._ratios))
            if observed < 0.9 * self.believed_fraction:
                self.believed_fraction = observed
                self._ratios.clear()
                return Finding(Concern.WEAKER_ACTUATOR, f"the actuator delivers {observed:.0%} "
                                                        f"of the commanded acceleration")
        remaining = leg.duration - along
        if now + remaining > latest + EPSILON:
            return Finding(Concern.LATE, f"{move} needs {remaining:.1f} s more and cannot end "
                                         f"by {latest:.2f} s")
        return None

"""The record of an execution: its status, the events that happened, the replans, each step's
report, and the files and drawing made from it.

Owns the types the Session and the console read (``ExecutionStatus``, ``StepReport``,
``Execution``...), execution.json and executed.csv (docs/formats.md, "Execution") and
``plot_execution``. It runs nothing: engine.execution.executive fills it.
"""

from __future__ import annotations

import enum
import io
import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from engine.files import write_atomic
from engine.planning.qsp import QSP
from engine.execution.simulation import Disturbance, VehicleState
from engine.execution.kinds import ExecutionStatus

__all__ = [
    "ReplanKind",
    "Replan",
    "DispatchedEvent",
    "TargetMargin",
    "StepReport",
    "Execution",
    "plot_execution",
    "write_execution",
]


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
    """An event that happened: its id and name, its time, the activity it starts or ends, and
    the plan it belongs to (0 the mission's, k the k-th schedule replan's)."""

    id: str
    name: str
    time: float
    activity: str | None
    plan: int = 0

    def to_json(self) -> dict:
        return {"id": self.id, "time": round(self.time, 3), "activity": self.activity,
                "plan": self.plan}


@dataclass(frozen=True, slots=True)
class TargetMargin:
    """How far inside its target's standing area (its interest region) the vehicle kept for one
    activity at the target: ``margin`` (m, negative when outside) is the least distance to the
    area's edge over the whole activity, from its ``start`` to its ``end`` (None: the
    execution failed during it); for a move, at its end (where it arrived)."""

    activity: str
    plan: int
    target: str
    start: float
    end: float | None
    margin: float

    def to_json(self) -> dict:
        return {"activity": self.activity, "plan": self.plan, "target": self.target,
                "start": round(self.start, 3),
                "end": round(self.end, 3) if self.end is not None else None,
                "margin": round(self.margin, 4)}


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
    the executed trajectory (``samples``: columns t, x, y, vx, vy, ax, ay; ``regions``), the
    paths planned (the first, then one per trajectory replan), the plans the schedule
    replans adopted (``rescheduled[k - 1]`` is plan k of the events' ``plan``) and the
    margins kept at targets, one per activity at a target, in the order they ended.
    A sample's acceleration is the one held from its time to the next sample's (0 on the
    last), as in trajectory.csv."""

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
    rescheduled: tuple[QSP, ...] = ()
    margins: tuple[TargetMargin, ...] = ()

    @property
    def succeeded(self) -> bool:
        return self.status is ExecutionStatus.SUCCEEDED

    def to_json(self) -> dict:
        """The execution.json document (docs/formats.md, "Execution")."""
        return {"status": self.status.value, "reason": self.reason,
                "events": [e.to_json() for e in self.events],
                "replans": [r.to_json() for r in self.replans],
                "margins": [m.to_json() for m in self.margins],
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


def plot_execution(axes, execution: Execution, *, colour: str = "#6a1b9a",
                   first_plan: bool = True) -> list:
    """Draw an execution on matplotlib ``axes``: the first planned path dark blue (unless
    ``first_plan`` is False because it is drawn already), each path a trajectory replan gave
    orange and wide (under the rest, so that where the vehicle left the plan shows), the
    executed path solid in ``colour``, the vehicle's last position a dot. Each kind is
    labelled once for a legend. Returns the artists added: the planned paths in order, then
    the executed path and the dot."""
    artists = []
    planned = execution.planned if first_plan else execution.planned[1:]
    for k, route in enumerate(planned):
        first = first_plan and k == 0
        label = ("planned path" if first else
                 "replanned path" if k == (1 if first_plan else 0) else None)
        artists += axes.plot(route[:, 0], route[:, 1], color="#1f77b4" if first else "#ff7f0e",
                             linewidth=2.2 if first else 3.6, alpha=0.9 if first else 0.85,
                             zorder=3 if first else 2.5, solid_capstyle="round", label=label)
    if len(execution.samples):
        xy = execution.samples[:, 1:3]
        artists += axes.plot(xy[:, 0], xy[:, 1], linewidth=1.2, color=colour, zorder=3.5,
                             label="executed path")
        artists += axes.plot(xy[-1, 0], xy[-1, 1], marker="o", markersize=5, color=colour,
                             markeredgecolor="white", linestyle="none", zorder=3.5,
                             label=f"where the execution ended ({execution.status.value})")
    return artists


def write_execution(execution: Execution, folder: Path) -> dict[str, Path]:
    """Write execution.json and executed.csv into ``folder`` (atomically)."""
    return {
        "execution.json": write_atomic(folder / "execution.json",
                                       (json.dumps(execution.to_json(), indent=2) + "\n").encode()),
        "executed.csv": write_atomic(folder / "executed.csv", execution.csv().encode()),
    }

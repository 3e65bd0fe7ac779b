"""Executive benchmarks on the built-in office: one control step, the whole mission in
simulation, and one replan.

Targets (issue 12): a control step (safe polygon, tracking QP, vehicle step, monitor) under
20 ms; the office mission in simulation under 5 s once the world and model are cached. None has
a baseline: the targets are absolute.
"""

from __future__ import annotations

import dataclasses
import functools
import tempfile
from pathlib import Path

from bench.harness import Case, register
from engine import worlds
from engine.mission import Stage, prepare_execution
from engine.session import Session

_MISSION = '["robot", "move-and-water", "plant", "hallway", (0,3600)]'


@functools.cache
def _prepared() -> Session:
    """The office mission run to its model once (the world cached on disk after the first)."""
    worlds.load_world("office")
    session = Session()
    session.mission(_MISSION, out=Path(tempfile.mkdtemp(prefix="groundplan-bench-exec-")),
                    until=Stage.MODEL)
    return session


def _executive(seed: int = 0):
    session = _prepared()
    return prepare_execution(dataclasses.replace(session.last_setup, seed=seed),
                             session.last_run)


@register("executive-control-step", repeat=50)
def control_step() -> Case:
    executive = _executive()
    executive.step()          # the start event: the first move begins
    return Case(size="office, first leg, horizon 15", run=executive.tick)


@register("executive-office-mission", repeat=3)
def office_mission() -> Case:
    _prepared()
    return Case(size="6 plants, 24 events (model cached)", run=lambda: _executive().run())


@register("executive-office-mission-pipeline", repeat=3)
def office_pipeline() -> Case:
    _prepared()
    folder = Path(tempfile.mkdtemp(prefix="groundplan-bench-exec-"))
    return Case(size="6 plants, parse to execution.json (world cached)",
                run=lambda: Session().mission(_MISSION, out=folder, until=Stage.EXECUTION))


@register("executive-replan", repeat=20)
def replan() -> Case:
    executive = _executive()
    executive.step()

    def one() -> None:
        executive.tick()      # a new position, so the route is not the one kept
        executive.replan("benchmark")

    return Case(size="office, first leg: route + schedule check, with one control step",
                run=one)

"""Executive benchmarks on the built-in office: one control step, the whole mission in
simulation, the console's step, and each kind of replan.

Targets (issue 12): a control step (reference, tracking QP, vehicle step, monitor) under 20 ms;
the office mission in simulation under 5 s once the world and its safe regions are cached (20 s
cold: ``executive-office-mission-pipeline`` with an empty GROUNDPLAN_CACHE); the console's step
to the next event cheap enough for the screen. None has a baseline: the targets are absolute.
"""

from __future__ import annotations

import dataclasses
import functools
import tempfile
from pathlib import Path

from bench.harness import Case, register
from grammar.command import parse_mission
from grammar.symbols import MISSION_EXAMPLE
from engine.scene import worlds
from engine.mission import prepare_execution
from engine.stage import Stage
from engine.session import Session

_MISSION = parse_mission(MISSION_EXAMPLE)


@functools.cache
def _prepared() -> Session:
    """The office mission run to its trajectory once (the world and the safe regions cached on
    disk after the first)."""
    worlds.load_world("office")
    session = Session()
    session.mission(_MISSION, out=Path(tempfile.mkdtemp(prefix="groundplan-bench-exec-")),
                    until=Stage.TRAJECTORY)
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
    return Case(size="6 plants, 24 events (model, regions, trajectory cached)",
                run=lambda: _executive().run())


@register("executive-office-mission-pipeline", repeat=3)
def office_pipeline() -> Case:
    _prepared()
    folder = Path(tempfile.mkdtemp(prefix="groundplan-bench-exec-"))
    return Case(size="6 plants, parse to execution.json and map.png (world, regions cached)",
                run=lambda: Session().mission(_MISSION, out=folder, until=Stage.EXECUTION))


@register("executive-session-steps", repeat=3)
def session_steps() -> Case:
    session = _prepared()

    def steps() -> None:
        session.execute()
        while session.step().status.value == "running":
            pass

    return Case(size="the console's step to each next event, all 19 of the mission (divide)",
                run=steps)


def _on_the_first_leg():
    executive = _executive()
    executive.step()
    for _ in range(10):
        executive.tick()
    return executive


@register("executive-replan-trajectory", repeat=10)
def replan_trajectory() -> Case:
    executive = _on_the_first_leg()

    def one() -> None:
        executive.tick()      # a new state, so the leg is planned from somewhere new
        executive.replan("benchmark")

    return Case(size="office, first leg: region-graph leg from the state + schedule check",
                run=one)


@register("executive-replan-schedule", repeat=5)
def replan_schedule() -> Case:
    executive = _on_the_first_leg()

    def one() -> None:
        executive.tick()
        executive.replan("benchmark", schedule=True)

    return Case(size="office, first leg: the leg, then the planner on the 12 activities left",
                run=one)

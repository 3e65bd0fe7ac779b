"""The mission pipeline in stages: verify, ground, plan, then the executive's model.

Owns the order of the stages, what each hands the next, the files each writes into the run
folder, and the MissionRun that collects them; later stages (regions, trajectory, execution)
append to ``STAGES``. It keeps no state between missions (that is engine.session) and decides
no folder names (engine.files).
"""

from __future__ import annotations

import dataclasses
import enum
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from grammar import ast
from grammar.command import MissionCommand
from grammar.emit import emit
from grammar.parse import parse_file

from engine.domain import build_domain
from engine.dsg import symbol
from engine.executive import (Execution, ExecutionStatus, Executive, StepReport, start_execution,
                              write_execution)
from engine.executive_model import ExecutiveModel, build_model, write_map, write_model
from engine.files import refuse_inputs, write_atomic
from engine.ground import PlannerProblem, TourOrder, generated_comments, ground_mission
from engine.planner import plan
from engine.qsp import PlanResult, PlanStatus
from engine.query import SceneIndex
from engine.simulation import Disturbance
from engine.tpn import expand
from engine.vehicles import Vehicle
from engine.verify import VerifiedMission, verify

__all__ = ["Stage", "MissionSetup", "MissionRun", "STAGES", "OUTPUT_FILES", "run_mission",
           "prepare_execution"]


class Stage(enum.Enum):
    """How far a mission goes: to the plan, on to the executive's model, or through execution."""

    PLAN = "plan"
    MODEL = "model"
    EXECUTION = "execution"


# Every file a run may write, in the order the stages write them.
OUTPUT_FILES = ("initial-state.rmpl", "main.rmpl", "qsp.json", "executive-model.yaml", "map.png",
                "execution.json", "executed.csv")


@dataclass(frozen=True)
class MissionSetup:
    """What a mission runs on: the command, the domain's programs, the scene, the fleet.

    ``inputs`` are the files the mission read; no output may replace one of them.
    """

    command: MissionCommand
    domain: tuple[ast.Program, ...]
    scene: SceneIndex
    vehicles: tuple[Vehicle, ...]
    out: Path
    inputs: tuple[Path, ...] = ()
    order: TourOrder = TourOrder.SHORTEST
    delta: float = 0.5
    seed: int = 0
    disturbances: tuple[Disturbance, ...] = ()
    on_step: Callable[[StepReport], None] | None = None


@dataclass(frozen=True)
class MissionRun:
    """What one mission produced: each stage's result and the files written (name -> path).

    A stage that did not run leaves its result None.
    """

    command: MissionCommand
    verified: VerifiedMission
    problem: PlannerProblem
    plan: PlanResult | None
    model: ExecutiveModel | None
    vehicles: tuple[Vehicle, ...]
    out: Path
    files: dict[str, Path] = field(default_factory=dict)
    execution: Execution | None = None

    @property
    def feasible(self) -> bool:
        return self.plan is not None and self.plan.status is PlanStatus.OK

    @property
    def least_duration(self) -> float:
        """The least time the calls of ``main`` take one after another (seconds)."""
        return float(sum(self.problem.move_lower_bounds))

    @property
    def beyond_deadline(self) -> bool:
        """Whether the calls alone, at their least, overrun the mission's upper bound."""
        return self.least_duration > self.command.upper

    def to_json(self) -> dict:
        """The ``mission --json`` document (docs/formats.md)."""
        problem, model = self.problem, self.model
        document = {
            "status": "ok" if self.feasible else "infeasible",
            "targets": [{"id": symbol(t.id), "name": t.name, "place": symbol(t.place),
                         "place_id": t.place} for t in problem.targets],
            "files": {name: str(path) for name, path in self.files.items()},
            "tour_length_m": round(problem.tour_length, 3),
            "mesh_faces": model.mesh_faces if model else None,
            "filtered_faces": model.filtered_faces if model else None,
            "obstacles": len(model.obstacles) if model else None,
            "interest_regions": len(model.interest_regions) if model else None,
            "warnings": list(problem.warnings) + (list(model.warnings) if model else []),
        }
        if self.plan is not None and self.plan.conflict is not None:
            document["conflict"] = self.plan.to_json().get("conflict")
        if self.execution is not None:
            document["execution"] = {key: value for key, value in self.execution.to_json().items()
                                     if key in ("status", "reason", "duration")}
        return document


def _begin(setup: MissionSetup) -> MissionRun:
    """Algorithms 1 and 2, and the generated RMPL written to the run folder."""
    prior = build_domain(list(setup.domain))
    verified = verify(setup.command, prior)
    problem = ground_mission(verified, setup.scene, prior, setup.vehicles[0], order=setup.order)
    refuse_inputs([setup.out / name for name in OUTPUT_FILES], setup.inputs)
    files: dict[str, Path] = {}
    state_comment, main_comment = generated_comments(problem, setup.vehicles[0])
    for name, comment, form in (("initial-state.rmpl", state_comment, problem.initial_state),
                                ("main.rmpl", main_comment, problem.main)):
        text = comment + "\n" + emit(ast.Program((form,)))
        files[name] = write_atomic(setup.out / name, text.encode())
    return MissionRun(setup.command, verified, problem, None, None, setup.vehicles, setup.out,
                      files)


def _plan(setup: MissionSetup, run: MissionRun) -> MissionRun:
    # The planner reads the files as written, so that a conflict names lines of main.rmpl.
    generated = [parse_file(run.files[name]) for name in ("initial-state.rmpl", "main.rmpl")]
    result = plan(expand(build_domain([*setup.domain, *generated])))
    files = dict(run.files)
    files["qsp.json"] = write_atomic(setup.out / "qsp.json",
                                     (json.dumps(result.to_json(), indent=2) + "\n").encode())
    return dataclasses.replace(run, plan=result, files=files)


def _model(setup: MissionSetup, run: MissionRun) -> MissionRun:
    model = build_model(run.verified, setup.scene, setup.vehicles, run.problem, delta=setup.delta)
    files = dict(run.files)
    files["executive-model.yaml"] = write_model(model, setup.out / "executive-model.yaml")
    files["map.png"] = write_map(model, setup.out / "map.png", setup.command.source)
    return dataclasses.replace(run, model=model, files=files)


# ------------------------------------------------------------ execution (engine.executive)


def prepare_execution(setup: MissionSetup, run: MissionRun) -> Executive:
    """An executive for a run's plan and model, from the initial state its files hold.

    Raises
    ------
    engine.simulation.DisturbanceError
        For a ``block`` that names no door of the scene.
    """
    generated = [parse_file(run.files[name]) for name in ("initial-state.rmpl", "main.rmpl")]
    domain = build_domain([*setup.domain, *generated])
    return start_execution(run.plan.qsp, run.model, setup.scene.scene, domain, seed=setup.seed,
                           disturbances=setup.disturbances)


def _execute(setup: MissionSetup, run: MissionRun) -> MissionRun:
    executive = prepare_execution(setup, run)
    while executive.status is ExecutionStatus.RUNNING:
        report = executive.step()
        if setup.on_step is not None:
            setup.on_step(report)
    execution = executive.execution()
    files = dict(run.files)
    files.update(write_execution(execution, setup.out))
    return dataclasses.replace(run, execution=execution, files=files)


# The stages after grounding, in order; a stage runs only when the one before succeeded.
STAGES: tuple[tuple[Stage, Callable[[MissionSetup, MissionRun], MissionRun]], ...] = (
    (Stage.PLAN, _plan),
    (Stage.MODEL, _model),
    (Stage.EXECUTION, _execute),
)


def run_mission(setup: MissionSetup, until: Stage = Stage.MODEL) -> MissionRun:
    """Run a mission's stages in order, up to and including ``until``.

    Writes ``initial-state.rmpl`` and ``main.rmpl``, then each stage's files, into
    ``setup.out``. An infeasible plan is a result (the later stages do not run), not an
    exception.

    Raises
    ------
    engine.verify.MissionError
        A command the domain or the scene cannot carry out (algorithm 1's typed errors).
    engine.ground.GroundingError
        A scene or fleet that cannot ground the mission (no start, no places, no path).
    engine.files.OverwriteError
        An output that would replace one of ``setup.inputs``.
    """
    run = _begin(setup)
    for stage, step in STAGES:
        run = step(setup, run)
        if stage is until or not run.feasible:
            break
    return run

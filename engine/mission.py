"""The mission pipeline in stages: verify, ground, plan, the executive's model, its safe
regions, the trajectory through them, execution; and, for a mission that falls short, the trials
of engine.advice's rounds (copies of the mission in a scratch folder).

Owns the order of the stages, what each hands the next, the files each writes into the run
folder, and the MissionRun that collects them; the stages after the model import their numerical
stacks (scipy's optimisers, cvxpy) when they run, so that a mission stopping earlier never loads
them. It keeps no state between missions (that is engine.session) and decides no folder names
(engine.files).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import logging
import math
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import shapely
from grammar import ast
from grammar.command import MissionCommand
from grammar.emit import emit
from grammar.parse import parse_file

from engine.advice import Advice, Floor, RaisedBounds, Setter, Trial, advise, floor_of
from engine.scene import worlds
from engine.planning.domain import build_domain
from engine.scene.dsg import Layer, SceneGraph
from engine.scene.ids import symbol
from engine.grounding.model import ExecutiveModel, build_model, write_model
from engine.grounding.space import ConfigurationSpace, configuration_space
from engine.files import (FolderKind, check_run_folder, open_folder, record_folder,
                          refuse_inputs, write_atomic)
from engine.grounding.ground import PlannerProblem, generated_comments, ground_mission, move_bounds
from engine.grounding.kinds import TourOrder
from engine.mapfigure import write_map
from engine.planning.planner import plan
from engine.planning.qsp import PlanResult, Relaxation
from engine.planning.kinds import PlanStatus
from engine.planning.values import exact_seconds
from engine.scene.query import SceneIndex
from engine.planning.tpn import TPN, ConstraintKind, Episode, expand
from engine.motion.vehicles import Vehicle
from engine.grounding.verify import VerifiedMission, verify
from engine.stage import Stage

if TYPE_CHECKING:
    from engine.execution.executive import Executive
    from engine.execution.record import Execution, StepReport
    import networkx as nx

    from engine.motion.iris import RegionCover
    from engine.motion.trajectory import TrajectoryResult, Waypoint
    from engine.execution.simulation import Disturbance
    from shapely.geometry import Polygon

# What a long mission is doing, for a face's progress line: one INFO record as each stage
# starts, its message what the operator reads (a stage's own module may add its counts, as the
# cover does). Nothing is printed unless a face listens (console/progress.py).
_PROGRESS = logging.getLogger("groundplan.progress")
_DOING = {Stage.PLAN: "planning", Stage.MODEL: "the executive model",
          Stage.REGIONS: "safe regions", Stage.TRAJECTORY: "trajectory",
          Stage.EXECUTION: "execution"}

__all__ = ["MissionSetup", "UnsafeTarget", "MissionRun", "SafeRegions", "safe_regions",
           "tour_waypoints", "STAGES", "OUTPUT_FILES", "run_mission",
           "ready_for_execution", "prepare_execution", "write_execution_files"]


# Every file a run may write, in the order the stages write them.
OUTPUT_FILES = ("initial-state.rmpl", "main.rmpl", "qsp.json", "executive-model.yaml", "map.png",
                "trajectory.csv", "execution.json", "executed.csv")


@dataclass(frozen=True)
class MissionSetup:
    """What a mission runs on: the command, the domain's programs, the scene, the fleet.

    ``inputs`` are the files the mission read; no output may replace one of them. ``force``
    writes into a folder that groundplan did not write (``engine.files.open_folder``).
    """

    command: MissionCommand
    domain: tuple[ast.Program, ...]
    scene: SceneIndex
    vehicles: tuple[Vehicle, ...]
    out: Path
    inputs: tuple[Path, ...] = ()
    order: TourOrder = TourOrder.SHORTEST
    delta: float = 1.0
    seed: int = 0
    disturbances: tuple[Disturbance, ...] = ()
    on_step: Callable[[StepReport], None] | None = None
    force: bool = False
    advise: bool = True
    """Whether a mission that falls short is given engine.advice's relaxations, tried through
    the trajectory and a nominal execution (its trials run without)."""


@dataclass(frozen=True)
class UnsafeTarget:
    """A target whose interest region meets no safe region: nowhere to stand in it that the
    trajectory optimiser could reach through convex obstacle-free regions."""

    name: str
    object_id: int


@dataclass(frozen=True)
class MissionRun:
    """What one mission produced: each stage's result and the files written (name -> path).

    A stage that did not run leaves its result None (``cover`` is the regions stage's; its
    regions are also on ``model``; ``tpn`` is the network the plan stage planned).
    ``unsafe_targets`` are the targets the regions stage found no safe region in: the mission is
    then infeasible, as it is when ``trajectory`` (the trajectory stage's result) found no
    trajectory in the plan's windows. ``advice`` is what would make a mission that fell short
    run (engine.advice); an infeasible plan's conflict then carries its relaxations.
    """

    command: MissionCommand
    verified: VerifiedMission
    problem: PlannerProblem
    plan: PlanResult | None
    model: ExecutiveModel | None
    vehicles: tuple[Vehicle, ...]
    out: Path
    files: dict[str, Path] = field(default_factory=dict)
    leg_sources: tuple[str, ...] = ()
    execution: Execution | None = None
    cover: RegionCover | None = None
    unsafe_targets: tuple[UnsafeTarget, ...] = ()
    trajectory: TrajectoryResult | None = None
    tpn: TPN | None = None
    advice: Advice | None = None

    @property
    def legs(self) -> tuple[dict, ...]:
        """Each move of the tour: from, to, free-path metres, least seconds, and the name a
        conflict gives its bound (the leg's reason, once the plan stage has run)."""
        problem = self.problem
        stops = ["start", *(t.name for t in problem.targets)]
        sources = self.leg_sources or (None,) * len(problem.legs)
        return tuple({"from": here, "to": there, "free_path_m": round(leg, 3),
                      "at_least_s": move, "source": source}
                     for here, there, leg, move, source in zip(stops, stops[1:], problem.legs,
                                                               problem.move_seconds, sources))

    @property
    def planned(self) -> bool:
        """Whether every target was reached and the plan found (whatever the later stages say)."""
        return (not self.problem.unreachable and self.plan is not None
                and self.plan.status is PlanStatus.OK)

    @property
    def feasible(self) -> bool:
        return (self.planned and not self.unsafe_targets
                and (self.trajectory is None or self.trajectory.status.solved))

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
                         "place_id": t.place, "leg_m": round(leg, 3), "move_s": move}
                        for t, leg, move in zip(problem.targets, problem.legs,
                                                problem.move_seconds)],
            "unreachable": [{"id": symbol(u.object_id), "name": u.name,
                             "room": symbol(u.room) if u.room is not None else None,
                             "cause": u.cause} for u in problem.unreachable],
            "files": {name: str(path) for name, path in self.files.items()},
            "tour_length_m": round(problem.tour_length, 3),
            "mesh_faces": model.mesh_faces if model else None,
            "filtered_faces": model.filtered_faces if model else None,
            "obstacles": len(model.obstacles) if model else None,
            "interest_regions": len(model.interest_regions) if model else None,
            "warnings": list(problem.warnings) + (list(model.warnings) if model else []),
        }
        if self.cover is not None:
            document["safe_regions"] = len(self.cover.regions)
            document["covered_fraction"] = round(self.cover.covered_fraction, 4)
            document["unsafe_targets"] = [{"id": symbol(t.object_id), "name": t.name}
                                          for t in self.unsafe_targets]
        if self.trajectory is not None:
            result = self.trajectory
            document["trajectory"] = {
                "status": result.status.value, "method": result.method.value,
                "duration": (round(float(result.trajectory.times[-1]), 3)
                             if result.trajectory is not None else None),
                "message": result.message,
                "infeasible_leg": result.infeasible_leg,
                "shortfall": (round(result.shortfall, 3) if result.shortfall is not None
                              else None)}
        if self.plan is not None and self.plan.conflict is not None:
            planned = self.plan.to_json()
            document["conflict"] = planned.get("conflict")
            document["relaxation"] = planned.get("relaxation")
            document["explanation"] = self.plan.conflict.explanation
        if not self.feasible and self.plan is not None:
            document["least_duration_s"] = self.least_duration
            document["allowed_s"] = self.command.upper
            document["legs"] = list(self.legs)
        if self.execution is not None:
            document["execution"] = {key: value for key, value in self.execution.to_json().items()
                                     if key in ("status", "reason", "duration")}
        if self.advice is not None:
            document["advice"] = self.advice.to_json()
        return document


def _begin(setup: MissionSetup) -> MissionRun:
    """Algorithms 1 and 2, and the generated RMPL written to the run folder."""
    prior = build_domain(list(setup.domain))
    verified = verify(setup.command, prior, setup.scene.lexicon)
    problem = ground_mission(verified, setup.scene, prior, setup.vehicles[0], order=setup.order,
                             space=configuration_space(setup.scene.scene, setup.vehicles[0]),
                             delta=setup.delta)
    check_run_folder(setup.out)
    refuse_inputs([setup.out / name for name in OUTPUT_FILES], setup.inputs)
    # The earlier run's files go before this run writes any, so that a run that fails part
    # way leaves its own files, never a mixture.
    open_folder(setup.out, FolderKind.RUN, OUTPUT_FILES, force=setup.force)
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
    # Each move's lower bound comes from its leg, through the TPN expansion's hook.
    bounds = move_bounds(run.problem, setup.vehicles[0])
    tpn = expand(build_domain([*setup.domain, *generated]), episode_bounds=bounds)
    result = plan(tpn)
    files = dict(run.files)
    files["qsp.json"] = write_atomic(setup.out / "qsp.json",
                                     (json.dumps(result.to_json(), indent=2) + "\n").encode())
    return dataclasses.replace(run, plan=result, files=files, leg_sources=bounds.reasons, tpn=tpn)


def _model(setup: MissionSetup, run: MissionRun) -> MissionRun:
    model = build_model(run.verified, setup.scene, setup.vehicles, run.problem, delta=setup.delta)
    files = dict(run.files)
    files["executive-model.yaml"] = write_model(model, setup.out / "executive-model.yaml")
    return dataclasses.replace(run, model=model, files=files)


# ------------------------------------------------------------ safe regions (engine.motion.iris)


@dataclass(frozen=True, eq=False)
class SafeRegions:
    """A vehicle's safe regions: the cover of the free space it can reach and its region graph.

    ``to_json()`` is engine.motion.iris.to_json's regions document.
    """

    vehicle: str
    cover: RegionCover
    graph: nx.Graph

    def to_json(self) -> dict:
        from engine.motion.iris import to_json

        return to_json(self.cover, self.graph)


def safe_regions(scene: SceneGraph, space: ConfigurationSpace,
                 start: tuple[float, float]) -> SafeRegions:
    """IRIS regions covering the part of ``space``'s free space that holds ``start``, seeded at
    the scene's places there first; cached in the world cache folder per free space and radius.

    Parameters
    ----------
    scene
        The scene graph whose places seed the cover.
    space
        The vehicle's configuration space.
    start
        Where the vehicle starts: only the free space connected to it is covered.
    """
    # scipy's optimisers and the cover are loaded only by what goes this far.
    from engine.motion.iris import cached_cover, region_graph

    home = space.component_of(start)
    free = space.components[home] if home is not None else space.free
    places = np.array([n.position[:2] for n in scene.layer(Layer.PLACES)],
                      dtype=float).reshape(-1, 2)
    inside = shapely.contains_xy(free, places[:, 0], places[:, 1])
    cover = cached_cover(worlds.cache_dir(), free, places[inside], space.bounds,
                         space.vehicle.radius)
    return SafeRegions(space.vehicle.name, cover, region_graph(cover.regions))


def _regions(setup: MissionSetup, run: MissionRun) -> MissionRun:
    """The safe regions of the first vehicle; every target's interest region must meet one."""
    from engine.motion.iris import unreachable_targets

    model = run.model
    found = safe_regions(setup.scene.scene, model.configuration_spaces[model.vehicles[0].name],
                         model.start)
    targets = [r for r in model.interest_regions
               if r.object_id in {t.id for t in run.problem.targets}]
    missing = unreachable_targets(found.cover.regions, [r.polygon for r in targets])
    model = dataclasses.replace(model, safe_regions=found.cover.regions, region_graph=found.graph,
                                warnings=model.warnings + ((found.cover.cache_note,)
                                                           if found.cover.cache_note else ()))
    files = dict(run.files)
    files["executive-model.yaml"] = write_model(model, setup.out / "executive-model.yaml")
    unsafe = tuple(UnsafeTarget(targets[i].name, targets[i].object_id) for i in missing)
    return dataclasses.replace(run, model=model, files=files, cover=found.cover,
                               unsafe_targets=unsafe)


# ------------------------------------------------------------ trajectory (engine.motion.trajectory)


def _tour_moves(run: MissionRun) -> list[tuple[Episode, float, float]]:
    """The plan's move episodes in the tour's order, each with the least duration of the
    activity after it (the dwell at its target) and the least pause the plan puts between the
    end of the activity before it and its start."""
    qsp = run.plan.qsp
    window = {e.id: e for e in qsp.events}
    ordered = sorted(qsp.episodes, key=lambda e: (window[e.start].earliest, window[e.end].earliest))
    moves = []
    for k, episode in enumerate(ordered):
        if episode.activity != "move":
            continue
        before = ordered[k - 1].end if k > 0 else None
        pause = max([float(c.lb) for c in qsp.constraints
                     if c.source_event == before and c.target_event == episode.start], default=0.0)
        moves.append((episode, float(ordered[k + 1].lb) if k + 1 < len(ordered) else 0.0,
                      max(pause, 0.0)))
    return moves


def tour_waypoints(run: MissionRun) -> tuple[Waypoint, ...]:
    """The trajectory's waypoints from a run's plan: each target's interest region, entered in
    the window of the end of its move and held for the least duration of the activity after it;
    its leg starts no earlier than its move's start event may.
    """
    from engine.motion.trajectory import Waypoint

    window = {e.id: e for e in run.plan.qsp.events}
    region = {r.object_id: r for r in run.model.interest_regions}
    waypoints = []
    for target, (move, dwell, pause) in zip(run.problem.targets, _tour_moves(run)):
        arrival = window[move.end]
        pieces = [p for p in getattr(region[target.id].polygon, "geoms",
                                     [region[target.id].polygon])]
        waypoints.append(Waypoint(target.name, max(pieces, key=lambda p: p.area),
                                  float(arrival.earliest), float(arrival.latest), dwell,
                                  float(window[move.start].earliest), pause))
    return tuple(waypoints)


def _flown_plan(run: MissionRun, result: TrajectoryResult) -> tuple[PlanResult | None,
                                                                    TrajectoryResult]:
    """The plan tightened by the trajectory's timing: each move lasts at least as long as its
    leg takes (the vehicle may wait before a leg, never fly it faster), joined to the plan's
    network so that every window shrinks to what the trajectory allows. When the plan cannot
    take a leg's duration, the trajectory is infeasible on that leg, by the seconds it overruns.
    """
    from engine.planning.qsp import PlannedConstraint, tighten
    from engine.planning.kinds import ConstraintKind
    from engine.motion.legs import Status

    moves = _tour_moves(run)
    added = [PlannedConstraint(move.start, move.end, Fraction(leg.duration), math.inf,
                               ConstraintKind.EPISODE, f"trajectory leg {leg.index + 1}",
                               f"the trajectory's leg {leg.index + 1} to {leg.name} takes "
                               f"{leg.duration:.2f} s")
             for leg, (move, _, _) in zip(result.legs, moves)]
    tightened = tighten(run.plan.qsp, added)
    if tightened.qsp is not None:
        return dataclasses.replace(run.plan, qsp=tightened.qsp), result
    k = added.index(tightened.failed)
    leg = result.legs[k]
    message = (f"leg {k + 1} to {leg.name} takes {leg.duration:.1f} s, "
               f"{tightened.shortfall:.1f} s more than the plan allows its move")
    return None, dataclasses.replace(result, status=Status.INFEASIBLE, trajectory=None,
                                     message=message, infeasible_leg=k,
                                     shortfall=tightened.shortfall)


def _trajectory(setup: MissionSetup, run: MissionRun) -> MissionRun:
    """A trajectory through the safe regions that meets every target in its window; the plan
    the executive receives (and qsp.json) is tightened by its timing."""
    from engine.motion.legs import State
    from engine.motion.trajectory import Method, plan_trajectory, write_csv

    model = run.model
    result = plan_trajectory(model.safe_regions, model.region_graph,
                             State(np.asarray(model.start, dtype=float)), tour_waypoints(run),
                             model.vehicles[0], end_window=(setup.command.lower,
                                                            setup.command.upper),
                             method=Method.REGION_GRAPH, bounds=model.bounds)
    files = dict(run.files)
    planned = run.plan
    if result.trajectory is not None:
        flown, result = _flown_plan(run, result)
        if flown is not None:
            planned = flown
            files["qsp.json"] = write_atomic(
                setup.out / "qsp.json", (json.dumps(flown.to_json(), indent=2) + "\n").encode())
            files["trajectory.csv"] = write_csv(result.trajectory, setup.out / "trajectory.csv")
    return dataclasses.replace(run, plan=planned, trajectory=result, files=files)


# ------------------------------------------------------------ execution (engine.execution.executive)


def ready_for_execution(setup: MissionSetup, run: MissionRun) -> MissionRun:
    """The run with its safe regions and trajectory: the stages it stopped before run now
    (a console mission stops at the model; its execution needs the trajectory)."""
    for stage, step in STAGES:
        if not run.feasible:
            break
        if (stage is Stage.REGIONS and run.cover is None) or \
                (stage is Stage.TRAJECTORY and run.trajectory is None):
            run = step(setup, run)
    return run


def _initial_values(domain) -> dict:
    """The objects' attributes before the mission, keyed by accessor (as effects name them)."""
    values: dict = {}
    for name, info in domain.objects.items():
        slots = domain.classes[info.class_name].slots
        values[name] = {(slots[slot].accessor or slot) if slot in slots else slot: value
                        for slot, value in info.values.items()}
    return values


def prepare_execution(setup: MissionSetup, run: MissionRun) -> Executive:
    """An executive for a run's plan, model and trajectory, from the initial state its files
    hold (the run must have been through the trajectory stage: ``ready_for_execution``), with
    the mission's domain for the schedule replans.

    Raises
    ------
    engine.execution.simulation.DisturbanceError
        For a ``block`` that names no door of the scene.
    """
    # The execution stack is imported only by a run that executes.
    from engine.execution.dispatch import plan_view
    from engine.execution.executive import Executive

    generated = [parse_file(run.files[name]) for name in ("initial-state.rmpl", "main.rmpl")]
    domain = build_domain([*setup.domain, *generated])
    model, scene = run.model, setup.scene.scene
    view = plan_view(run.plan.qsp, model.vehicles[0])
    places = {a.destination: np.array(scene.nodes[a.destination].position[:2])
              for a in view.activities
              if a.destination is not None and a.destination in scene.nodes}
    doors = _closed_doors(setup)
    # A move ends in the interest region of the target its place was chosen for.
    region_of = {r.object_id: r.polygon for r in model.interest_regions}
    standing = {t.place: region_of[t.id] for t in run.problem.targets if t.id in region_of}
    trajectory = run.trajectory.trajectory if run.trajectory is not None else None
    return Executive(view, model, places, _initial_values(domain), seed=setup.seed,
                     disturbances=setup.disturbances, doors=doors, standing=standing,
                     trajectory=trajectory, programs=setup.domain, domain=domain)


def _closed_doors(setup: MissionSetup) -> dict[str, Polygon]:
    """The doors the mission's ``block`` disturbances close, by name (``lobby/hallway-south``)."""
    if not setup.disturbances:
        return {}
    # A disturbance is the simulation's: with one, the simulation is loaded already.
    from engine.execution.simulation import DisturbanceKind, door_blocker

    return {f"{d.rooms[0]}/{d.rooms[1]}": door_blocker(setup.scene.scene, *d.rooms)
            for d in setup.disturbances if d.kind is DisturbanceKind.BLOCK}


def write_execution_files(setup: MissionSetup, run: MissionRun,
                          execution: Execution) -> MissionRun:
    """execution.json, executed.csv and map.png with the planned and executed paths, and
    the run folder's manifest listing them."""
    from engine.execution.record import write_execution

    record_folder(setup.out, FolderKind.RUN, OUTPUT_FILES)
    files = dict(run.files)
    files.update(write_execution(execution, setup.out))
    run = _draw_map(setup, dataclasses.replace(run, execution=execution, files=files))
    record_folder(setup.out, FolderKind.RUN, run.files)
    return run


def _execute(setup: MissionSetup, run: MissionRun) -> MissionRun:
    from engine.execution.record import write_execution
    from engine.execution.kinds import ExecutionStatus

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
    (Stage.REGIONS, _regions),
    (Stage.TRAJECTORY, _trajectory),
    (Stage.EXECUTION, _execute),
)


def run_mission(setup: MissionSetup, until: Stage = Stage.MODEL) -> MissionRun:
    """Run a mission's stages in order, up to and including ``until``.

    Writes ``initial-state.rmpl`` and ``main.rmpl``, then each stage's files, into
    ``setup.out``. An infeasible plan is a result (the later stages do not run), not an
    exception.

    Raises
    ------
    engine.grounding.verify.MissionError
        A command the domain or the scene cannot carry out (algorithm 1's typed errors).
    engine.grounding.ground.GroundingError
        A scene or fleet that cannot ground the mission (no start, no places, no path).
    engine.files.OverwriteError
        An output that would replace one of ``setup.inputs``, or a folder that is empty text
        or inside the installed package; ``engine.files.FolderError`` for a folder that holds
        files groundplan did not write (unless ``setup.force``). The files an earlier run in
        the folder wrote (its manifest's) are removed before this run writes, so that the
        folder holds one run; the manifest then lists this run's.
    """
    run = _staged(setup, until)
    if setup.advise:
        run = _advised(setup, run)
    run = _draw_map(setup, run)
    record_folder(setup.out, FolderKind.RUN, run.files)
    return run


def _staged(setup: MissionSetup, until: Stage) -> MissionRun:
    """The stages up to ``until``, or up to the first that falls short; no map."""
    _PROGRESS.info("verifying and grounding")
    run = _begin(setup)
    if run.problem.unreachable:
        # Infeasible before planning; the model still shows where the targets are.
        return _model(setup, run) if until is not Stage.PLAN else run
    for stage, step in STAGES:
        _PROGRESS.info("%s", _DOING[stage])
        run = step(setup, run)
        if stage is until or not run.feasible:
            break
    return run


def _draw_map(setup: MissionSetup, run: MissionRun) -> MissionRun:
    """``map.png`` of the model with all the later stages reached, drawn once (a second each):
    with an execution, its replanned and executed paths on top."""
    if run.model is None:
        return run
    flown = run.trajectory.trajectory if run.trajectory is not None else None
    drawn = write_map(run.model, setup.out / "map.png", setup.command.source, flown,
                      run.execution, _closed_doors(setup))
    files: dict[str, Path] = {}
    for name, path in run.files.items():   # listed beside the model, where it always was
        files[name] = path
        if name == "executive-model.yaml":
            files["map.png"] = drawn
    return dataclasses.replace(run, files=files)


# ------------------------------------------------------------ advice (engine.advice's trials)


def _advised(setup: MissionSetup, run: MissionRun) -> MissionRun:
    """The run with engine.advice's relaxations when it fell short at a stage bounds can help:
    an infeasible plan's conflict then carries them, worded with the stage that set them."""
    failed = _shortfall(setup, run, setup.command.upper, bool(setup.disturbances))
    if failed is None:
        return run
    advice = advise(failed, functools.partial(_relaxations, setup, run),
                    functools.partial(_trial, setup, run))
    plan = run.plan
    if plan.conflict is not None and advice.relaxations:
        worded = tuple(advice.worded(r) for r in advice.relaxations)
        conflict = dataclasses.replace(plan.conflict, relaxations=worded,
                                       relaxation=worded[0] if len(worded) == 1 else None)
        plan = dataclasses.replace(plan, conflict=conflict)
    return dataclasses.replace(run, plan=plan, advice=advice)


def _shortfall(setup: MissionSetup, run: MissionRun, deadline: float,
               disturbed: bool) -> Trial | None:
    """How a run with the mission's deadline at ``deadline`` fell short, with the least
    durations the stage that did measured; None when it succeeded as far as it went, or fell
    short where no bound helps (no path, no safe region, a ``disturbed`` execution)."""
    if run.problem.unreachable or run.unsafe_targets or run.plan is None:
        return None
    if run.plan.status is not PlanStatus.OK:
        conflict = run.plan.conflict
        return (Trial(False, Setter.PLAN, conflict.explanation)
                if run.plan.status is PlanStatus.INFEASIBLE and conflict.relaxations else None)
    result = run.trajectory
    if result is not None and not result.status.solved:
        from engine.motion.legs import Status   # only a run that reached its trajectory has one

        if result.status is not Status.INFEASIBLE:
            return None
        # The tour stops at its first late leg; the legs do not depend on the windows, so a
        # copy with a looser deadline flies them all.
        floors = _flown(run)
        for episode, floor in _flown(_tried(setup, 2 * deadline, Stage.TRAJECTORY)).items():
            if episode not in floors or floor.seconds > floors[episode].seconds:
                floors[episode] = floor
        return Trial(False, Setter.TRAJECTORY, f"the trajectory: {result.message}", floors)
    if run.execution is None or run.execution.succeeded or disturbed:
        return None
    return Trial(False, Setter.EXECUTION, f"a nominal execution: {run.execution.reason}",
                 _executed(_tried(setup, 2 * deadline, Stage.EXECUTION)))


def _flown(run: MissionRun) -> dict[int, Floor]:
    """How long each leg the trajectory stage flew takes, by the move episode it flies."""
    if run.trajectory is None or run.plan is None or run.plan.qsp is None:
        return {}
    return {move.id: floor_of(leg.duration, f"the trajectory's leg {leg.index + 1} to "
                                            f"{leg.name} takes {leg.duration:.3f} s")
            for leg, (move, _, _) in zip(run.trajectory.legs, _tour_moves(run))
            if leg.duration > move.lb}


def _executed(probe: MissionRun) -> dict[int, Floor]:
    """How long each activity of a nominal execution takes, measured on a copy of the mission
    with a looser deadline: the executive starts each as early as it may and the world's draws
    follow the seed, so where the deadline stands changes what happens only when it passes."""
    if probe.execution is None:
        return {}
    at = {event.id: event.time for event in probe.execution.events if event.plan == 0}
    label = {window.id: window.label for window in probe.plan.qsp.events}
    floors = {}
    for episode in probe.plan.qsp.episodes:
        start, end = at.get(label[episode.start]), at.get(label[episode.end])
        if start is not None and end is not None and end - start > episode.lb:
            floors[episode.id] = floor_of(end - start, f"a nominal execution's {episode.text} "
                                                       f"takes {end - start:.3f} s")
    return floors


def _tried(setup: MissionSetup, deadline: float, until: Stage = Stage.EXECUTION) -> MissionRun:
    """The mission run to ``until`` with no disturbance and the deadline at ``deadline``, in a
    scratch folder, as a user who rewrote the command would run it."""
    command = dataclasses.replace(setup.command, upper=deadline)
    with tempfile.TemporaryDirectory(prefix="groundplan-advice-") as folder:
        return _staged(dataclasses.replace(setup, command=command, out=Path(folder),
                                           disturbances=(), on_step=None), until)


def _trial(setup: MissionSetup, run: MissionRun, relaxations: tuple[Relaxation, ...]) -> Trial:
    """Engine.advice's trial: the mission with its deadline rewritten as ``relaxations`` say."""
    deadline = _deadline_source(run)
    others = [r for r in relaxations if r.source != deadline]
    if others:
        return Trial(False, None, f"only the mission's deadline is tried, not {others[0].text}")
    tried_deadline = float(relaxations[0].new)
    tried = _tried(setup, tried_deadline)
    return _shortfall(setup, tried, tried_deadline, False) or Trial(
        tried.execution is not None and tried.execution.succeeded,
        message="" if tried.execution is not None else "the mission stopped before executing")


def _deadline_source(run: MissionRun) -> str | None:
    """What a conflict names the mission's deadline by: main's upper bound in main.rmpl."""
    main, upper = str(run.files["main.rmpl"]), exact_seconds(run.command.upper)
    return next((c.source(True) for c in run.tpn.constraints
                 if c.kind is ConstraintKind.PROGRAM and c.ub == upper
                 and c.source(True).startswith(main + ":")), None)


def _relaxations(setup: MissionSetup, run: MissionRun,
                 floors: Mapping[int, Floor]) -> tuple[Relaxation, ...]:
    """Engine.advice's planner: the relaxations of the mission as written, with each activity
    lasting at least its floor."""
    generated = [parse_file(run.files[name]) for name in ("initial-state.rmpl", "main.rmpl")]
    hook = RaisedBounds(move_bounds(run.problem, setup.vehicles[0]), floors)
    result = plan(expand(build_domain([*setup.domain, *generated]), episode_bounds=hook))
    return () if result.conflict is None else result.conflict.relaxations

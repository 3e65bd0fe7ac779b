"""One operator's working state: the console's only door into the engine.

Every console command, from the command line or a face, is one method here; each returns typed
values (each with ``to_json()``) and raises GroundplanError subclasses on bad input. The Session
keeps the operator's domain, the scenes opened, the vehicles and the last mission; nothing here
prints or formats text. The few engine names a face needs are re-exported here.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

from grammar import ast
from grammar.command import parse_mission
from grammar.errors import GroundplanError
from grammar.emit import emit
from grammar.parse import parse, parse_file

if TYPE_CHECKING:
    from engine.planning.domain import Domain
    from engine.scene.dsg import symbol
    from engine.grounding.model import ExecutiveModel
    from engine.grounding.ground import TourOrder
    from engine.planning.qsp import PlanResult, PlanStatus
    from engine.planning.planner import Control
    from engine.planning.tpn import ConstraintKind
    from engine.mission import MissionRun, SafeRegions, Stage
    from engine.planning.networks import NetworkReport
    from engine.execution.executive import Executive
    from engine.execution.record import Execution, ExecutionStatus, StepReport
    from engine.execution.simulation import Disturbance
    from engine.scene.query import Answer, Description, SceneIndex
    from engine.planning.tpn import TPN
    from engine.motion.vehicles import Vehicle
    from engine.grounding.verify import VerifiedMission

__all__ = ["Session", "ProgramSummary", "PlanStatus", "PlanResult", "Stage", "TourOrder",
           "MissionRun", "SafeRegions", "symbol", "ExecutionError", "ExecutionStatus",
           "StepReport", "Execution", "ConstraintKind", "SessionStateError", "ExecutiveModel"]

# The engine's modules are imported on first use, here and only here (``_engine``): the scene,
# geometry and drawing stacks (spark-dsg, shapely, scipy, matplotlib) take most of a second, the
# planner's numpy a tenth, and `groundplan parse` needs neither.
_REEXPORTED = {"Stage": "mission", "MissionRun": "mission", "SafeRegions": "mission",
               "TourOrder": "grounding.ground",
               "symbol": "scene.dsg", "PlanStatus": "planning.qsp", "PlanResult": "planning.qsp",
               "ExecutionStatus": "execution.record", "StepReport": "execution.record",
               "Execution": "execution.record", "ConstraintKind": "planning.tpn",
               "ExecutiveModel": "grounding.model", "Control": "planning.planner"}


def _engine(name: str) -> ModuleType:
    return importlib.import_module(f"engine.{name}")


def __getattr__(name: str) -> object:
    if name in _REEXPORTED:
        return getattr(_engine(_REEXPORTED[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class ExecutionError(GroundplanError, RuntimeError):
    """An execution command with nothing to execute (no feasible mission with a model yet)."""


def _shown(path: Path) -> Path:
    """A shipped file's path as messages show it: relative to the working folder when inside it
    (``engine/scene/worlds/office/domain.rmpl:83``, as a compiler would), else as it is."""
    try:
        return path.relative_to(Path.cwd())
    except ValueError:
        return path


@dataclass(frozen=True, slots=True)
class ProgramSummary:
    """What one RMPL file holds: counts of its forms, and whether it defines ``main``."""

    name: str
    classes: int
    control_programs: int
    primitives: int
    initial_states: int
    has_main: bool

    @classmethod
    def of(cls, name: str, program: ast.Program) -> ProgramSummary:
        programs = program.control_programs
        return cls(name, len(program.classes), len(programs),
                   sum(p.is_primitive for p in programs), len(program.initial_states),
                   any(p.name == "main" for p in programs))

    def to_json(self) -> dict:
        return {"name": self.name, "classes": self.classes,
                "control_programs": self.control_programs, "primitives": self.primitives,
                "initial_states": self.initial_states, "main": self.has_main}


class Session:
    """One operator's state: the domain loaded, the scenes opened, the last mission run.

    Parameters
    ----------
    world
        The built-in world name or spark-dsg file that questions and missions use by default.
    """

    def __init__(self, world: str | Path = "office") -> None:
        self.world: str | Path = world
        self.scenes: dict[str, SceneIndex] = {}   # world name or file -> its indexed scene
        self.domain_programs: tuple[ast.Program, ...] = ()   # () means: the world's own domain
        self.last_run: MissionRun | None = None
        self.last_setup = None                    # the MissionSetup of last_run
        self.executive: Executive | None = None   # the execution under way, if any

    # ------------------------------------------------------------ RMPL

    @staticmethod
    def parse_rmpl(paths: list[str | Path]) -> list[ast.Program]:
        """Parse RMPL files; a syntax error in any file stops at that file.

        Raises
        ------
        grammar.errors.RMPLSyntaxError
            For the first file that does not parse.
        OSError
            For a file that cannot be read.
        """
        return [parse_file(path) for path in paths]

    @staticmethod
    def canonical_text(program: ast.Program) -> str:
        """The program as canonical RMPL text."""
        return emit(program)

    @staticmethod
    def summarise(name: str, program: ast.Program) -> ProgramSummary:
        """What one parsed file holds."""
        return ProgramSummary.of(name, program)

    def load_domain(self, paths: list[str | Path]) -> Domain:
        """Make the RMPL files the session's domain for the missions that follow.

        Raises
        ------
        grammar.errors.RMPLSyntaxError, engine.planning.domain.DomainError
            When a file does not parse or the files do not make a usable domain (then the
            session keeps the domain it had).
        """
        programs = tuple(self.parse_rmpl(paths))
        domain = _engine("planning.domain").build_domain(list(programs))
        self.domain_programs = programs
        return domain

    def define(self, text: str, source: str = "<console>") -> Domain:
        """Join RMPL typed by the operator to the session's domain.

        A control program or class with the name of one already there replaces it.

        Raises
        ------
        grammar.errors.RMPLSyntaxError, engine.planning.domain.DomainError
            When the text does not parse or the domain it makes is unusable (then the session
            keeps the domain it had).
        """
        added = parse(text, source)
        names = {form.name for form in added.forms if hasattr(form, "name")}
        kept = tuple(ast.Program(tuple(form for form in program.forms
                                       if getattr(form, "name", None) not in names),
                                 program.file)
                     for program in self._domain_programs())
        programs = (*kept, added)
        domain = _engine("planning.domain").build_domain(list(programs))
        self.domain_programs = programs
        return domain

    def _domain_programs(self) -> tuple[ast.Program, ...]:
        if not self.domain_programs:
            self.domain_programs = (parse_file(_shown(_engine("scene.worlds").domain_path())),)
        return self.domain_programs

    def plan(self, paths: list[str | Path], program: str = "main", *,
             controllability: Control | None = None) -> PlanResult:
        """Plan ``program`` of RMPL files taken together (``engine.planning.qsp.PlanResult``).

        Domain, initial state and the program may be split across the files. An infeasible
        mission is a result (status INFEASIBLE with its Conflict), not an exception. With
        contingent durations the plan must be ``controllability`` (default dynamically)
        controllable.

        Raises
        ------
        grammar.errors.RMPLSyntaxError
            For a file that does not parse.
        engine.planning.domain.DomainError
            For RMPL that parses but that the planner cannot use (each problem at file:line).
        """
        planner = _engine("planning.planner")
        domain = _engine("planning.domain").build_domain(self.parse_rmpl(paths))
        return planner.plan(_engine("planning.tpn").expand(domain, program),
                            controllability=controllability or planner.Control.DYNAMIC)

    def check_network(self, path: str | Path) -> NetworkReport:
        """Consistency and controllability of a temporal-network file (``engine.planning.networks``).

        Raises
        ------
        engine.planning.networks.NetworkFormatError
            For a file that is not MERS TPN XML, CCTP XML or HEATlab STNU JSON.
        """
        networks = _engine("planning.networks")
        return networks.analyse(networks.read_network(path))

    # ------------------------------------------------------------ scenes

    def scene(self, world: str | Path | None = None) -> SceneIndex:
        """The scene graph of a built-in world or a spark-dsg file, indexed for questions.

        Loaded once per session (built worlds come from the on-disk cache when it is current);
        ``.scene`` is the SceneGraph. ``None`` means the session's world.

        Raises
        ------
        engine.scene.dsg.SceneGraphError
            For an unknown world (with a did-you-mean) or a file that cannot be used.
        """
        key = str(self.world if world is None else world)
        if key not in self.scenes:
            self.scenes[key] = _engine("scene.query").SceneIndex(_engine("scene.worlds").open_scene(key))
        return self.scenes[key]

    def describe_world(self, world: str | Path | None = None) -> Description:
        """What a scene graph holds (``engine.scene.query.Description``): layers, rooms, classes."""
        return _engine("scene.query").describe(self.scene(world))

    def export_world(self, world: str | Path, path: str | Path) -> Path:
        """Write a world or file as a spark-dsg file (JSON for ``.json``, else binary).

        Raises
        ------
        engine.scene.dsg.SceneGraphError
            When ``path`` is the file the scene graph was read from.
        """
        return _engine("scene.dsg").save_scene_graph(self.scene(world).scene, path)

    def ask(self, text: str, world: str | Path | None = None) -> Answer:
        """Answer a question about a scene graph (``engine.scene.query.Answer``).

        Raises
        ------
        grammar.command.CommandError
            For a sentence the grammar does not accept or a word the scene does not know.
        """
        return _engine("scene.query").ask(self.scene(world), text)

    # ------------------------------------------------------------ missions

    def mission(self, text: str, *, world: str | Path | None = None,
                domain: str | Path | None = None, vehicles: str | Path | None = None,
                out: str | Path | None = None, until: Stage | None = None,
                order: TourOrder | None = None, delta: float = 1.0, seed: int = 0,
                disturbances: tuple[str | Disturbance, ...] = (),
                on_step: Callable[[StepReport], None] | None = None) -> MissionRun:
        """Run a mission through the stages of ``engine.mission`` up to ``until``.

        The domain is ``domain`` when given, else the session's (``load_domain``, ``define``),
        else the world's own; the fleet is ``vehicles`` or the world's vehicles file. Files go
        into ``out``, default a new folder under ``./runs/`` named for the mission. An infeasible
        plan is a result, not an exception. With ``until`` EXECUTION the mission is run in
        simulation with ``seed`` and ``disturbances`` (``noise:SIGMA``, ``push``, ``slow:F``,
        ``block:A/B``), ``on_step`` seeing each step's report as it happens.

        Raises
        ------
        grammar.command.CommandError
            A malformed command, or one the domain or the scene cannot carry out
            (engine.grounding.verify's typed errors).
        grammar.errors.GroundplanError
            Bad domain, vehicles or scene-graph files; an output that would replace an input.
        """
        mission, worlds = _engine("mission"), _engine("scene.worlds")
        command = parse_mission(text)
        world = self.world if world is None else world
        domain_programs = (tuple(self.parse_rmpl([domain])) if domain is not None
                           else self._domain_programs())
        vehicles_file = Path(vehicles) if vehicles is not None else worlds.vehicles_path()
        fleet = _engine("motion.vehicles").load_vehicles(vehicles_file)
        scene = self.scene(world)
        folder = (Path(out) if out is not None else _engine("files").new_run_folder(
            Path("runs"), f"{command.action.text}-{command.target.text}"))
        inputs = tuple(Path(p.file) for p in domain_programs if Path(p.file).is_file())
        world_file = (Path(world),) if Path(world).is_file() else ()
        setup = mission.MissionSetup(
            command, domain_programs, scene, fleet, folder,
            inputs=(*inputs, vehicles_file, *world_file),
            order=order or mission.TourOrder.SHORTEST, delta=delta, seed=seed,
            disturbances=self._disturbances(disturbances), on_step=on_step)
        self.executive = None
        self.last_setup = setup
        self.last_run = mission.run_mission(setup, until or mission.Stage.MODEL)
        return self.last_run

    def advance_mission(self, until: Stage) -> MissionRun:
        """Run the last mission on through the stages it has not run yet, up to ``until``.

        A face that stopped a mission early (the TUI stops at the model, to show the plan at
        once) resumes it here, one stage at a time if it likes; a mission that is infeasible
        goes no further. The files of the stages run join the run folder's.

        Raises
        ------
        SessionStateError
            No mission yet.
        """
        mission = _engine("mission")
        run, setup = self._last_run(), self.last_setup
        ran = {mission.Stage.PLAN: run.plan, mission.Stage.MODEL: run.model,
               mission.Stage.REGIONS: run.cover, mission.Stage.TRAJECTORY: run.trajectory,
               mission.Stage.EXECUTION: run.execution}
        for stage, step in mission.STAGES:
            if not run.feasible:
                break
            if ran[stage] is None:
                run = step(setup, run)
            if stage is until:
                break
        _engine("files").remove_stale(setup.out, mission.OUTPUT_FILES, run.files)
        self.last_run = run
        return run

    def regions(self, world: str | Path | None = None,
                vehicles: str | Path | None = None) -> SafeRegions:
        """The safe regions of the fleet's first vehicle in a world: the IRIS cover of the free
        space connected to its start, and the region graph (cached per world and radius).

        Raises
        ------
        engine.grounding.ground.GroundingError
            No start for the vehicle (no agent in the scene graph, none in the vehicles file).
        grammar.errors.GroundplanError
            Bad vehicles or scene-graph files.
        """
        worlds = _engine("scene.worlds")
        vehicles_file = Path(vehicles) if vehicles is not None else worlds.vehicles_path()
        vehicle = _engine("motion.vehicles").load_vehicles(vehicles_file)[0]
        scene = self.scene(world).scene
        start, _ = _engine("grounding.ground").vehicle_start(scene, vehicle)
        space = _engine("grounding.model").configuration_space(scene, vehicle)
        return _engine("mission").safe_regions(scene, space, (float(start[0]), float(start[1])))

    def mission_regions(self) -> SafeRegions:
        """The last mission's safe regions: its regions stage's when it ran that far, else those
        of its model's first vehicle from its start (computed, or read from the cache).

        Raises
        ------
        SessionStateError
            No mission yet, or one that stopped before its executive model.
        """
        run = self._last_run()
        if run.model is None:
            raise SessionStateError("no executive model yet: give a feasible mission first, such "
                                    'as ["robot", "move-and-water", "plant", "hallway", (0,3600)]')
        mission, model = _engine("mission"), run.model
        vehicle = model.vehicles[0]
        if run.cover is not None and model.region_graph is not None:
            return mission.SafeRegions(vehicle.name, run.cover, model.region_graph)
        return mission.safe_regions(self.last_setup.scene.scene,
                                    model.configuration_spaces[vehicle.name], model.start)

    # ------------------------------------------------------------ execution

    @staticmethod
    def _disturbances(items: tuple[str | Disturbance, ...]) -> tuple[Disturbance, ...]:
        if not items:
            return ()   # the simulation (and scipy) are not imported for a mission without any
        parse = _engine("execution.simulation").parse_disturbance
        return tuple(parse(item) if isinstance(item, str) else item for item in items)

    def execute(self, seed: int = 0, disturbances: tuple[str | Disturbance, ...] = ()
                ) -> StepReport:
        """Ready the last mission's plan for execution in simulation (nothing happens yet).

        A mission that stopped before its safe regions and trajectory gets them first (the
        executive tracks the trajectory). Returns the report of the start: time 0, the vehicle
        at rest where it starts.

        Raises
        ------
        ExecutionError
            When no mission has run to a feasible plan with its model, or no trajectory meets
            the plan (the trajectory planner's message says why).
        engine.execution.simulation.DisturbanceError
            For a disturbance the simulation does not know, or a door the scene does not have.
        """
        run, setup = self.last_run, self.last_setup
        if run is None or setup is None or not run.feasible or run.model is None:
            raise ExecutionError("nothing to execute: run a mission to a feasible plan and its "
                                 "model first (mission ... --until model)")
        setup = dataclasses.replace(setup, seed=int(seed),
                                    disturbances=self._disturbances(disturbances))
        mission = _engine("mission")
        run = self.last_run = mission.ready_for_execution(setup, run)
        if not run.feasible:
            why = (run.trajectory.message if run.trajectory is not None
                   and not run.trajectory.status.solved else
                   "a target has no safe region to stand in: "
                   + ", ".join(t.name for t in run.unsafe_targets))
            raise ExecutionError(f"nothing to execute: {why}")
        self.last_setup = setup
        self.executive = mission.prepare_execution(setup, run)
        return self.executive.current()

    def _executive(self) -> Executive:
        if self.executive is None:
            raise ExecutionError("no execution under way: start one with execute")
        return self.executive

    def step(self, n: int = 1) -> StepReport:
        """Run the execution to its next ``n`` event instants; what happened.

        Raises
        ------
        ExecutionError
            When no execution is under way.
        """
        report = self._executive().step(n)
        self._write_if_done()
        return report

    def run_execution(self) -> Execution:
        """Run the execution until it ends or is paused; when it ends, write execution.json
        and executed.csv into the mission's folder.

        Raises
        ------
        ExecutionError
            When no execution is under way.
        """
        execution = self._executive().run()
        self._write_if_done()
        return execution

    def pause(self) -> None:
        """Make a running ``run_execution`` stop after its current step."""
        self._executive().pause()

    def resume(self) -> Execution:
        """Clear a pause and run the execution on to its end."""
        execution = self._executive().resume()
        self._write_if_done()
        return execution

    def abort(self) -> StepReport:
        """Stop the vehicle safely and end the execution as failed."""
        report = self._executive().abort()
        self._write_if_done()
        return report

    def _write_if_done(self) -> None:
        executive = self._executive()
        if executive.status is _engine("execution.record").ExecutionStatus.RUNNING:
            return
        self.last_run = _engine("mission").write_execution_files(self.last_setup, self.last_run,
                                                                 executive.execution())

    # ------------------------------------------------------------ for the console's commands

    def domain(self) -> Domain:
        """The domain missions use now: the session's files and definitions, else the world's."""
        return _engine("planning.domain").build_domain(list(self._domain_programs()))

    def verify(self, text: str) -> VerifiedMission:
        """Algorithm 1 alone: check a mission command against the session's domain.

        Raises
        ------
        grammar.command.CommandError
            A malformed command, or one the domain cannot carry out.
        """
        return _engine("grounding.verify").verify(parse_mission(text), self.domain())

    @staticmethod
    def read_vehicles(path: str | Path) -> tuple[Vehicle, ...]:
        """Read a vehicles file (``engine.motion.vehicles``), to check it before missions use it.

        Raises
        ------
        engine.motion.vehicles.VehiclesError
            For a file that is not a usable vehicles file.
        """
        return _engine("motion.vehicles").load_vehicles(path)

    def mission_tpn(self) -> TPN:
        """The temporal plan network the last mission planned (``engine.planning.tpn.TPN``).

        Raises
        ------
        SessionStateError
            When no mission has run yet, or the last one stopped before planning.
        """
        run = self._last_run()
        if run.tpn is None:
            raise SessionStateError("the last mission stopped before planning (a target it "
                                    "cannot reach): it has no temporal plan network")
        return run.tpn

    def generated_rmpl(self) -> str:
        """The initial state and ``main`` the last mission wrote, as the planner read them.

        Raises
        ------
        SessionStateError
            When no mission has run yet.
        """
        run = self._last_run()
        return "".join(Path(run.files[name]).read_text(encoding="utf-8")
                       for name in ("initial-state.rmpl", "main.rmpl"))

    def export(self, folder: str | Path) -> tuple[Path, ...]:
        """Copy the files of the last mission into ``folder`` (atomic writes).

        Raises
        ------
        SessionStateError
            When no mission has run yet.
        engine.files.OverwriteError
            When a copy would replace one of the mission's inputs or its own source.
        """
        run = self._last_run()
        files = _engine("files")
        folder = Path(folder)
        targets = {name: folder / Path(path).name for name, path in run.files.items()}
        files.refuse_inputs(targets.values(), [*run.files.values(), *self._input_files()])
        return tuple(files.write_atomic(targets[name], Path(path).read_bytes())
                     for name, path in run.files.items())

    def reset(self) -> None:
        """Forget the last mission, its execution and the RMPL typed in; loaded scenes stay
        (they are caches)."""
        self.last_run = None
        self.last_setup = None
        self.executive = None
        self.domain_programs = ()

    @staticmethod
    def write_text(path: str | Path, text: str) -> Path:
        """Write a text file atomically (``engine.files``), such as a rewritten transcript."""
        return _engine("files").write_atomic(Path(path), text.encode("utf-8"))

    def _last_run(self) -> MissionRun:
        if self.last_run is None:
            raise SessionStateError("no mission yet: give one first, such as "
                                    '["robot", "move-and-water", "plant", "hallway", (0,3600)]')
        return self.last_run

    def _input_files(self) -> list[Path]:
        return [Path(p.file) for p in self.domain_programs if Path(p.file).is_file()]


class SessionStateError(GroundplanError, RuntimeError):
    """A command that needs something the session does not have yet (a mission, a plan)."""

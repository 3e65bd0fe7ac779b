"""One operator's working state: the console's only door into the engine.

Every console command, from the command line or a face, is one method here; each takes parsed
values (grammar.command's MissionCommand and Query) and returns typed values (each with
``to_json()``), and raises GroundplanError subclasses on bad input. The Session keeps the
operator's domain, the scenes opened, the vehicles, the last mission and its execution, which it
answers for and never hands out; nothing here prints or formats text.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from grammar import ast
from grammar.command import MissionCommand, Query
from grammar.errors import GroundplanError
from grammar.symbols import MISSION_EXAMPLE
from grammar.words import did_you_mean

# The names the faces need when they are imported come from the rooms' light modules; each
# heavy module (the scene and geometry stacks, the planner, the pipeline) is imported in the
# method that needs it, so a question loads the scene alone and `groundplan parse` no engine.
from engine.execution.kinds import ExecutionStatus
from engine.files import (FolderKind, check_target, new_run_folder, open_folder, record_folder,
                          refuse_inputs, write_atomic)
from engine.grounding.kinds import TourOrder
from engine.planning.kinds import ConstraintKind, Control, PlanStatus
from engine.scene.ids import symbol
from engine.stage import Stage

# The types of the values the Session returns, named for the faces' annotations too.
if TYPE_CHECKING:
    from engine.execution.executive import Executive
    from engine.execution.record import Execution, StepReport
    from engine.execution.simulation import Disturbance
    from engine.grounding.model import ExecutiveModel
    from engine.grounding.verify import VerifiedMission
    from engine.mission import MissionRun, MissionSetup, SafeRegions
    from engine.motion.vehicles import Vehicle
    from engine.planning.domain import Domain
    from engine.planning.networks import NetworkReport
    from engine.planning.qsp import PlanResult
    from engine.planning.tpn import TPN
    from engine.scene.query import Answer, Description, Found, RoomScope, SceneIndex

__all__ = ["Session", "SessionStateError", "ExecutionError", "ExecutionState", "ExecutionStatus",
           "TourOrder", "ConstraintKind", "Control", "PlanStatus", "Stage", "symbol"]


class ExecutionError(GroundplanError, RuntimeError):
    """An execution command with nothing to execute (no feasible mission with a model yet)."""


def _shown(path: Path) -> Path:
    """A shipped file's path as messages show it: relative to the working folder when inside it
    (``engine/scene/worlds/office/domain.rmpl:83``, as a compiler would), else as it is."""
    try:
        return path.relative_to(Path.cwd())
    except ValueError:
        return path


@dataclass(frozen=True)
class Export:
    """What ``export`` wrote: the folder (absolute), the files, whether they replaced an
    earlier export there, and whether the folder is outside the working folder."""

    folder: Path
    files: tuple[Path, ...]
    replaced: bool
    outside: bool

    def to_json(self) -> dict:
        return {"folder": str(self.folder), "files": [p.name for p in self.files],
                "replaced": self.replaced, "outside": self.outside}


@dataclass(frozen=True, slots=True)
class ExecutionState:
    """Where the execution under way stands: its status, its clock in seconds, and once it
    has ended (aborted, failed or done) the ids of the plan's events it never dispatched."""

    status: ExecutionStatus
    time: float
    not_run: tuple[str, ...] = ()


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
        self._executive: Executive | None = None   # the execution under way, if any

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
        from grammar.parse import parse_file

        return [parse_file(path) for path in paths]

    def load_domain(self, paths: list[str | Path]) -> Domain:
        """Make the RMPL files the session's domain for the missions that follow.

        Raises
        ------
        grammar.errors.RMPLSyntaxError, engine.planning.domain.DomainError
            When a file does not parse or the files do not make a usable domain (then the
            session keeps the domain it had).
        """
        from engine.planning.domain import build_domain

        programs = tuple(self.parse_rmpl(paths))
        domain = build_domain(list(programs))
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
        from engine.planning.domain import build_domain
        from grammar.parse import parse

        added = parse(text, source)
        names = {form.name for form in added.forms if hasattr(form, "name")}
        kept = tuple(ast.Program(tuple(form for form in program.forms
                                       if getattr(form, "name", None) not in names),
                                 program.file)
                     for program in self._domain_programs())
        programs = (*kept, added)
        domain = build_domain(list(programs))
        self.domain_programs = programs
        return domain

    def _domain_programs(self) -> tuple[ast.Program, ...]:
        if not self.domain_programs:
            from engine.scene.worlds import domain_path
            from grammar.parse import parse_file

            self.domain_programs = (parse_file(_shown(domain_path())),)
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
        from engine.planning.domain import build_domain
        from engine.planning.planner import plan
        from engine.planning.tpn import expand

        domain = build_domain(self.parse_rmpl(paths))
        return plan(expand(domain, program), controllability=controllability or Control.DYNAMIC)

    def check_network(self, path: str | Path) -> NetworkReport:
        """Consistency and controllability of a temporal-network file (``engine.planning.networks``).

        Raises
        ------
        engine.planning.networks.NetworkFormatError
            For a file that is not MERS TPN XML, CCTP XML or HEATlab STNU JSON.
        """
        from engine.planning.networks import analyse, read_network

        return analyse(read_network(path))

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
        from engine.scene.query import SceneIndex
        from engine.scene.worlds import open_scene

        key = str(self.world if world is None else world)
        if key not in self.scenes:
            self.scenes[key] = SceneIndex(open_scene(key))
        return self.scenes[key]

    @staticmethod
    def check_world(world: str | Path) -> None:
        """Raise as opening ``world`` would when it is neither a built-in world nor a file,
        without building or reading it: a face checks its world before it starts.

        Raises
        ------
        engine.scene.dsg.SceneGraphError
            For an unknown name (with a did-you-mean).
        FileNotFoundError
            For a path that names no file.
        """
        from engine.scene.worlds import open_scene, world_names

        if str(world) not in world_names() and not Path(world).is_file():
            open_scene(world)   # neither a world nor a file: it raises the error to give

    def describe_world(self, world: str | Path | None = None) -> Description:
        """What a scene graph holds (``engine.scene.query.Description``): layers, rooms, classes."""
        from engine.scene.query import describe

        return describe(self.scene(world))

    def export_world(self, world: str | Path, path: str | Path) -> Path:
        """Write a world or file as a spark-dsg file (JSON for ``.json``, else binary).

        Raises
        ------
        engine.scene.dsg.SceneGraphError
            When ``path`` is the file the scene graph was read from.
        """
        from engine.scene.dsg import save_scene_graph

        return save_scene_graph(self.scene(world).scene, path)

    def ask(self, query: Query, world: str | Path | None = None) -> Answer:
        """Answer a parsed question about a scene graph (``engine.scene.query.Answer``).

        Raises
        ------
        engine.scene.query.UnknownWordError
            For a word the scene does not know (a grammar.command.CommandError).
        """
        from engine.scene.query import answer

        return answer(self.scene(world), query)

    # ------------------------------------------------------------ missions

    def mission(self, command: MissionCommand, *, world: str | Path | None = None,
                domain: str | Path | None = None, vehicles: str | Path | None = None,
                out: str | Path | None = None, until: Stage | None = None,
                order: TourOrder | None = None, delta: float = 1.0, seed: int = 0,
                disturbances: tuple[str | Disturbance, ...] = (),
                on_step: Callable[[StepReport], None] | None = None,
                force: bool = False) -> MissionRun:
        """Run a mission through the stages of ``engine.mission`` up to ``until``.

        The domain is ``domain`` when given, else the session's (``load_domain``, ``define``),
        else the world's own; the fleet is ``vehicles`` or the world's vehicles file. Files go
        into ``out``, default a new folder under ``./runs/`` named for the mission. An infeasible
        plan is a result, not an exception. With ``until`` EXECUTION the mission is run in
        simulation with ``seed`` and ``disturbances`` (``noise:SIGMA``, ``push``, ``slow:F``,
        ``block:A/B``), ``on_step`` seeing each step's report as it happens; a ``block`` is
        checked against the scene before any stage runs. A folder groundplan did not write is
        refused unless ``force`` (``engine.files.open_folder``).

        Raises
        ------
        grammar.command.CommandError
            A command the domain or the scene cannot carry out (engine.grounding.verify's
            typed errors).
        engine.execution.simulation.DisturbanceError
            A disturbance the simulation does not know, or a ``block`` of a room or door the
            scene does not have (with a did-you-mean).
        grammar.errors.GroundplanError
            Bad domain, vehicles or scene-graph files; an output that would replace an input;
            a folder that holds files groundplan did not write.
        """
        from engine.mission import MissionSetup, run_mission
        from engine.motion.vehicles import load_vehicles
        from engine.scene.worlds import vehicles_path

        world = self.world if world is None else world
        domain_programs = (tuple(self.parse_rmpl([domain])) if domain is not None
                           else self._domain_programs())
        vehicles_file = Path(vehicles) if vehicles is not None else vehicles_path()
        fleet = load_vehicles(vehicles_file)
        scene = self.scene(world)
        folder = (Path(out) if out is not None else new_run_folder(
            Path("runs"), f"{command.action.text}-{command.target.text}"))
        inputs = tuple(Path(p.file) for p in domain_programs if Path(p.file).is_file())
        world_file = (Path(world),) if Path(world).is_file() else ()
        parsed = self._disturbances(disturbances)
        _check_doors(scene, parsed)
        setup = MissionSetup(
            command, domain_programs, scene, fleet, folder,
            inputs=(*inputs, vehicles_file, *world_file),
            order=order or TourOrder.SHORTEST, delta=delta, seed=seed,
            disturbances=parsed, on_step=on_step, force=force)
        self._executive = None
        self.last_setup = setup
        self.last_run = run_mission(setup, until or Stage.MODEL)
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
        from engine.mission import OUTPUT_FILES, STAGES

        run, setup = self._last_run(), self.last_setup
        ran = {Stage.PLAN: run.plan, Stage.MODEL: run.model, Stage.REGIONS: run.cover,
               Stage.TRAJECTORY: run.trajectory, Stage.EXECUTION: run.execution}
        record_folder(setup.out, FolderKind.RUN, OUTPUT_FILES)
        for stage, step in STAGES:
            if not run.feasible:
                break
            if ran[stage] is None:
                run = step(setup, run)
            if stage is until:
                break
        record_folder(setup.out, FolderKind.RUN, run.files)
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
        from engine.grounding.ground import vehicle_start
        from engine.grounding.space import configuration_space
        from engine.mission import safe_regions
        from engine.motion.vehicles import load_vehicles
        from engine.scene.worlds import vehicles_path

        vehicles_file = Path(vehicles) if vehicles is not None else vehicles_path()
        vehicle = load_vehicles(vehicles_file)[0]
        scene = self.scene(world).scene
        start, _ = vehicle_start(scene, vehicle)
        space = configuration_space(scene, vehicle)
        return safe_regions(scene, space, (float(start[0]), float(start[1])))

    def mission_model(self) -> ExecutiveModel:
        """The last mission's executive model.

        Raises
        ------
        SessionStateError
            No mission with a model yet.
        """
        run = self.last_run
        if run is None or run.model is None:
            raise SessionStateError("no executive model yet: give a feasible mission first, "
                                    f"such as {MISSION_EXAMPLE}")
        return run.model

    def mission_regions(self) -> SafeRegions:
        """The last mission's safe regions: its regions stage's when it ran that far, else those
        of its model's first vehicle from its start (computed, or read from the cache).

        Raises
        ------
        SessionStateError
            No mission yet, or one that stopped before its executive model.
        """
        from engine.mission import SafeRegions, safe_regions

        model = self.mission_model()
        run = self.last_run
        vehicle = model.vehicles[0]
        if run.cover is not None and model.region_graph is not None:
            return SafeRegions(vehicle.name, run.cover, model.region_graph)
        return safe_regions(self.last_setup.scene.scene,
                                    model.configuration_spaces[vehicle.name], model.start)

    # ------------------------------------------------------------ execution

    @staticmethod
    def _disturbances(items: tuple[str | Disturbance, ...]) -> tuple[Disturbance, ...]:
        if not items:
            return ()   # the simulation (and scipy) are not imported for a mission without any
        from engine.execution.simulation import parse_disturbance

        return tuple(parse_disturbance(item) if isinstance(item, str) else item for item in items)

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
        from engine.mission import prepare_execution, ready_for_execution

        run, setup = self.last_run, self.last_setup
        if run is None or setup is None or not run.feasible or run.model is None:
            raise ExecutionError("nothing to execute: run a mission to a feasible plan and its "
                                 "model first (mission ... --until model)")
        setup = dataclasses.replace(setup, seed=int(seed),
                                    disturbances=self._disturbances(disturbances))

        run = self.last_run = ready_for_execution(setup, run)
        if not run.feasible:
            why = (run.trajectory.message if run.trajectory is not None
                   and not run.trajectory.status.solved else
                   "a target has no safe region to stand in: "
                   + ", ".join(t.name for t in run.unsafe_targets))
            raise ExecutionError(f"nothing to execute: {why}")
        self.last_setup = setup
        self._executive = prepare_execution(setup, run)
        return self._executive.current()

    def _under_way(self) -> Executive:
        if self._executive is None:
            raise ExecutionError("no execution under way: start one with execute")
        return self._executive

    def execution_state(self) -> ExecutionState | None:
        """Where the execution under way stands (None when none has started)."""
        executive = self._executive
        if executive is None:
            return None
        not_run: tuple[str, ...] = ()
        if executive.status is not ExecutionStatus.RUNNING:
            dispatched = {event.id for event in executive.events}
            not_run = tuple(e.id for e in executive.view.events if e.id not in dispatched)
        return ExecutionState(executive.status, executive.time, not_run)

    def execution_record(self) -> Execution:
        """The record of the execution under way so far: its events, samples, routes planned.

        Raises
        ------
        ExecutionError
            When no execution is under way.
        """
        return self._under_way().execution()

    def step(self, n: int = 1) -> StepReport:
        """Run the execution to its next ``n`` event instants; what happened.

        Raises
        ------
        ExecutionError
            When no execution is under way.
        """
        report = self._under_way().step(n)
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
        execution = self._under_way().run()
        self._write_if_done()
        return execution

    def pause(self) -> ExecutionState:
        """Make a running ``run_execution`` stop after its current step; where it stands.

        Raises
        ------
        ExecutionError
            When no execution is under way.
        """
        executive = self._under_way()
        executive.pause()
        return ExecutionState(executive.status, executive.time)

    def resume(self) -> Execution:
        """Clear a pause and run the execution on to its end."""
        execution = self._under_way().resume()
        self._write_if_done()
        return execution

    def abort(self) -> StepReport:
        """Stop the vehicle safely and end the execution as failed."""
        report = self._under_way().abort()
        self._write_if_done()
        return report

    def _write_if_done(self) -> None:
        from engine.mission import write_execution_files

        executive = self._under_way()
        if executive.status is ExecutionStatus.RUNNING:
            return
        self.last_run = write_execution_files(self.last_setup, self.last_run,
                                              executive.execution())

    # ------------------------------------------------------------ for the console's commands

    def domain(self) -> Domain:
        """The domain missions use now: the session's files and definitions, else the world's."""
        from engine.planning.domain import build_domain

        return build_domain(list(self._domain_programs()))

    def verify(self, command: MissionCommand) -> VerifiedMission:
        """Algorithm 1 alone: check a mission command against the session's domain.

        Raises
        ------
        engine.grounding.verify.MissionError
            A command the domain cannot carry out (a grammar.command.CommandError).
        """
        from engine.grounding.verify import verify

        return verify(command, self.domain())

    @staticmethod
    def read_vehicles(path: str | Path) -> tuple[Vehicle, ...]:
        """Read a vehicles file (``engine.motion.vehicles``), to check it before missions use it.

        Raises
        ------
        engine.motion.vehicles.VehiclesError
            For a file that is not a usable vehicles file.
        """
        from engine.motion.vehicles import load_vehicles

        return load_vehicles(path)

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

    def export(self, folder: str | Path, *, within: Sequence[Path] | None = None) -> Export:
        """Copy the files of the last mission into ``folder`` (atomic writes), with the
        manifest that makes it an export folder.

        ``folder`` may be new, empty or an earlier export (whose files it replaces); a relative
        one is taken from the current folder, and one outside it is written all the same,
        which the result says, unless ``within`` names the only folders it may be in (a
        replayed session's).

        Raises
        ------
        SessionStateError
            When no mission has run yet.
        engine.files.OverwriteError
            When a copy would replace one of the mission's inputs or its own source;
            ``engine.files.FolderError`` for an existing folder that is not an earlier export.
        engine.files.TargetError
            For a folder outside ``within``.
        """
        from engine.mission import OUTPUT_FILES

        run = self._last_run()
        target = check_target(folder, within=within)
        names = tuple(Path(path).name for path in run.files.values())
        refuse_inputs([target.path / name for name in names],
                      [*run.files.values(), *self._input_files()])
        earlier = open_folder(target.path, FolderKind.EXPORT, OUTPUT_FILES)
        written = tuple(write_atomic(target.path / Path(path).name, Path(path).read_bytes())
                        for path in run.files.values())
        record_folder(target.path, FolderKind.EXPORT, names)
        return Export(target.path, written, earlier is not None, target.outside)

    def reset(self) -> None:
        """Forget the last mission, its execution and the RMPL typed in; loaded scenes stay
        (they are caches)."""
        self.last_run = None
        self.last_setup = None
        self._executive = None
        self.domain_programs = ()

    @staticmethod
    def write_text(path: str | Path, text: str) -> Path:
        """Write a text file atomically (``engine.files``), such as a rewritten transcript."""
        return write_atomic(Path(path), text.encode("utf-8"))

    def _last_run(self) -> MissionRun:
        if self.last_run is None:
            raise SessionStateError(f"no mission yet: give one first, such as {MISSION_EXAMPLE}")
        return self.last_run

    def _input_files(self) -> list[Path]:
        return [Path(p.file) for p in self.domain_programs if Path(p.file).is_file()]


class SessionStateError(GroundplanError, RuntimeError):
    """A command that needs something the session does not have yet (a mission, a plan)."""


def _check_doors(scene: SceneIndex, disturbances: tuple[Disturbance, ...]) -> None:
    """Each ``block``'s rooms and door in the scene, checked as the mission is (the
    execution would find them only once it started)."""
    from engine.execution.simulation import DisturbanceError, DisturbanceKind, door_blocker
    from engine.scene.dsg import Layer

    rooms = sorted(node.name for node in scene.scene.layer(Layer.ROOMS))
    for disturbance in disturbances:
        if disturbance.kind is not DisturbanceKind.BLOCK:
            continue
        for name in disturbance.rooms:
            if name not in rooms:
                close = did_you_mean(name, rooms)
                raise DisturbanceError(
                    f"{disturbance}: no room {name!r} in this scene graph"
                    + (f" (did you mean {close!r}?)" if close else "")
                    + f"; rooms are {', '.join(rooms)}")
        door_blocker(scene.scene, *disturbance.rooms)

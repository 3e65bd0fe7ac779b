"""One operator's working state: the console's only door into the engine.

Every console command, from the command line or a face, is one method here; each returns typed
values and raises GroundplanError subclasses on bad input. Nothing here prints or formats text.
"""

from __future__ import annotations

import datetime
import enum
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from grammar import ast
from grammar.emit import emit
from grammar.parse import parse_file

if TYPE_CHECKING:
    from grammar.command import MissionCommand
    from engine.executive_model import ExecutiveModel
    from engine.translate import PlannerProblem, TourOrder, VerifiedMission
    from engine.vehicles import Vehicle   # the scene-graph modules load on first use, keeping start-up quick
    from engine.networks import NetworkReport
    from engine.qsp import PlanResult
    from engine.query import Answer, Description, SceneIndex

__all__ = ["Session", "Stage", "MissionRun"]


class Stage(enum.Enum):
    """How far `mission` goes: to the plan, or on to the executive's model."""

    PLAN = "plan"
    MODEL = "model"


@dataclass(frozen=True)
class MissionRun:
    """What one mission produced: each stage's result and the files written (name -> path)."""

    command: MissionCommand
    verified: VerifiedMission
    problem: PlannerProblem
    plan: PlanResult
    model: ExecutiveModel | None
    vehicles: tuple[Vehicle, ...]
    out: Path
    files: dict[str, Path] = field(default_factory=dict)


class Session:
    """The RMPL programs an operator has loaded, in the order they were loaded."""

    def __init__(self) -> None:
        self.programs: list[ast.Program] = []
        self.scenes: dict[str, SceneIndex] = {}   # world name or file -> its indexed scene

    def load_rmpl(self, paths: list[str | Path]) -> list[ast.Program]:
        """Parse RMPL files and keep them; a syntax error in any file loads none of them.

        Raises
        ------
        grammar.errors.RMPLSyntaxError
            For the first file that does not parse.
        OSError
            For a file that cannot be read.
        """
        programs = [parse_file(path) for path in paths]
        self.programs.extend(programs)
        return programs

    @staticmethod
    def canonical_text(program: ast.Program) -> str:
        """The program as canonical RMPL text."""
        return emit(program)

    def scene(self, world: str | Path = "office") -> SceneIndex:
        """The scene graph of a built-in world or a spark-dsg file, indexed for questions.

        Loaded once per session (built worlds come from the on-disk cache when it is current).
        Returns an ``engine.query.SceneIndex``; ``.scene`` is the SceneGraph.

        Raises
        ------
        engine.dsg.SceneGraphError
            For an unknown world (with a did-you-mean) or a file that cannot be used.
        """
        from engine.query import SceneIndex
        from engine.worlds import open_scene

        key = str(world)
        if key not in self.scenes:
            self.scenes[key] = SceneIndex(open_scene(world))
        return self.scenes[key]

    def describe_world(self, world: str | Path = "office") -> Description:
        """What a scene graph holds (``engine.query.Description``): layers, rooms, classes."""
        from engine.query import describe

        return describe(self.scene(world))

    def export_world(self, world: str | Path, path: str | Path) -> Path:
        """Write a world or file as a spark-dsg file (JSON for ``.json``, else binary).

        Raises
        ------
        engine.dsg.SceneGraphError
            When ``path`` is the file the scene graph was read from.
        """
        from engine.dsg import save_scene_graph

        return save_scene_graph(self.scene(world).scene, path)

    def ask(self, text: str, world: str | Path = "office") -> Answer:
        """Answer a question about a scene graph (``engine.query.Answer``).

        Raises
        ------
        grammar.command.CommandError
            For a sentence the grammar does not accept or a word the scene does not know.
        """
        from engine.query import ask

        return ask(self.scene(world), text)

    def plan(self, paths: list[str | Path], program: str = "main") -> PlanResult:
        """Plan ``program`` of RMPL files taken together (``engine.qsp.PlanResult``).

        Domain, initial state and the program may be split across the files. An infeasible
        mission is a result (status INFEASIBLE with its Conflict), not an exception.

        Raises
        ------
        grammar.errors.RMPLSyntaxError
            For a file that does not parse.
        engine.domain.DomainError
            For RMPL that parses but that the planner cannot use (each problem at file:line).
        """
        from engine.domain import build_domain
        from engine.planner import plan
        from engine.tpn import expand

        programs = self.load_rmpl(paths)
        return plan(expand(build_domain(programs), program))

    def check_network(self, path: str | Path) -> NetworkReport:
        """Consistency and controllability of a temporal-network file (``engine.networks``).

        Raises
        ------
        engine.networks.NetworkFormatError
            For a file that is not MERS TPN XML, CCTP XML or HEATlab STNU JSON.
        """
        from engine.networks import analyse, read_network

        return analyse(read_network(path))

    def mission(self, text: str, *, world: str | Path = "office", domain: str | Path | None = None,
                vehicles: str | Path | None = None, out: str | Path | None = None,
                until: Stage = Stage.MODEL, order: TourOrder | None = None,
                delta: float = 0.5) -> MissionRun:
        """Run a mission through verification, grounding, planning and the executive model.

        Writes ``initial-state.rmpl``, ``main.rmpl`` and ``qsp.json`` into ``out`` (default a new
        folder under ``./runs/``), then ``executive-model.yaml`` and ``map.png`` when the plan
        is feasible and ``until`` is MODEL. The planner reads the written RMPL, so a conflict
        names lines of ``main.rmpl``. An infeasible plan is a result, not an exception.

        Raises
        ------
        grammar.command.CommandError
            A malformed command, or one the domain or the scene cannot carry out
            (engine.translate's typed errors).
        grammar.errors.GroundplanError
            Bad domain, vehicles or scene-graph files; an output that would replace an input.
        """
        from grammar.command import parse_mission
        from engine.domain import build_domain
        from engine.executive_model import write_map, write_model
        from engine.files import refuse_inputs, write_atomic
        from engine.planner import plan
        from engine.tpn import expand
        from engine.translate import (TourOrder, executive_domain, planner_domain,
                                      problem_comments, verify)
        from engine.vehicles import load_vehicles
        from engine.worlds import domain_path, vehicles_path

        command = parse_mission(text)
        domain_file = Path(domain) if domain is not None else domain_path()
        vehicles_file = Path(vehicles) if vehicles is not None else vehicles_path()
        (domain_program,) = self.load_rmpl([domain_file])
        prior = build_domain([domain_program])
        verified = verify(command, prior)
        index = self.scene(world)
        fleet = load_vehicles(vehicles_file)
        problem = planner_domain(verified, index, prior, fleet[0],
                                 order=order or TourOrder.SHORTEST)

        folder = Path(out) if out is not None else _new_run_folder(command)
        names = ("initial-state.rmpl", "main.rmpl", "qsp.json", "executive-model.yaml", "map.png")
        world_file = Path(world) if Path(world).is_file() else None
        refuse_inputs([folder / n for n in names], [domain_file, vehicles_file, world_file])
        files: dict[str, Path] = {}
        state_comment, main_comment = problem_comments(problem, fleet[0])
        for name, comment, form in (("initial-state.rmpl", state_comment, problem.initial_state),
                                    ("main.rmpl", main_comment, problem.main)):
            files[name] = write_atomic(folder / name, (comment + "\n" + emit(
                ast.Program((form,)))).encode())
        generated = self.load_rmpl([files["initial-state.rmpl"], files["main.rmpl"]])
        result = plan(expand(build_domain([domain_program, *generated])))
        files["qsp.json"] = write_atomic(folder / "qsp.json",
                                         (json.dumps(result.to_json(), indent=2) + "\n").encode())
        model = None
        if until is Stage.MODEL and result.qsp is not None:
            model = executive_domain(verified, index, fleet, problem, delta=delta)
            files["executive-model.yaml"] = write_model(model, folder / "executive-model.yaml")
            files["map.png"] = write_map(model, folder / "map.png", command.source)
        return MissionRun(command, verified, problem, result, model, fleet, folder, files)


def _new_run_folder(command: MissionCommand) -> Path:
    """A folder under ./runs/ that did not exist before, named for the mission and the time."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path("runs") / f"{stamp}-{command.action.text}-{command.target.text}".replace(" ", "-")
    folder, n = base, 1
    while folder.exists():
        n += 1
        folder = base.with_name(f"{base.name}-{n}")
    return folder

"""One operator's working state: the console's only door into the engine.

Every console command, from the command line or a face, is one method here; each returns typed
values and raises GroundplanError subclasses on bad input. Nothing here prints or formats text.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from grammar import ast
from grammar.emit import emit
from grammar.parse import parse_file

if TYPE_CHECKING:   # the scene-graph modules load on first use, keeping start-up quick
    from engine.networks import NetworkReport
    from engine.qsp import PlanResult
    from engine.query import Answer, Description, SceneIndex

__all__ = ["Session"]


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

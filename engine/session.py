"""One operator's working state: the console's only door into the engine.

Every console command, from the command line or a face, is one method here; each returns typed
values and raises GroundplanError subclasses on bad input. Nothing here prints or formats text.
"""

from __future__ import annotations

from pathlib import Path

from grammar import ast
from grammar.emit import emit
from grammar.parse import parse_file

__all__ = ["Session"]


class Session:
    """The RMPL programs an operator has loaded, in the order they were loaded."""

    def __init__(self) -> None:
        self.programs: list[ast.Program] = []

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

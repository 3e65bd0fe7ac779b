"""The `groundplan` command: parse the command line, call the Session, render, set the exit code.

Exit codes (DESIGN.md): 0 ok, 1 infeasible, 2 bad input, 3 internal error (traceback written to a
file, one line on stderr). JSON output is one document on stdout. No reasoning happens here.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
import tempfile
import traceback
from collections.abc import Sequence
from typing import TextIO

from grammar import ast
from grammar.errors import GroundplanError

__all__ = ["main", "EXIT_OK", "EXIT_INFEASIBLE", "EXIT_BAD_INPUT", "EXIT_INTERNAL"]

EXIT_OK = 0
EXIT_INFEASIBLE = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error exits with our bad-input code and a hint to --help."""

    def error(self, message: str):
        self.print_usage(sys.stderr)
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n"
                                  f"try '{self.prog} --help'\n")


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="groundplan",
                     description="Semantically grounded planning and execution.")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                     parser_class=_Parser)

    parse = commands.add_parser("parse", help="parse RMPL files and summarise them")
    parse.add_argument("files", nargs="+", metavar="FILE")
    shape = parse.add_mutually_exclusive_group()
    shape.add_argument("--json", action="store_true", help="print the AST as one JSON document")
    shape.add_argument("--emit", action="store_true", help="print the canonical RMPL text")
    parse.set_defaults(handler=_parse)

    bench = commands.add_parser("bench", help="run the benchmarks and print their table")
    bench.add_argument("names", nargs="*", metavar="NAME")
    bench.add_argument("--json", action="store_true", help="print the results as JSON")
    bench.add_argument("--repeat", type=int, default=None, metavar="N",
                       help="runs per benchmark (default: each benchmark's own)")
    bench.add_argument("--list", action="store_true", help="list the benchmark names")
    bench.set_defaults(handler=_bench)
    return parser


def summary(name: str, program: ast.Program) -> str:
    """One line on what a file holds.

    >>> from grammar.parse import parse
    >>> print(summary("a.rmpl", parse("(defclass r () ()) (define-control-program main () (f))")))
    a.rmpl: 1 class, 1 control program (0 primitive), 0 initial states, main
    """
    def count(n: int, word: str, plural: str | None = None) -> str:
        return f"{n} {word if n == 1 else plural or word + 's'}"

    programs = program.control_programs
    primitives = sum(p.is_primitive for p in programs)
    parts = [
        count(len(program.classes), "class", "classes"),
        f"{count(len(programs), 'control program')} ({primitives} primitive)",
        count(len(program.initial_states), "initial state"),
    ]
    if any(p.name == "main" for p in programs):
        parts.append("main")
    return f"{name}: " + ", ".join(parts)


def _parse(args: argparse.Namespace, session, out: TextIO) -> int:
    programs = session.load_rmpl(args.files)
    if args.json:
        document = [{"file": name, "ast": ast.to_data(program)}
                    for name, program in zip(args.files, programs)]
        json.dump(document, out, indent=2)
        out.write("\n")
    elif args.emit:
        out.write("\n".join(session.canonical_text(p) for p in programs))
    else:
        for name, program in zip(args.files, programs):
            out.write(summary(os.path.basename(name), program) + "\n")
    return EXIT_OK


def _bench(args: argparse.Namespace, session, out: TextIO) -> int:
    from bench import harness

    if args.list:
        out.write("\n".join(harness.registered()) + "\n")
        return EXIT_OK
    try:
        results = harness.run(args.names, repeat=args.repeat)
    except KeyError as error:
        print(f"groundplan bench: {error.args[0]}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.json:
        json.dump([r.to_json() for r in results], out, indent=2)
        out.write("\n")
        return EXIT_OK
    rows = [("name", "size", "median", "baseline", "baseline median", "ratio")]
    for r in results:
        rows.append((
            r.name, r.size, f"{r.median_s * 1000:.1f} ms", r.baseline or "-",
            "-" if r.baseline_median_s is None else f"{r.baseline_median_s * 1000:.1f} ms",
            "-" if r.ratio is None else f"{r.ratio:.1f}x",
        ))
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    for row in rows:
        out.write("  ".join(cell.ljust(width) for cell, width in zip(row, widths)).rstrip() + "\n")
    return EXIT_OK


def _internal_error(error: BaseException) -> int:
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    fd, path = tempfile.mkstemp(prefix=f"groundplan-crash-{stamp}-", suffix=".txt")
    with os.fdopen(fd, "w") as handle:
        traceback.print_exception(error, file=handle)
    print(f"groundplan: internal error: {type(error).__name__}: {error} "
          f"(traceback written to {path})", file=sys.stderr)
    return EXIT_INTERNAL


def main(argv: Sequence[str] | None = None, out: TextIO | None = None) -> int:
    """Run one command; returns the exit code (the console script exits with it)."""
    from engine.session import Session

    out = out or sys.stdout
    try:
        args = _build_parser().parse_args(argv)
    except SystemExit as exit_:
        return int(exit_.code or 0)
    try:
        return args.handler(args, Session(), out)
    except GroundplanError as error:
        print(error, file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as error:
        print(f"groundplan: {error.strerror or error}: {error.filename or ''}".rstrip(": "),
              file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130
    except Exception as error:  # the boundary: any bug becomes exit 3 with its traceback saved
        return _internal_error(error)


if __name__ == "__main__":
    sys.exit(main())

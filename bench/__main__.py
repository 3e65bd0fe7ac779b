"""`python -m bench` (and `groundplan bench`, which runs it): the benchmarks' own command line.

It parses NAMES, --json, --repeat N and --list, runs the chosen cases through bench.harness and
writes each row the moment it is done (text, or one JSON line per row), so that a long run shows
its progress and a crash late in it loses nothing printed before. Exit codes: 0 every row ran,
1 a row failed (its error is on its line), 2 a bad command line.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import TextIO

from bench import harness
from bench.harness import Failure
from bench.report import Table, json_line

__all__ = ["main", "EXIT_OK", "EXIT_FAILED", "EXIT_BAD_INPUT"]

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number of runs, 1 or more")
    return value


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="groundplan bench", allow_abbrev=False,
        description="Run the benchmarks: each case's median time beside its baseline's, one row "
                    "per case as it finishes. A case that fails prints its error on its row and "
                    "the others still run (the exit code is then 1). Also `python -m bench`.")
    parser.add_argument("names", nargs="*", metavar="NAME",
                        help="the benchmarks to run (default: all; --list names them)")
    parser.add_argument("--json", action="store_true",
                        help="one JSON object per line (JSON Lines) instead of the table")
    parser.add_argument("--repeat", type=_positive, default=None, metavar="N",
                        help="runs per benchmark (default: each benchmark's own)")
    parser.add_argument("--list", action="store_true",
                        help="list the benchmark names (a JSON list under --json)")
    return parser


def main(argv: Sequence[str] | None = None, out: TextIO | None = None) -> int:
    """Run the command line ``argv``; returns the exit code."""
    out = out or sys.stdout
    args = _parser().parse_args(argv)
    if args.list:
        names = harness.registered()
        out.write(json.dumps(names) + "\n" if args.json else "".join(n + "\n" for n in names))
        return EXIT_OK
    try:
        chosen = harness.select(args.names)
    except KeyError as error:
        message = f"groundplan bench: {error.args[0]}"
        print(message, file=sys.stderr)
        if args.json:
            # the shape of every groundplan command's error under --json (docs/formats.md)
            out.write(json.dumps({"error": {
                "kind": "UsageError", "message": message, "file": None, "line": None,
                "column": None, "hint": "groundplan bench --list names them"}}) + "\n")
        return EXIT_BAD_INPUT
    table = Table(chosen)
    if not args.json:
        out.write(table.header())
        out.flush()
    failed = False
    for row in harness.run(chosen, repeat=args.repeat):
        failed |= isinstance(row, Failure)
        out.write(json_line(row) if args.json else table.row(row))
        out.flush()
    return EXIT_FAILED if failed else EXIT_OK


if __name__ == "__main__":
    sys.exit(main())

"""The `groundplan` command: parse the command line, call the Session, render, set the exit code.

Exit codes (DESIGN.md): 0 ok, 1 infeasible, 2 bad input, 3 internal error (traceback written to a
file, one line on stderr). JSON output is one document on stdout: the result's ``to_json()``.
Text comes from console.render; no reasoning happens here.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import tempfile
import threading
import traceback
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, TextIO

from console import render
from grammar import ast
from grammar.command import parse_mission, parse_query
from grammar.symbols import MISSION_EXAMPLE
from grammar.errors import GroundplanError

if TYPE_CHECKING:
    from console.progress import ProgressLine
    from engine.session import Session, StepReport

__all__ = ["main", "error_document", "UsageError", "EXIT_OK", "EXIT_INFEASIBLE",
           "EXIT_BAD_INPUT", "EXIT_INTERNAL"]

EXIT_OK = 0
EXIT_INFEASIBLE = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3


class UsageError(GroundplanError):
    """A command line that does not say what to do (exit 2, like any bad input)."""

    def __init__(self, message: str, hint: str = "") -> None:
        self.message, self.hint = message, hint
        super().__init__(message + (f"\n{hint}" if hint else ""))


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is a UsageError: exit 2, and under --json a JSON error; and
    no abbreviations, so that ``--js`` is an error rather than ``--json`` (or another option)."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs["allow_abbrev"] = False
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        self.print_usage(sys.stderr)
        raise UsageError(f"{self.prog}: error: {message}", f"try '{self.prog} --help'")


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="groundplan",
                     description="Semantically grounded planning and execution.")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    _add_console_commands(commands)

    parse = commands.add_parser("parse", help="parse RMPL files and summarise them")
    parse.add_argument("files", nargs="+", metavar="FILE")
    shape = parse.add_mutually_exclusive_group()
    shape.add_argument("--json", action="store_true", help="print the AST as one JSON document")
    shape.add_argument("--emit", action="store_true", help="print the canonical RMPL text")
    parse.set_defaults(handler=_parse)

    # bench is a face above this one with its own command line (python -m bench): its arguments,
    # --help included, pass through untouched, which a prefix no argument starts with ensures.
    bench = commands.add_parser("bench", add_help=False, prefix_chars="+",
                                help="run the benchmarks, one row each as it finishes "
                                     "(groundplan bench --help says more)")
    bench.add_argument("arguments", nargs="*", metavar="ARGS")
    bench.set_defaults(handler=_bench)

    plan = commands.add_parser("plan", help="plan the main program of RMPL files (QSP or conflict)")
    plan.add_argument("files", nargs="+", metavar="FILE")
    plan.add_argument("--program", default="main", metavar="NAME",
                      help="the control program to plan (default: main)")
    plan.add_argument("--controllability", choices=["consistent", "strong", "dynamic"],
                      default="dynamic",
                      help="what a plan with contingent durations must be (default: dynamic)")
    plan.add_argument("--json", action="store_true", help="print the QSP or conflict as JSON")
    plan.set_defaults(handler=_plan)

    network = commands.add_parser("network", help="consistency and controllability of a "
                                  "TPN/CCTP/STNU file")
    network.add_argument("file", metavar="FILE")
    network.add_argument("--json", action="store_true", help="print the verdicts as JSON")
    network.set_defaults(handler=_network)

    world = commands.add_parser(
        "world", help="what a scene graph holds; 'world export NAME FILE' writes spark-dsg",
        usage="groundplan world [NAME|FILE | --world NAME|FILE] [--json]\n"
              "       groundplan world export NAME FILE")
    world.add_argument("target", nargs="*", metavar="NAME|FILE",
                       help="a built-in world (default office) or a spark-dsg file")
    world.add_argument("--world", dest="world_option", metavar="NAME|FILE",
                       help="the same as NAME|FILE, as query and mission take it")
    world.add_argument("--json", action="store_true", help="print one JSON document")
    world.set_defaults(handler=_world)

    query = commands.add_parser("query", help="ask a scene graph a question")
    query.add_argument("text", metavar="TEXT", help='e.g. "plants in hallways?"')
    _world_option(query)
    query.add_argument("--json", action="store_true", help="print one JSON document")
    query.set_defaults(handler=_query)

    regions = commands.add_parser("regions", help="the IRIS safe regions of a world for the "
                                  "first vehicle, and their graph")
    _world_option(regions)
    regions.add_argument("--vehicles", metavar="FILE",
                         help="the vehicles file (default: the office's)")
    regions.add_argument("--json", action="store_true", help="print one JSON document")
    regions.set_defaults(handler=_regions)

    mission = commands.add_parser("mission", help="the whole pipeline for a one-line mission")
    mission.add_argument("command", metavar="COMMAND",
                         help=f"e.g. '{MISSION_EXAMPLE}'")
    _world_option(mission)
    mission.add_argument("--domain", metavar="FILE", help="the RMPL domain (default: the office's)")
    mission.add_argument("--vehicles", metavar="FILE",
                         help="the vehicles file (default: the office's)")
    mission.add_argument("--out", metavar="DIR",
                         help="where to write (default: a new ./runs/ folder); a folder that "
                              "is not empty must be an earlier run's")
    mission.add_argument("--force", action="store_true",
                         help="write into --out even when groundplan did not write it, "
                              "replacing the files a run writes")
    mission.add_argument("--until", choices=["plan", "model", "regions", "trajectory",
                                             "execution"],
                         default="execution",
                         help="stop after the plan, the executive model, its safe regions or the "
                              "trajectory, or run the mission in simulation (default)")
    mission.add_argument("--seed", type=int, default=0, metavar="N",
                         help="seeds the simulation's random draws (default 0)")
    mission.add_argument("--disturbance", action="append", default=[], metavar="D",
                         help="noise:SIGMA, push, slow:F or block:A/B (repeatable)")
    mission.add_argument("--order", choices=["shortest", "as-found"], default="shortest",
                         help="the order of the targets in main (default: the shortest tour)")
    mission.add_argument("--delta", type=_metres, default=1.0, metavar="M",
                         help="how far interest regions reach beyond a target, in metres "
                              "(default 1.0; more than 0)")
    mission.add_argument("--json", action="store_true", help="print one JSON document")
    mission.set_defaults(handler=_mission)
    return parser


# ---------------------------------------------------------------- the interactive faces
# No command opens the TUI; `repl`, `serve` and `replay` are the console's other faces
# (console/repl.py, console/serve.py, console/replay.py). Their modules are imported only when
# used: `groundplan parse` stays light.

def _add_console_commands(commands) -> None:
    repl = commands.add_parser("repl", help="the interactive console in the terminal (REPL)")
    _world_option(repl)
    repl.set_defaults(handler=_repl)
    tui = commands.add_parser("tui", help="the full-screen console (what no command opens)")
    _world_option(tui)
    tui.set_defaults(handler=_tui)
    serve = commands.add_parser("serve", help="the full-screen console in a web browser "
                                "(textual-serve), on 127.0.0.1 unless --host says otherwise")
    _world_option(serve)
    serve.add_argument("--host", default="127.0.0.1", metavar="H",
                       help="the address to listen on (default 127.0.0.1, this machine only; "
                            "0.0.0.0 for every interface)")
    serve.add_argument("--port", type=_port, default=8000, metavar="P",
                       help="the port to listen on (default 8000)")
    serve.add_argument("--public-url", metavar="URL",
                       help="the address browsers open it by, when not http://H:P (a host "
                            "bound to 0.0.0.0, a proxy)")
    serve.set_defaults(handler=_serve)
    replay = commands.add_parser("replay", help="run a .session transcript; --check compares")
    replay.add_argument("file", metavar="FILE")
    mode = replay.add_mutually_exclusive_group()
    mode.add_argument("--check", action="store_true",
                      help="exit 1 with a unified diff at the first output that differs")
    mode.add_argument("--update", action="store_true",
                      help="rewrite the file's expected output with what the commands print")
    replay.add_argument("--allow", action="append", default=[], metavar="DIR",
                        help="a folder besides the session's that its source and export may use")
    replay.set_defaults(handler=_replay)


def _repl(args: argparse.Namespace, out: TextIO) -> int:
    from console import repl

    _session().check_world(args.world)   # at once, not after the first command (or none)
    return repl.main(world=args.world)


def _tui(args: argparse.Namespace, out: TextIO) -> int:
    from console import tui

    return tui.main(world=args.world)


def _serve(args: argparse.Namespace, out: TextIO) -> int:
    from console import serve

    _session().check_world(args.world)   # at once, not in every browser tab
    return serve.serve(args.world, host=args.host, port=args.port, url=args.public_url)


def _port(text: str) -> int:
    if not text.isdigit() or not 1 <= int(text) <= 65535:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number (1 to 65535)")
    return int(text)


def _replay(args: argparse.Namespace, out: TextIO) -> int:
    from console import replay

    return replay.run_file(args.file, out, check=args.check, update=args.update,
                           allow=tuple(args.allow))


def _metres(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of metres") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{text} must be a finite number of metres, more than 0")
    return value


def _world_option(command: argparse.ArgumentParser) -> None:
    command.add_argument("--world", default="office", metavar="NAME|FILE",
                         help="a built-in world (default office) or a spark-dsg file")


def _write_json(document: object, out: TextIO) -> None:
    json.dump(document, out, indent=2)
    out.write("\n")


def _session() -> Session:
    """A new Session; the engine is imported here, by the commands that use it."""
    from engine.session import Session

    return Session()


def _working(label: str) -> ProgressLine:
    """The progress line of long work on stderr, drawn only when stderr is a terminal."""
    from console.progress import ProgressLine

    return ProgressLine(sys.stderr, f"groundplan {label}")


def _show(result, args: argparse.Namespace, out: TextIO, text: Callable[[], str]) -> None:
    """The result as its JSON document under --json, else as the text ``text`` renders."""
    if args.json:
        _write_json(result.to_json(), out)
    else:
        out.write(text())


def _parse(args: argparse.Namespace, out: TextIO) -> int:
    from grammar.emit import EmitError, emit
    from grammar.parse import parse_file

    programs = [parse_file(path) for path in args.files]   # RMPL alone: no engine
    if args.json:
        _write_json([{"file": name, "ast": ast.to_data(program)}
                     for name, program in zip(args.files, programs)], out)
    elif args.emit:
        texts = []
        for name, program in zip(args.files, programs):
            try:
                texts.append(emit(program))
            except EmitError as error:
                raise UsageError(f"{name}: error: it parses, but RMPL text cannot hold it as it "
                                 f"is: {error}") from None
        out.write("\n".join(texts))
    else:
        for name, program in zip(args.files, programs):
            out.write(render.summary(render.ProgramSummary.of(os.path.basename(name), program)))
    return EXIT_OK


def _bench(args: argparse.Namespace, out: TextIO) -> int:
    """`python -m bench ARGS` in its own process, its lines relayed as they come, its exit code."""
    command = [sys.executable, "-m", "bench", *args.arguments]
    with subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                          bufsize=1) as process:
        errors = threading.Thread(target=_relay, args=(process.stderr, sys.stderr), daemon=True)
        errors.start()
        _relay(process.stdout, out)
        errors.join()
    return process.returncode


def _relay(source: TextIO, target: TextIO) -> None:
    for line in source:
        target.write(line)
        target.flush()


def _plan(args: argparse.Namespace, out: TextIO) -> int:
    from engine.session import Control, PlanStatus

    with _working("plan"):
        result = _session().plan(args.files, args.program,
                                 controllability=Control(args.controllability))
    if args.json:
        _write_json(result.to_json(), out)
    else:
        out.write(render.plan_result(result, args.program))
    return EXIT_OK if result.status is PlanStatus.OK else EXIT_INFEASIBLE


def _network(args: argparse.Namespace, out: TextIO) -> int:
    report = _session().check_network(args.file)
    _show(report, args, out, lambda: render.network_report(report))
    return EXIT_OK


def _world(args: argparse.Namespace, out: TextIO) -> int:
    target, session = args.target, _session()
    if target[:1] == ["export"]:
        if len(target) != 3 or args.json:
            raise UsageError("groundplan world: usage: groundplan world export NAME FILE")
        path = session.export_world(target[1], target[2])
        out.write(f"wrote {path}\n")
        return EXIT_OK
    if args.world_option is not None:
        target = [*target, args.world_option]
    if len(target) > 1:
        raise UsageError("groundplan world: give one world name or file (or: world export NAME "
                         "FILE)")
    name = target[0] if target else "office"
    with _working("world"):
        described = session.describe_world(name)
    _show(described, args, out, lambda: render.description(described, name))
    return EXIT_OK


def _query(args: argparse.Namespace, out: TextIO) -> int:
    with _working("query"):
        found = _session().ask(parse_query(args.text), args.world)
    if args.json:   # the sentence first, as the document always had it
        _write_json({"answer": render.answer_sentence(found), **found.to_json()}, out)
    else:
        out.write(render.answer(found))
    return EXIT_OK


def _regions(args: argparse.Namespace, out: TextIO) -> int:
    with _working("regions"):
        found = _session().regions(args.world, args.vehicles)
    _show(found, args, out, lambda: render.region_cover(found))
    return EXIT_OK


def _mission(args: argparse.Namespace, out: TextIO) -> int:
    if args.out is not None and not args.out.strip():
        raise UsageError("groundplan mission: --out is empty text",
                         "name a folder, or leave --out out for a new one under ./runs/")
    from engine.session import Stage, TourOrder

    command = parse_mission(args.command)
    with _working("mission") as line:
        progress = None if args.json else _Progress(out, line)
        run = _session().mission(command, world=args.world, domain=args.domain,
                                 vehicles=args.vehicles, out=args.out, until=Stage(args.until),
                                 order=TourOrder(args.order), delta=args.delta, seed=args.seed,
                                 disturbances=tuple(args.disturbance),
                                 on_step=None if progress is None else progress.show,
                                 force=args.force)
    if args.json:
        _write_json(run.to_json(), out)
    else:
        if progress is not None:
            progress.close()
        out.write(render.mission_run(run))
        if run.execution is not None:
            out.write(render.execution_summary(run.execution))
    if not run.feasible or (run.execution is not None and not run.execution.succeeded):
        return EXIT_INFEASIBLE
    return EXIT_OK


class _Progress:
    """Each dispatched event as it happens: plain lines when piped; on a terminal, with a bar
    of the events dispatched so far rewritten under them. The stages' progress line (``line``,
    on stderr) gives way to them at the first event."""

    def __init__(self, out: TextIO, line: ProgressLine) -> None:
        self.out, self.line = out, line
        self.terminal = hasattr(out, "isatty") and out.isatty()
        self.events = 0
        self.bar = False

    def show(self, report: StepReport) -> None:
        from engine.session import ExecutionStatus

        self.line.stop()
        text = render.execution_step(report)
        self.events += len(report.events)
        if self.terminal and self.bar:
            self.out.write("\r\x1b[K")
        self.out.write(text)
        if self.terminal and report.status is ExecutionStatus.RUNNING:
            total = self.events + report.remaining
            filled = 30 * self.events // max(total, 1)
            self.out.write(f"[{'#' * filled}{'.' * (30 - filled)}] {self.events}/{total} events, "
                           f"t = {report.time:.1f} s")
            self.bar = True
        else:
            self.bar = False
        self.out.flush()

    def close(self) -> None:
        if self.terminal and self.bar:
            self.out.write("\r\x1b[K")
            self.bar = False


def _internal_error(error: BaseException) -> tuple[str, str]:
    """Save the traceback to a file; the one line to print, and the file."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    fd, path = tempfile.mkstemp(prefix=f"groundplan-crash-{stamp}-", suffix=".txt")
    with os.fdopen(fd, "w") as handle:
        traceback.print_exception(error, file=handle)
    return (f"groundplan: internal error: {type(error).__name__}: {error} "
            f"(traceback written to {path})", path)


def error_document(error: BaseException, kind: str | None = None) -> dict:
    """``{"error": {kind, message, file, line, column, hint}}`` for an error (docs/formats.md).

    The fields come from the error where it carries them (RMPL syntax errors their file, line
    and column; command errors their column in the command; files their path), else null.
    """
    message = getattr(error, "message", None)
    if not isinstance(message, str) or not message:
        message = (error.strerror if isinstance(error, OSError) and error.strerror
                   else str(error))
    file = getattr(error, "file", None) or getattr(error, "filename", None)
    line, column = getattr(error, "line", None), getattr(error, "column", None)
    if isinstance(getattr(error, "text", None), str) and isinstance(column, int) and not file:
        file, line = "<command>", 1   # a command error's column is in the command's one line
    hint = getattr(error, "hint", None)
    return {"error": {"kind": kind or type(error).__name__, "message": message,
                      "file": os.fspath(file) if file else None,
                      "line": line if isinstance(line, int) else None,
                      "column": column if isinstance(column, int) else None,
                      "hint": hint or None}}


def main(argv: Sequence[str] | None = None, out: TextIO | None = None) -> int:
    """Run one command; returns the exit code (the console script exits with it).

    Every error is a message on stderr and an exit code; with ``--json`` it is also one JSON
    object on stdout (``error_document``), so that stdout is never empty.
    """
    out = out or sys.stdout
    argv = list(sys.argv[1:] if argv is None else argv)
    as_json = "--json" in argv

    def fail(error: BaseException, code: int, text: str, kind: str | None = None) -> int:
        print(text, file=sys.stderr)
        if as_json:
            _write_json(error_document(error, kind), out)
        return code

    try:
        args = _build_parser().parse_args(argv)
        if args.command is None:   # `groundplan` alone opens the TUI on the built-in office
            if not (sys.stdin.isatty() and sys.stdout.isatty()):
                # A full-screen app with nothing to draw on, or no one to type, never ends.
                raise UsageError("groundplan: no terminal: use `groundplan repl` or a "
                                 "subcommand", "try 'groundplan --help'")
            args = _build_parser().parse_args(["tui"])
        return args.handler(args, out)
    except SystemExit as exit_:   # --help, --version: argparse has printed what was asked
        return int(exit_.code or 0)
    except GroundplanError as error:
        return fail(error, EXIT_BAD_INPUT, str(error))
    except BrokenPipeError:
        # The reader (`| head`) has what it wanted; Python would complain again at exit.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except OSError as error:
        text = f"groundplan: {error.strerror or error}: {error.filename or ''}".rstrip(": ")
        return fail(error, EXIT_BAD_INPUT, text)
    except KeyboardInterrupt:
        return 130
    except Exception as error:  # the boundary: any bug becomes exit 3 with its traceback saved
        text, path = _internal_error(error)
        return fail(error, EXIT_INTERNAL, text, kind="internal")


if __name__ == "__main__":
    sys.exit(main())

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

    plan = commands.add_parser("plan", help="plan the main program of RMPL files (QSP or conflict)")
    plan.add_argument("files", nargs="+", metavar="FILE")
    plan.add_argument("--program", default="main", metavar="NAME",
                      help="the control program to plan (default: main)")
    plan.add_argument("--json", action="store_true", help="print the QSP or conflict as JSON")
    plan.set_defaults(handler=_plan)

    network = commands.add_parser("network", help="consistency and controllability of a "
                                  "TPN/CCTP/STNU file")
    network.add_argument("file", metavar="FILE")
    network.add_argument("--json", action="store_true", help="print the verdicts as JSON")
    network.set_defaults(handler=_network)

    world = commands.add_parser(
        "world", help="what a scene graph holds; 'world export NAME FILE' writes spark-dsg",
        usage="groundplan world [NAME|FILE] [--json]\n       groundplan world export NAME FILE")
    world.add_argument("target", nargs="*", metavar="NAME|FILE",
                       help="a built-in world (default office) or a spark-dsg file")
    world.add_argument("--json", action="store_true", help="print one JSON document")
    world.set_defaults(handler=_world)

    query = commands.add_parser("query", help="ask a scene graph a question")
    query.add_argument("text", metavar="TEXT", help='e.g. "plants in hallways?"')
    _world_option(query)
    query.add_argument("--json", action="store_true", help="print one JSON document")
    query.set_defaults(handler=_query)

    mission = commands.add_parser("mission", help="the whole pipeline for a one-line mission")
    mission.add_argument("command", metavar="COMMAND",
                         help='e.g. \'["robot", "move-and-water", "plant", "hallway", (0,3600)]\'')
    _world_option(mission)
    mission.add_argument("--domain", metavar="FILE", help="the RMPL domain (default: the office's)")
    mission.add_argument("--vehicles", metavar="FILE",
                         help="the vehicles file (default: the office's)")
    mission.add_argument("--out", metavar="DIR", help="where to write (default: a new ./runs/ folder)")
    mission.add_argument("--until", choices=["plan", "model"], default="model",
                         help="stop after the plan or after the executive model (default)")
    mission.add_argument("--order", choices=["shortest", "as-found"], default="shortest",
                         help="the order of the targets in main (default: the shortest tour)")
    mission.add_argument("--delta", type=_metres, default=0.5, metavar="M",
                         help="how far interest regions reach beyond a target, in metres")
    mission.add_argument("--json", action="store_true", help="print one JSON document")
    mission.set_defaults(handler=_mission)
    return parser


def _metres(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of metres") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{text} must be a finite number of metres, 0 or more")
    return value


def _world_option(command: argparse.ArgumentParser) -> None:
    command.add_argument("--world", default="office", metavar="NAME|FILE",
                         help="a built-in world (default office) or a spark-dsg file")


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
            "-" if r.ratio is None else _ratio(r.ratio),
        ))
    _table(rows, out, indent="")
    return EXIT_OK


def _ratio(ratio: float) -> str:
    """Ours over the baseline's time, and how many times faster or slower that is."""
    if ratio < 1:
        return f"{ratio:.3g}x ({1 / ratio:.3g}x faster)"
    return f"{ratio:.3g}x"


def _time(value: float | None) -> str:
    if value is None or value == float("inf"):
        return "inf"
    return f"{value:g}"


def _plan(args: argparse.Namespace, session, out: TextIO) -> int:
    from engine.qsp import PlanStatus

    result = session.plan(args.files, args.program)
    if args.json:
        json.dump(result.to_json(), out, indent=2)
        out.write("\n")
        return EXIT_OK if result.status is PlanStatus.OK else EXIT_INFEASIBLE
    if result.status is not PlanStatus.OK:
        conflict = result.conflict
        verdict = "infeasible" if result.status is PlanStatus.INFEASIBLE else \
            "gave up before finding a plan"
        out.write(f"{args.program}: {verdict}\n")
        if conflict is not None:
            out.write(conflict.explanation + "\n")
            if conflict.details:
                out.write(f"why: {conflict.details[0]}\n")
                out.writelines(f"  {line}\n" for line in conflict.details[1:])
            out.write("constraints that cannot hold together:\n")
            _table([(item.source, item.bound, item.text) for item in conflict.items], out)
            if conflict.relaxation is not None:
                out.write(f"smallest single relaxation: {conflict.relaxation.text}\n")
        return EXIT_INFEASIBLE
    qsp = result.qsp
    episodes_at = {}
    for episode in qsp.episodes:
        args_text = " ".join(str(getattr(a, "name", a)) for a in episode.args)
        episodes_at.setdefault(episode.start, []).append(f"starts ({episode.activity} {args_text})")
        episodes_at.setdefault(episode.end, []).append(f"ends ({episode.activity} {args_text})")
    out.write(f"{qsp.program}: planned, {len(qsp.episodes)} activities, "
              f"{len(qsp.causal_links)} causal links, "
              f"{sum(c.kind.value == 'threat' for c in qsp.constraints)} threat orderings\n")
    rows = [("event", "earliest", "latest", "activities")]
    for event in sorted(qsp.events, key=lambda e: (e.earliest, e.latest, e.id)):
        rows.append((event.label, _time(event.earliest), _time(event.latest),
                     "; ".join(episodes_at.get(event.id, [])) or event.name))
    _table(rows, out)
    if qsp.choices:
        out.write("choices: " + ", ".join(f"choice {c.choice} -> alternative {c.alternative + 1}"
                                          f" ({c.source})" for c in qsp.choices) + "\n")
    return EXIT_OK


def _network(args: argparse.Namespace, session, out: TextIO) -> int:
    report = session.check_network(args.file)
    network = report.network
    if args.json:
        json.dump({"file": network.file, "format": network.format,
                   "events": len(network.events), "links": len(network.links),
                   "contingent_links": len(network.contingent_links),
                   "guarded": network.guarded, "consistent": report.consistent,
                   "strongly_controllable": report.strongly_controllable,
                   "dynamically_controllable": report.dynamically_controllable,
                   "conflict": list(report.conflict), "reasons": list(report.reasons)},
                  out, indent=2)
        out.write("\n")
        return EXIT_OK

    def verdict(value: bool | None) -> str:
        return "n/a (no contingent link)" if value is None else ("yes" if value else "no")

    out.write(f"{os.path.basename(network.file)}: {network.format}, {len(network.events)} "
              f"events, {len(network.links)} links ({len(network.contingent_links)} "
              f"contingent)" + (", guarded links all taken as active" if network.guarded
                                else "") + "\n")
    _table([("consistent", "yes" if report.consistent else "no"),
            ("strongly controllable", verdict(report.strongly_controllable)),
            ("dynamically controllable", verdict(report.dynamically_controllable))], out)
    for reason in report.reasons:
        out.write(f"why: {reason}\n")
    return EXIT_OK


def _table(rows: list[tuple[str, ...]], out: TextIO, indent: str = "  ") -> None:
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    for row in rows:
        out.write(indent + "  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() + "\n")


def _world(args: argparse.Namespace, session, out: TextIO) -> int:
    target = args.target
    if target[:1] == ["export"]:
        if len(target) != 3 or args.json:
            print("groundplan world: usage: groundplan world export NAME FILE", file=sys.stderr)
            return EXIT_BAD_INPUT
        path = session.export_world(target[1], target[2])
        out.write(f"wrote {path}\n")
        return EXIT_OK
    if len(target) > 1:
        print("groundplan world: give one world name or file (or: world export NAME FILE)",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    name = target[0] if target else "office"
    d = session.describe_world(name)
    if args.json:
        json.dump({"mesh_faces": d.mesh_faces, "layers": dict(d.layers),
                   "rooms": [{"id": r.symbol, "type": r.type} for r in d.rooms],
                   "objects_by_class": dict(d.objects_by_class),
                   "limitations": [{"missing": lim.missing,
                                    "removes": [c.name.lower() for c in lim.removes]}
                                   for lim in d.limitations]}, out, indent=2)
        out.write("\n")
        return EXIT_OK
    layers = ", ".join(f"{n:,} {k if n != 1 else k.rstrip('s')}" for k, n in d.layers.items())
    out.write(f"{os.path.basename(name)}: {layers}; mesh {d.mesh_faces:,} faces\n")
    if d.rooms:
        out.write("rooms:\n")
        _table([(r.symbol, r.name, r.type, r.explanation.split(": ", 1)[-1]) for r in d.rooms],
               out)
    if d.objects_by_class:
        out.write("objects by class:\n")
        _table([(c, str(n)) for c, n in d.objects_by_class.items()], out)
    for lim in d.limitations:
        out.write(f"cannot: {lim}\n")
    for note in d.notes:
        out.write(f"note: {note}\n")
    return EXIT_OK


def _query(args: argparse.Namespace, session, out: TextIO) -> int:
    from engine.dsg import symbol

    a = session.ask(args.text, args.world)
    if args.json:
        json.dump({"answer": a.sentence, "value": a.value, "objects": [
            {"id": f.symbol, "name": f.name, "class": f.cls,
             "room": None if f.room is None else symbol(f.room), "room_type": f.room_type,
             "position": [round(v, 6) for v in f.position]} for f in a.objects]},
            out, indent=2)
        out.write("\n")
        return EXIT_OK
    out.write(a.sentence + "\n")
    if a.objects:
        near = any(f.distance is not None for f in a.objects)
        rows = [("id", "name", "class", "room", "room type", "place", "position")
                + (("distance",) if near else ())]
        for f in a.objects:
            x, y, z = f.position
            rows.append((f.symbol, f.name, f.cls, "-" if f.room is None else symbol(f.room),
                         f.room_type or "-", "-" if f.place is None else symbol(f.place),
                         f"({x:.2f}, {y:.2f}, {z:.2f})")
                        + ((f"{f.distance:.2f} m",) if near else ()))
        _table(rows, out)
    return EXIT_OK


def _mission(args: argparse.Namespace, session, out: TextIO) -> int:
    from engine.dsg import symbol
    from engine.qsp import PlanStatus
    from engine.session import Stage
    from engine.translate import TourOrder

    run = session.mission(args.command, world=args.world, domain=args.domain,
                          vehicles=args.vehicles, out=args.out, until=Stage(args.until),
                          order=TourOrder(args.order), delta=args.delta)
    problem, result, model = run.problem, run.plan, run.model
    feasible = result.status is PlanStatus.OK
    if args.json:
        document = {
            "status": "ok" if feasible else "infeasible",
            "targets": [{"id": symbol(t.id), "name": t.name, "place": symbol(t.place),
                         "place_id": t.place} for t in problem.targets],
            "files": {name: str(path) for name, path in run.files.items()},
            "tour_length_m": round(problem.tour_length, 3),
            "mesh_faces": model.mesh_faces if model else None,
            "filtered_faces": model.filtered_faces if model else None,
            "obstacles": len(model.obstacles) if model else None,
            "interest_regions": len(model.interest_regions) if model else None,
            "warnings": list(problem.warnings) + (list(model.warnings) if model else []),
        }
        if not feasible and result.conflict is not None:
            document["conflict"] = result.to_json().get("conflict")
        json.dump(document, out, indent=2)
        out.write("\n")
        return EXIT_OK if feasible else EXIT_INFEASIBLE

    verified = run.verified
    program = verified.program
    out.write(f"verified: {program.name} ({' '.join(program.parameters)}) for "
              f"{verified.agent_class} and {verified.target_class}\n")
    out.write(f"targets: {len(problem.targets)}, in the {problem.order.value} order, "
              f"{problem.tour_length:.1f} m from the start {symbol(problem.start_place)}\n")
    rows = [("name", "object", "place", "room", "leg", "at least")]
    for target, leg, lower in zip(problem.targets, problem.legs, problem.move_lower_bounds):
        rows.append((target.name, symbol(target.id), symbol(target.place),
                     "-" if target.room is None else symbol(target.room), f"{leg:.1f} m",
                     f"{lower:g} s"))
    _table(rows, out)
    for reason in problem.skipped:
        out.write(f"skipped: {reason}\n")
    for warning in problem.warnings:
        out.write(f"warning: {warning}\n")
    if feasible:
        qsp = result.qsp
        end = max(qsp.events, key=lambda e: e.earliest)
        out.write(f"plan: ok, {len(qsp.episodes)} activities, {len(qsp.causal_links)} causal "
                  f"links; the mission can end from {_time(end.earliest)} s\n")
        window = {e.id: e for e in qsp.events}
        rows = [("activity", "starts in (s)", "ends in (s)")]
        for episode in sorted(qsp.episodes, key=lambda e: window[e.start].earliest):
            names = " ".join(str(getattr(a, "name", a)) for a in episode.args)
            start, stop = window[episode.start], window[episode.end]
            rows.append((f"({episode.activity} {names})",
                         f"[{_time(start.earliest)}, {_time(start.latest)}]",
                         f"[{_time(stop.earliest)}, {_time(stop.latest)}]"))
        _table(rows, out)
    else:
        out.write("plan: infeasible\n")
        speed = run.vehicles[0].top_speed
        if sum(problem.move_lower_bounds) > run.command.upper:
            out.write(f"the tour is {problem.tour_length:.1f} m, "
                      f"{problem.tour_length / speed:.1f} s of driving at {speed:.2f} m/s; with "
                      f"the rest of each call the mission needs at least "
                      f"{sum(problem.move_lower_bounds):g} s and allows "
                      f"{_time(run.command.upper)} s\n")
        if result.conflict is not None:
            out.write(result.conflict.explanation + "\n")
            if result.conflict.relaxation is not None:
                out.write(f"smallest single relaxation: {result.conflict.relaxation.text}\n")
    if model is not None:
        out.write(f"model: {len(model.obstacles)} obstacles from the {model.obstacle_source}"
                  + (f" ({model.filtered_faces:,} of {model.mesh_faces:,} faces kept)"
                     if model.mesh_faces else "")
                  + f", {len(model.interest_regions)} interest regions\n")
        for warning in model.warnings:
            out.write(f"warning: {warning}\n")
    out.write(f"wrote {run.out}: {', '.join(run.files)}\n")
    return EXIT_OK if feasible else EXIT_INFEASIBLE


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
    except BrokenPipeError:
        # The reader (`| head`) has what it wanted; Python would complain again at exit.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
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

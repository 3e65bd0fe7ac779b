"""Results as text: one function per result the Session returns, shared by every face.

Owns the words, tables and number formats an operator reads (the command line, the REPL, the TUI
and session replay all print these). It reads the results' fields and decides nothing: what is
feasible, late or missing is the engine's to say.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from grammar import ast
from grammar.command import (ContainsQuery, ContentsQuery, CountQuery, NearQuery, ObjectsQuery,
                             RoomsWithQuery, WhereQuery)
from grammar.words import plural

if TYPE_CHECKING:
    from engine.session import (TPN, Answer, Description, Domain, Execution, ExecutiveModel,
                                Found, MissionRun, NetworkReport, PlanResult, RoomScope,
                                SafeRegions, StepReport, VerifiedMission)

# The engine's names are imported in the functions that show its results: `groundplan parse`
# shows a ProgramSummary and imports no engine at all.

__all__ = ["ConsoleState", "ProgramSummary", "table", "seconds", "summary", "plan_result", "network_report", "description",
           "answer", "answer_sentence", "mission_run", "later_stages", "execution_step",
           "not_run", "execution_summary", "command_list", "command_help", "defined", "domain_summary",
           "fleet", "verified", "explanation", "tpn", "executive_model", "region_cover",
           "console_state"]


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


@dataclass(frozen=True)
class ConsoleState:
    """What the session holds now, in words: for ``show state`` and the TUI's header."""

    world: str
    domain: tuple[str, ...]
    vehicles: str
    mission: str | None
    plan: str | None
    out: str | None
    execution: str | None


def table(rows: Sequence[Sequence[str]], indent: str = "  ") -> str:
    """Rows as left-aligned columns, one line each (the first row is usually the header).

    >>> print(table([("a", "bb"), ("ccc", "d")]), end="")
      a    bb
      ccc  d
    """
    if not rows:
        return ""
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    return "".join(indent + "  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() + "\n"
                   for row in rows)


def seconds(value: float | None) -> str:
    """A time bound as the shortest exact text; no bound is ``inf``."""
    if value is None or value == float("inf"):
        return "inf"
    return f"{value + 0.0:g}"   # + 0.0: a bound of -0.0 (a negated zero) reads 0


def _count(n: int, word: str, plural: str | None = None) -> str:
    return f"{n} {word if n == 1 else plural or word + 's'}"


def summary(s: ProgramSummary) -> str:
    """One line on what a file holds.

    >>> from grammar.parse import parse
    >>> program = parse("(defclass r () ()) (define-control-program main () (f))")
    >>> print(summary(ProgramSummary.of("a.rmpl", program)), end="")
    a.rmpl: 1 class, 1 control program (0 primitive), 0 initial states, main
    """
    parts = [
        _count(s.classes, "class", "classes"),
        f"{_count(s.control_programs, 'control program')} ({s.primitives} primitive)",
        _count(s.initial_states, "initial state"),
    ]
    if s.has_main:
        parts.append("main")
    return f"{s.name}: " + ", ".join(parts) + "\n"


def _conflict(conflict, heading: str = "") -> str:
    text = heading + conflict.explanation + "\n"
    if conflict.details:
        text += f"why: {conflict.details[0]}\n"
        text += "".join(f"  {line}\n" for line in conflict.details[1:])
    text += "constraints that cannot hold together:\n"
    text += table([(item.source, item.bound, item.text) for item in conflict.items])
    if conflict.relaxation is not None:
        text += f"smallest single relaxation: {conflict.relaxation.text}\n"
    return text


def plan_result(result: PlanResult, program: str) -> str:
    """A plan's events in time order with their windows, or why there is none."""
    from engine.session import ConstraintKind, PlanStatus

    if result.status is not PlanStatus.OK:
        verdict = ("infeasible" if result.status is PlanStatus.INFEASIBLE
                   else "gave up before finding a plan")
        text = f"{program}: {verdict}\n"
        if result.conflict is not None:
            text += _conflict(result.conflict)
        return text
    qsp = result.qsp
    episodes_at: dict[str, list[str]] = {}
    for episode in qsp.episodes:
        episodes_at.setdefault(episode.start, []).append(f"starts {episode.text}")
        episodes_at.setdefault(episode.end, []).append(f"ends {episode.text}")
    threats = sum(c.kind is ConstraintKind.THREAT for c in qsp.constraints)
    text = (f"{qsp.program}: planned, {len(qsp.episodes)} activities, "
            f"{len(qsp.causal_links)} causal links, {threats} threat orderings\n")
    rows = [("event", "earliest", "latest", "activities")]
    for event in sorted(qsp.events, key=lambda e: (e.earliest, e.latest, e.id)):
        rows.append((event.label, seconds(event.earliest), seconds(event.latest),
                     "; ".join(episodes_at.get(event.id, [])) or event.name))
    text += table(rows)
    if qsp.choices:
        text += "choices: " + ", ".join(f"choice {c.choice} -> alternative {c.alternative + 1}"
                                        f" ({c.source})" for c in qsp.choices) + "\n"
    return text


def network_report(report: NetworkReport) -> str:
    """A temporal network's size and its three verdicts, with the reasons for each no."""
    network = report.network

    def verdict(value: bool | None) -> str:
        return "n/a (no contingent link)" if value is None else ("yes" if value else "no")

    text = (f"{os.path.basename(network.file)}: {network.format}, {len(network.events)} "
            f"events, {len(network.links)} links ({len(network.contingent_links)} "
            f"contingent)" + (", guarded links all taken as active" if network.guarded
                              else "") + "\n")
    text += table([("consistent", "yes" if report.consistent else "no"),
                   ("strongly controllable", verdict(report.strongly_controllable)),
                   ("dynamically controllable", verdict(report.dynamically_controllable))])
    return text + "".join(f"why: {reason}\n" for reason in report.reasons)


def description(d: Description, name: str) -> str:
    """What a scene graph holds: layers, rooms with their types, objects by class, limits."""
    layers = ", ".join(f"{n:,} {k if n != 1 else k.rstrip('s')}" for k, n in d.layers.items())
    text = f"{os.path.basename(name)}: {layers}; mesh {d.mesh_faces:,} faces\n"
    if d.rooms:
        text += "rooms:\n" + table([(r.symbol, r.name, r.type, r.explanation.split(": ", 1)[-1])
                                    for r in d.rooms])
    if d.objects_by_class:
        text += "objects by class:\n" + table([(c, str(n)) for c, n in
                                               d.objects_by_class.items()])
    text += "".join(f"cannot: {lim}\n" for lim in d.limitations)
    return text + "".join(f"note: {note}\n" for note in d.notes)


def answer(a: Answer) -> str:
    """The answer's sentence, then a table of the objects it is about."""
    from engine.session import symbol

    text = answer_sentence(a) + "\n"
    if a.objects:
        near = any(f.distance is not None for f in a.objects)
        rows = [("id", "name", "class", "room", "room type", "place", "position")
                + (("distance",) if near else ())]
        for f in a.objects:
            x, y, z = f.position
            room = "-" if f.room is None else symbol(f.room)
            place = "-" if f.place is None else symbol(f.place)
            rows.append((f.symbol, f.name, f.cls, room, f.room_type or "-", place,
                         f"({x:.2f}, {y:.2f}, {z:.2f})")
                        + ((f"{f.distance:.2f} m",) if near else ()))
        text += table(rows)
    return text


def answer_sentence(a: Answer) -> str:
    """The answer in one sentence, as the operator reads it and ``query --json`` prints it."""
    for kind, sentence in _SENTENCES:
        if isinstance(a.query, kind):
            return sentence(a)
    raise TypeError(f"not a query: {a.query!r}")


def _a(word: str) -> str:
    return f"{'an' if word[:1] in 'aeiou' else 'a'} {word}"


def _names(found: Sequence[Found], limit: int = 12) -> str:
    names = [f.name for f in found[:limit]]
    more = f" and {len(found) - limit} more" if len(found) > limit else ""
    return ", ".join(names) + more


def _room_words(symbol: str, name: str, kind: str) -> str:
    """A room as answers name it: ``R(8) (kitchen, a kitchen)``."""
    shown = "" if name == symbol else f"{name}, "
    return f"{symbol} ({shown}{_a(kind)})"


def _scope_words(scope: RoomScope) -> str:
    """The rooms a question named: ``the hallways`` for a type, the room's words for one."""
    if scope.noun is not None:
        return f"the {plural(scope.noun, len(scope.rooms))}"
    (room,) = scope.rooms
    return _room_words(room.symbol, room.name, room.type)


def _objects_sentence(a: Answer) -> str:
    what, count = a.cls or "object", len(a.objects)
    place = f" in {_scope_words(a.scope)}" if a.scope is not None else ""
    if isinstance(a.query, CountQuery):
        verb = "is" if count == 1 else "are"
        return f"There {verb} {count} {plural(what, count)}{place}."
    if not a.objects:
        return f"No {what}{place}."
    return f"{count} {plural(what, count)}{place}: {_names(a.objects)}."


def _contains_sentence(a: Answer) -> str:
    place = f" in {_scope_words(a.scope)}" if a.scope is not None else " in this scene"
    if a.objects:
        return (f"Yes: {len(a.objects)} {plural(a.cls or 'object', len(a.objects))}{place}: "
                f"{_names(a.objects)}.")
    return f"No: there is not {_a(a.cls) if a.cls else 'anything'}{place}."


def _where_sentence(a: Answer) -> str:
    from engine.session import symbol

    (f,) = a.objects
    who = f.name if f.name == f.symbol else f"{f.name} ({f.symbol})"
    within = a.within
    if within is None:
        where = "in no room"
    elif within.room_type is not None:
        where = f"in {_room_words(within.symbol, within.name, within.room_type)}"
    else:   # a room is in its building, a place in its room
        where = (f"in {within.name} ({within.symbol})" if within.name != within.symbol
                 else f"in {within.symbol}")
    place = f", at place {symbol(f.place)}" if f.place is not None else ""
    x, y, z = f.position
    return f"{who} is {where}{place}, position ({x:.2f}, {y:.2f}, {z:.2f})."


def _contents_sentence(a: Answer) -> str:
    where = _scope_words(a.scope)
    said = f"{where[0].upper()}{where[1:]} {'contains' if len(a.rooms) == 1 else 'contain'}"
    if not a.objects:
        return f"{said} no objects."
    return f"{said} {len(a.objects)} {plural('object', len(a.objects))}: {_names(a.objects)}."


def _rooms_with_sentence(a: Answer) -> str:
    what = _a(a.cls) if a.cls else "anything"
    if not a.rooms:
        return f"No room contains {what}."
    shown = ", ".join(f"{r.symbol} ({r.name})" if r.name != r.symbol else r.symbol
                      for r in a.rooms)
    verb = "contains" if len(a.rooms) == 1 else "contain"
    return f"{len(a.rooms)} {plural('room', len(a.rooms))} {verb} {what}: {shown}."


def _near_sentence(a: Answer) -> str:
    count, within = len(a.objects), f"within {a.query.distance:g} m of {a.anchor.name}"
    if not a.objects:
        return f"No {a.cls or 'object'} {within}."
    listed = ", ".join(f"{f.name} ({f.distance:.1f} m)" for f in a.objects[:12])
    more = f" and {count - 12} more" if count > 12 else ""
    return f"{count} {plural(a.cls or 'object', count)} {within}: {listed}{more}."


# Each kind of question and the step that words its answer.
_SENTENCES: tuple[tuple[type | tuple[type, ...], Callable[[Answer], str]], ...] = (
    ((ObjectsQuery, CountQuery), _objects_sentence), (ContainsQuery, _contains_sentence),
    (WhereQuery, _where_sentence), (ContentsQuery, _contents_sentence),
    (RoomsWithQuery, _rooms_with_sentence), (NearQuery, _near_sentence))


def mission_run(run: MissionRun) -> str:
    """A mission, stage by stage: what was verified, the targets and tour, the plan, the model."""
    from engine.session import symbol

    verified, problem, result, model = run.verified, run.problem, run.plan, run.model
    program = verified.program
    text = (f"verified: {program.name} ({' '.join(program.parameters)}) for "
            f"{verified.agent_class} and {verified.target_class}\n")
    if problem.unreachable:
        text += (f"targets: {len(problem.targets)} of "
                 f"{len(problem.targets) + len(problem.unreachable)} reachable")
    else:
        text += f"targets: {len(problem.targets)}"
    text += (f", in the {problem.order.value} order, {problem.tour_length:.1f} m from the start "
             f"{symbol(problem.start_place)}\n")
    rows = [("name", "object", "place", "room", "leg", "drive at least", "call at least")]
    for target, leg, move, lower in zip(problem.targets, problem.legs, problem.move_seconds,
                                        problem.move_lower_bounds):
        room = "-" if target.room is None else symbol(target.room)
        rows.append((target.name, symbol(target.id), symbol(target.place), room,
                     f"{leg:.1f} m", f"{move:g} s", f"{lower:g} s"))
    text += table(rows) if problem.targets else ""
    text += "".join(f"warning: {warning}\n" for warning in problem.warnings)
    if run.planned:
        qsp = result.qsp
        end = max(qsp.events, key=lambda e: e.earliest)
        text += (f"plan: ok, {len(qsp.episodes)} activities, {len(qsp.causal_links)} causal "
                 f"links; the mission can end from {seconds(end.earliest)} s\n")
        window = {e.id: e for e in qsp.events}
        rows = [("activity", "starts in (s)", "ends in (s)")]
        for episode in sorted(qsp.episodes, key=lambda e: window[e.start].earliest):
            start, stop = window[episode.start], window[episode.end]
            rows.append((episode.text,
                         f"[{seconds(start.earliest)}, {seconds(start.latest)}]",
                         f"[{seconds(stop.earliest)}, {seconds(stop.latest)}]"))
        text += table(rows)
    elif problem.unreachable:
        text += (f"infeasible: {len(problem.unreachable)} of "
                 f"{len(problem.unreachable) + len(problem.targets)} targets cannot be reached "
                 f"by {run.vehicles[0].name}; nothing was planned\n")
        text += "".join(f"  {u.name} ({symbol(u.object_id)}): {u.cause}\n"
                        for u in problem.unreachable)
    elif result is not None:
        if run.beyond_deadline:
            speed = run.vehicles[0].top_speed
            least, allowed = run.least_duration, run.command.upper
            text += (f"plan: infeasible: the mission needs at least {least:.2f} s and allows "
                     f"{seconds(allowed)} s (short by {least - allowed:.2f} s)\n")
            text += (f"  driving {problem.tour_length:.1f} m at {speed:.2f} m/s takes at least "
                     f"{sum(problem.move_seconds):.2f} s over {len(problem.legs)} legs; the rest "
                     f"of each call {least - sum(problem.move_seconds):.2f} s\n")
            rows = [("leg", "free path", "at least", "bound at")]
            for leg in run.legs:
                rows.append((f"{leg['from']} -> {leg['to']}", f"{leg['free_path_m']:.2f} m",
                             f"{leg['at_least_s']:g} s", leg["source"] or "-"))
            text += table(rows, indent="    ")
        else:
            text += "plan: infeasible\n"
            if result.conflict is not None:
                text += result.conflict.explanation + "\n"
        if result.conflict is not None and result.conflict.relaxation is not None:
            text += f"smallest single relaxation: {result.conflict.relaxation.text}\n"
    if model is not None:
        text += (f"model: {len(model.obstacles)} obstacles from the {model.obstacle_source}"
                 + (f" ({model.filtered_faces:,} of {model.mesh_faces:,} faces kept)"
                    if model.mesh_faces else "")
                 + f", {len(model.interest_regions)} interest regions\n")
        text += "".join(f"warning: {warning}\n" for warning in model.warnings)
    return text + later_stages(run)


def later_stages(run: MissionRun) -> str:
    """A mission's safe regions and trajectory (the stages after its model) and its files."""
    from engine.session import symbol

    text = ""
    if run.cover is not None:
        text += (f"regions: {_count(len(run.cover.regions), 'safe region')} covering "
                 f"{run.cover.covered_fraction:.1%} of the {run.cover.reachable_area:.1f} m2 of "
                 f"free space reachable from the start\n")
    if run.unsafe_targets:
        text += (f"infeasible: {len(run.unsafe_targets)} of {len(run.problem.targets)} targets "
                 f"cannot be reached safely: no safe region meets their interest region\n")
        text += "".join(f"  {t.name} ({symbol(t.object_id)})\n"
                        for t in run.unsafe_targets)
    if run.trajectory is not None:
        result = run.trajectory
        if result.trajectory is not None:
            text += (f"trajectory: {result.status.value} by {result.method.value}, "
                     f"{result.trajectory.times[-1]:.2f} s through "
                     f"{_count(len(result.legs), 'leg')}\n")
        else:   # the message names the leg, and by how much it misses its window
            text += (f"trajectory: {result.status.value} by {result.method.value}: "
                     f"{result.message}\n")
    return text + f"wrote {run.out}: {', '.join(run.files)}\n"


# ---------------------------------------------------------------- the console's commands

def command_list(commands: Iterable) -> str:
    """``help``: every command with one line on what it does."""
    return "commands (help COMMAND says more):\n" + table(
        [(c.usage, c.summary) for c in commands])


def command_help(info) -> str:
    """``help COMMAND``: its usage, what it does and, when there is more to say, the details."""
    text = f"{info.usage} — {info.summary}\n"
    return text + (f"  {info.details}\n" if info.details else "")


def defined(forms: Sequence, domain: Domain) -> str:
    """What typed-in RMPL added to the domain, and the domain's size after it."""
    kinds = {"ControlProgram": "control program", "DefClass": "class",
             "InitialState": "initial state", "DefPackage": "package"}
    added = [f"{kinds.get(type(f).__name__, type(f).__name__.lower())} {f.name}"
             + (f" ({' '.join(f.parameters)})" if hasattr(f, "parameters") else "")
             for f in forms]
    return (f"defined: {', '.join(added) or 'nothing with a name'}\n"
            f"the domain now has {_count(len(domain.classes), 'class', 'classes')} and "
            f"{_count(len(domain.programs), 'control program')}\n")


def domain_summary(domain: Domain) -> str:
    """A loaded domain: its classes and the actions a mission can name."""
    actions = sorted(name for name, p in domain.programs.items() if not p.is_primitive)
    return (f"domain: {_count(len(domain.classes), 'class', 'classes')} "
            f"({', '.join(sorted(domain.classes))})\n"
            f"actions: {', '.join(actions) or 'none'}\n")


def fleet(vehicles: Sequence) -> str:
    """A vehicles file: each vehicle's size and top speed."""
    return "vehicles:\n" + table([(v.name, f"radius {v.radius:g} m", f"height {v.height:g} m",
                                   f"top speed {v.top_speed:.2f} m/s") for v in vehicles])


def verified(v: VerifiedMission) -> str:
    """Algorithm 1's verdict: the program, and which parameter is the agent and the target."""
    program = v.program
    text = (f"verified: {program.name} ({' '.join(program.parameters)}) for "
            f"{v.agent_class} and {v.target_class}\n")
    return text + "".join(
        f"  {t.parameter}: {', '.join(t.classes)} ({t.detail or t.rule.value})\n"
        for t in v.typing)


def explanation(conflict) -> str:
    """``explain``: the last conflict in words, the constraints behind it, the relaxation."""
    return _conflict(conflict, "why the plan fails: ")


def tpn(network: TPN) -> str:
    """A temporal plan network's size and its episodes in order."""
    text = (f"{network.program}: {len(network.events)} events, {len(network.episodes)} "
            f"episodes, {len(network.constraints)} constraints, {len(network.choices)} "
            f"choices\n")
    rows = [("episode", "from", "to", "duration (s)")]
    for episode in network.episodes:   # bounds may be exact Fractions: shown as seconds
        bounds = f"[{seconds(float(episode.lb))}, {seconds(float(episode.ub))}]"
        rows.append((episode.text, f"e{episode.start}",
                     f"e{episode.end}", bounds))
    return text + table(rows)


def executive_model(model: ExecutiveModel) -> str:
    """``show model``: the vehicles, obstacles, interest regions and bounds of the model."""
    from engine.session import symbol

    x0, y0, x1, y1 = model.bounds
    text = (f"model: {len(model.obstacles)} obstacles from the {model.obstacle_source}, "
            f"{len(model.interest_regions)} interest regions (delta {model.delta:g} m)\n"
            f"start: ({model.start[0]:.2f}, {model.start[1]:.2f}); map "
            f"[{x0:.1f}, {x1:.1f}] x [{y0:.1f}, {y1:.1f}] m\n")
    text += table([("interest region", "object", "standing area")]
                  + [(r.name, symbol(r.object_id), f"{r.standing_area:.2f} m2")
                     for r in model.interest_regions])
    return text + "".join(f"warning: {w}\n" for w in model.warnings)


def region_cover(found: SafeRegions) -> str:
    """``groundplan regions`` and ``show regions``: the cover, then each region and its
    neighbours in the region graph."""
    cover, graph = found.cover, found.graph
    text = (f"{_count(len(cover.regions), 'safe region')} for {found.vehicle} covering "
            f"{cover.covered_fraction:.1%} of the {cover.reachable_area:.1f} m2 of free space "
            f"its centre can reach from its start; {_count(graph.number_of_edges(), 'overlap')} in the region graph; "
            f"computed in {cover.seconds:.1f} s\n")
    rows = [("region", "vertices", "area", "seed", "overlaps")]
    for region in cover.regions:
        neighbours = sorted(graph.neighbors(region.id)) if region.id in graph else []
        rows.append((f"S{region.id}", str(len(region.vertices)), f"{region.area:.2f} m2",
                     f"({region.seed[0]:.2f}, {region.seed[1]:.2f})",
                     " ".join(f"S{n}" for n in neighbours) or "-"))
    return text + table(rows)


def console_state(state: ConsoleState) -> str:
    """``show state``: the world, domain, vehicles, mission, plan and execution in use."""
    return table([("world", state.world), ("domain", ", ".join(state.domain)),
                  ("vehicles", state.vehicles), ("mission", state.mission or "none yet"),
                  ("plan", state.plan or "none yet"), ("run folder", state.out or "-"),
                  ("execution", state.execution or "not started")], indent="")



# ------------------------------------------------------------------ execution


def execution_step(report: StepReport) -> str:
    """One step of an execution: a line per event dispatched and per replan, then how it ended
    when this step ended it."""
    from engine.session import ExecutionStatus

    timed = [(event.time, 0, f"{event.time:9.2f} s  {event.id:<5} {event.name}")
             for event in report.events]
    timed += [(replan.time, 1, f"{replan.time:9.2f} s  replan ({replan.what.value}): "
                               f"{replan.reason}") for replan in report.replans]
    lines = [line for _, _, line in sorted(timed, key=lambda item: item[:2])]
    if report.status is not ExecutionStatus.RUNNING:
        lines.append(f"execution {report.status.value}: {report.reason}")
    return "".join(line + "\n" for line in lines)


def not_run(events: tuple[str, ...]) -> str:
    """The line naming the plan's events an ended execution never dispatched (none: empty)."""
    if not events:
        return ""
    return f"not run: {_count(len(events), 'event')} ({', '.join(events)})\n"


def execution_summary(execution: Execution) -> str:
    """An execution's outcome: status and why, events and replans, the objects' final state."""
    from engine.session import symbol

    duration = float(execution.samples[-1, 0]) if len(execution.samples) else 0.0
    text = (f"execution: {execution.status.value} after {duration:.1f} s, "
            f"{_count(len(execution.events), 'event')}, "
            f"{_count(len(execution.replans), 'replan')} (seed {execution.seed}"
            + (f", disturbances {' '.join(str(d) for d in execution.disturbances)}"
               if execution.disturbances else "") + ")\n")
    text += f"  {execution.reason}\n"
    rows = [("object", "attribute", "final value")]
    for obj, attributes in execution.final_state.items():
        for attribute, value in attributes.items():
            shown = {True: "t", False: "nil"}.get(value, value) if isinstance(value, bool) \
                else value
            if isinstance(shown, int) and abs(shown) >= 2 ** 32:
                shown = symbol(shown)
            rows.append((obj, attribute, str(shown)))
    return text + table(rows)

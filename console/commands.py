"""The operator's command language, shared by every face: command text -> Session call -> Outcome.

Owns what each command does: grammar.command reads the line (grammar/command.lark: command
words, questions, missions, RMPL) into a Command, and this module calls the Session for it and
returns an Outcome: its kind, its text (from console.render) and the Session's value for faces
that draw it; console.show holds the views (show, map, state, scene tree). It never prints and
never raises on input: a bad command is an Outcome of kind ERROR, an unexpected failure one of
kind INTERNAL with its traceback on disk.
"""

from __future__ import annotations

import dataclasses
import datetime
import enum
import os
import tempfile
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from console import mapview, render, show
from console.render import ConsoleState
from console.show import SceneOutline, Vocabulary
from engine.session import ExecutionStatus, PlanStatus, Session, SessionStateError, Stage
from grammar.command import (Command, CommandError, CommandSyntaxError, MissionCommand, Topic,
                             Verb, parse_command, parse_mission, parse_query)
from grammar.errors import GroundplanError, utf8_text
from grammar.parse import parse
from grammar.symbols import MISSION_EXAMPLE
from grammar.words import did_you_mean

if TYPE_CHECKING:
    import numpy as np

    from engine.session import Execution, StepReport

__all__ = ["OutcomeKind", "Outcome", "CommandInfo", "COMMANDS", "Console", "open_parentheses",
           "split_commands", "numbered_commands", "prompt_lines", "SourceLine", "SandboxError"]


class OutcomeKind(enum.Enum):
    """What became of one command."""

    OK = "ok"
    INFEASIBLE = "infeasible"     # a mission or plan that cannot be carried out: a result
    ERROR = "error"               # bad input, said with its place and a hint
    INTERNAL = "internal"         # a bug: one line, the traceback written to a file
    QUIT = "quit"


@dataclass(frozen=True)
class Outcome:
    """One command's result: ``text`` to show, ``value`` (the Session's result) to draw."""

    command: str
    kind: OutcomeKind
    text: str
    value: object = None

    @property
    def ok(self) -> bool:
        return self.kind in (OutcomeKind.OK, OutcomeKind.QUIT)

    def to_json(self) -> dict:
        value = self.value.to_json() if hasattr(self.value, "to_json") else None
        return {"command": self.command, "kind": self.kind.value, "text": self.text,
                "value": value}


@dataclass(frozen=True)
class CommandInfo:
    """One command word: how to write it and one line on what it does."""

    name: str
    usage: str
    summary: str
    details: str = ""


COMMANDS: tuple[CommandInfo, ...] = (
    CommandInfo("help", "help [COMMAND]", "list the commands, or say how to write one"),
    CommandInfo("ask", "QUESTION?", "ask the scene: plants in hallway? where is plant-3?",
                "Questions: 'plants in hallways?', 'does the conference room contain a "
                "painting?', 'where is plant-3?', 'what is in R(2)?', 'which rooms contain a "
                "sink?', 'how many chairs are there?', 'plants within 5 m of plant-3'."),
    CommandInfo("mission", "mission AGENT ACTION CLASS ROOM within A..B",
                "verify, ground, plan and model a mission (or the list form)",
                f"Also the thesis' list form: {MISSION_EXAMPLE}. The files go into a new "
                "run folder; 'show', 'map', 'explain', 'step' and 'export' then use it."),
    CommandInfo("verify", "verify MISSION", "check a mission against the domain and stop"),
    CommandInfo("plan", "plan [MISSION | FILE...]",
                "the last plan; or a mission up to its plan; or RMPL files' main"),
    CommandInfo("explain", "explain", "why the last plan is infeasible, and what to relax"),
    CommandInfo("show", "show plan|rmpl|tpn|model|regions|state",
                "the last mission's plan, generated RMPL, TPN, model, safe regions; the state"),
    CommandInfo("execute", "execute [seed N] [DISTURBANCE...]",
                "ready the last mission's execution in simulation, with disturbances",
                "Disturbances: noise:SIGMA (metres of position noise), push (a shove off the "
                "path), slow:F (the vehicle at F of its speed), block:ROOM/ROOM (a door found "
                "closed). 'step' and 'run' start an undisturbed execution by themselves."),
    CommandInfo("step", "step [N]", "dispatch the next N events of the execution (default 1)"),
    CommandInfo("run", "run", "execute the mission to its end (or until paused)"),
    CommandInfo("pause", "pause", "pause the execution: a run stops after its current step"),
    CommandInfo("resume", "resume", "resume a paused execution and run it to its end"),
    CommandInfo("abort", "abort", "stop the vehicle and end the execution as failed"),
    CommandInfo("reset", "reset", "forget the mission, its execution and the RMPL typed in"),
    CommandInfo("load", "load world|dsg|domain|vehicles PATH",
                "use a scene graph, an RMPL domain or a vehicles file from now on",
                "'load world office' names a built-in world; 'load dsg FILE' (or 'load world "
                "FILE') reads a spark-dsg file; 'load domain FILE...' replaces the domain."),
    CommandInfo("world", "world [NAME|FILE]", "what a scene graph holds: rooms, classes, limits"),
    CommandInfo("export", "export DIR", "copy the last mission's files into DIR"),
    CommandInfo("map", "map [regions]",
                "the executive model drawn in braille: obstacles, targets, path",
                "'map regions' draws the safe regions too (the TUI's map always shows them)."),
    CommandInfo("source", "source FILE", "run the commands of a file, one per line"),
    CommandInfo("quit", "quit", "leave the console (Ctrl-D too)"),
    CommandInfo("(", "(RMPL form ...)", "typed RMPL joins the domain: classes, control programs",
                "A control program or class with the name of one already there replaces it; "
                "a parse error is shown at its line and column."),
)
_BY_NAME = {c.name: c for c in COMMANDS}
_QUESTION_WORDS = frozenset({"where", "which", "how", "what", "does", "do", "is", "are", "list",
                             "show", "find", "anything"})


def open_parentheses(text: str) -> int:
    """How many parentheses of RMPL text are still open (strings and ``;`` comments skipped).

    >>> open_parentheses("(define-control-program p (robot)")
    1
    >>> open_parentheses('(a ")" ; (\\n b)')
    0
    """
    depth, in_string, in_comment, escaped = 0, False, False, False
    for char in text:
        if in_comment:
            in_comment = char != "\n"
        elif in_string:
            in_string = escaped or char != '"'
            escaped = char == "\\" and not escaped
        elif char == '"':
            in_string = True
        elif char == ";":
            in_comment = True
        elif char == "(":
            depth += 1
        elif char == ")":
            depth -= 1
    return depth


def split_commands(lines: list[str]) -> Iterator[str]:
    """Group lines into commands: one line each, RMPL lines until its parentheses balance.

    Blank lines and ``#`` comment lines outside RMPL are skipped.

    >>> list(split_commands(["plants?", "(defclass a ()", "  ())", "# note", "map"]))
    ['plants?', '(defclass a ()\\n  ())', 'map']
    """
    return (text for _, text in numbered_commands(lines))


def numbered_commands(lines: list[str]) -> Iterator[tuple[int, str]]:
    """``split_commands`` with the 1-based line each command starts on.

    >>> list(numbered_commands(["", "(defclass a ()", "  ())", "map"]))
    [(2, '(defclass a ()\\n  ())'), (4, 'map')]
    """
    pending: list[str] = []
    start = 0
    for number, line in enumerate(lines, 1):
        if not pending and (not line.strip() or line.lstrip().startswith("#")):
            continue
        if not pending:
            start = number
        pending.append(line.rstrip("\n"))
        text = "\n".join(pending)
        if not text.lstrip().startswith("(") or open_parentheses(text) <= 0:
            yield start, text.strip()
            pending = []
    if pending:
        yield start, "\n".join(pending).strip()


@dataclass(frozen=True)
class SourceLine:
    """Where a command was read from: a file (resolved) and the line it starts on."""

    path: Path
    line: int

    def __str__(self) -> str:
        return f"{self.path}:{self.line}"


class SandboxError(GroundplanError, ValueError):
    """A ``source`` or ``export`` outside the folders a replay allows, or a ``source`` cycle."""


@dataclass
class _State:
    """What the console remembers between commands, beyond the Session."""

    last_plan: object = None           # the last PlanResult, from a mission or RMPL files
    last_plan_name: str = "main"
    vehicles: Path | None = None
    mission_count: int = 0
    execution: StepReport | Execution | None = None   # the last report, once it has started
    dispatched: dict[str, float] = field(default_factory=dict)   # event id -> when it happened
    trail: list = field(default_factory=list)   # the vehicle's positions as sampled, so far


class Console:
    """Runs the operator's commands against one Session.

    Parameters
    ----------
    session
        The Session to drive (a new one on ``world`` when None).
    world
        The world a new Session opens by default.
    runs
        The folder new run folders go into (``runs/N-action-target``); None lets the Session
        pick one under ``./runs/`` named for the time.
    base
        The folder relative paths in commands are read from (a session file's folder).
    confine
        When given, the only folders ``source`` may read from and ``export`` write into (a
        replay's sandbox: the session's folder and those its command line names).
    width
        The width of ``map`` pictures, in characters.

    Attributes
    ----------
    mission_stage
        How far one mission command goes: its trajectory, unless a face (the TUI) stops it
        sooner and runs the rest with ``finish_mission``.

    Examples
    --------
    >>> console = Console()
    >>> console.run("help quit").text
    'quit — leave the console (Ctrl-D too)\\n'
    >>> console.run("frobnicate").kind
    <OutcomeKind.ERROR: 'error'>
    """

    def __init__(self, session: Session | None = None, *, world: str | Path = "office",
                 runs: Path | None = None, base: Path | None = None,
                 confine: tuple[Path, ...] | None = None, width: int = 72) -> None:
        self.session = session or Session(world)
        self.runs = runs
        self.base = base or Path.cwd()
        self.confine = None if confine is None else tuple(p.resolve() for p in confine)
        self._reading: list[SourceLine] = []   # the files whose commands are running, outermost first
        self.width = width
        self.mission_stage = Stage.TRAJECTORY
        self.state = _State()
        self._verbs: dict[Verb, Callable[[Command], Outcome]] = {
            Verb.HELP: self._help, Verb.ASK: self._ask, Verb.RMPL: self._define,
            Verb.MISSION: self._mission, Verb.VERIFY: self._verify, Verb.PLAN: self._plan,
            Verb.EXPLAIN: self._explain, Verb.SHOW: self._show, Verb.EXECUTE: self._execute,
            Verb.STEP: self._step, Verb.RUN: self._run, Verb.PAUSE: self._pause,
            Verb.RESUME: self._resume, Verb.ABORT: self._abort, Verb.RESET: self._reset,
            Verb.LOAD: self._load, Verb.WORLD: self._world, Verb.EXPORT: self._export,
            Verb.MAP: self._map, Verb.SOURCE: self._source, Verb.QUIT: self._quit,
        }

    # ------------------------------------------------------------ the one entry point

    def run(self, text: str, *, at: SourceLine | None = None) -> Outcome:
        """Run one command; every failure is an Outcome, never an exception.

        ``at`` is the file and line the command was read from: a ``source`` of a file that is
        already being read is then a cycle, named by its chain of lines.
        """
        command = text.strip()
        if at is not None:
            self._reading.append(at)
        try:
            return self._dispatch(command)
        except GroundplanError as error:
            text = str(error)
            said = "error" in text.split("\n", 1)[0]
            return Outcome(command, OutcomeKind.ERROR, _line(text if said else f"error: {text}"))
        except OSError as error:
            where = f": {error.filename}" if error.filename else ""
            return Outcome(command, OutcomeKind.ERROR,
                           f"error: {error.strerror or error}{where}\n")
        except RecursionError:
            return Outcome(command, OutcomeKind.ERROR,
                           "error: the input nests too deeply to read\n")
        except Exception as error:  # the boundary: a bug must not end the operator's session
            return Outcome(command, OutcomeKind.INTERNAL, _internal(error))
        finally:
            if at is not None:
                self._reading.pop()

    def _dispatch(self, command: str) -> Outcome:
        if not command or command.startswith("#"):
            return Outcome(command, OutcomeKind.OK, "")
        try:
            parsed = parse_command(command)
        except CommandSyntaxError as error:
            raise _with_usage(error) from None
        return self._verbs[parsed.verb](parsed)

    # ------------------------------------------------------------ completion and views

    def vocabulary(self) -> Vocabulary:
        """The words of the commands, the domain and the current scene (for completion)."""
        return show.vocabulary(self.session,
                               tuple(c.name for c in COMMANDS
                                     if c.name.isalpha() and c.name != "ask"))

    def scene_outline(self) -> SceneOutline:
        """The current world as buildings -> rooms -> objects (loads the scene if needed)."""
        return show.scene_outline(self.session)

    def map_scene(self, *, regions: bool = True) -> mapview.MapScene:
        """What the map shows now: the last model, its trajectory, the path and the vehicle."""
        return show.map_scene(self.session, self.state.trail, regions=regions)

    def state_summary(self) -> ConsoleState:
        """What the session holds now, for ``show state`` and the TUI's header."""
        return show.state_of(self.session, self.state.vehicles, self.state.last_plan,
                             self.state.execution)

    # ------------------------------------------------------------ questions and RMPL

    def _ask(self, command: Command) -> Outcome:
        text = command.text
        try:
            answer = self.session.ask(parse_query(text))
        except CommandError as error:
            verb = text.split(" ")[0]
            # A sentence the grammar could only read as one long class name, or not at all
            # past its first word, is most likely a mistyped command.
            whole = error.column == 1 and error.width > len(verb)
            syntax = isinstance(error, CommandSyntaxError) and error.column > 1
            close = did_you_mean(verb.lower(), [c.name for c in COMMANDS if c.name.isalpha()],
                                 cutoff=0.75)
            note = ""
            if verb.lower() not in _QUESTION_WORDS and (whole or syntax):
                note = (f"  note: '{verb}' is not a command either"
                        + (f" (did you mean '{close}'?)" if close else "")
                        + "; 'help' lists the commands\n")
            return Outcome(text, OutcomeKind.ERROR, _line(str(error)) + note)
        return Outcome(text, OutcomeKind.OK, render.answer(answer), answer)

    def _define(self, command: Command) -> Outcome:
        names = [f for f in parse(command.text, "<console>").forms if hasattr(f, "name")]
        domain = self.session.define(command.text)
        return Outcome(command.source, OutcomeKind.OK, render.defined(names, domain), domain)

    # ------------------------------------------------------------ missions and plans

    def _mission_folder(self, mission: MissionCommand) -> Path | None:
        if self.runs is None:
            return None
        self.state.mission_count += 1
        name = f"{self.state.mission_count}-{mission.action.text}-{mission.target.text}"
        return self.runs / name.replace(" ", "-")

    def _run_mission(self, source: str, text: str, until: Stage) -> Outcome:
        mission = parse_mission(text)
        run = self.session.mission(mission, out=self._mission_folder(mission), until=until,
                                   vehicles=self.state.vehicles)
        self.state.last_plan, self.state.last_plan_name = run.plan, "main"
        self._forget_execution()
        kind = OutcomeKind.OK if run.feasible else OutcomeKind.INFEASIBLE
        return Outcome(source, kind, render.mission_run(run), run)

    def _mission(self, command: Command) -> Outcome:
        return self._run_mission(command.source, command.text, self.mission_stage)

    def finish_mission(self, *, on_stage: Callable[[Stage], None] | None = None,
                       cancelled: Callable[[], bool] | None = None) -> Outcome | None:
        """Run the last mission on from where its command stopped to its trajectory.

        One stage at a time (the safe regions, then the trajectory): ``on_stage`` hears of
        each before it starts, ``cancelled`` is asked between them (a stage under way always
        finishes). None when there is nothing left to run: no mission, an infeasible one, or
        one that has its trajectory, or when cancelled before any stage ran.
        """
        run = self.session.last_run
        if run is None or not run.feasible or run.trajectory is not None:
            return None
        ran = False
        for stage in (Stage.REGIONS, Stage.TRAJECTORY):
            if cancelled is not None and cancelled():
                break
            if on_stage is not None:
                on_stage(stage)
            run, ran = self.session.advance_mission(stage), True
            if not run.feasible:
                break
        if not ran:
            return None
        # the trajectory stage may move the plan's windows: 'show plan' and the TUI's plan
        # table give the plan the mission now has, as the REPL's whole mission does
        self.state.last_plan = run.plan
        kind = OutcomeKind.OK if run.feasible else OutcomeKind.INFEASIBLE
        return Outcome("mission", kind, render.later_stages(run), run)

    def _verify(self, command: Command) -> Outcome:
        verified = self.session.verify(parse_mission(command.text))
        return Outcome(command.source, OutcomeKind.OK, render.verified(verified), verified)

    def _plan(self, command: Command) -> Outcome:
        if command.text:
            return self._run_mission(command.source, command.text, Stage.PLAN)
        if command.paths:
            result = self.session.plan([self._path(p) for p in command.paths])
            self.state.last_plan, self.state.last_plan_name = result, "main"
        result = self.state.last_plan
        if result is None:
            raise SessionStateError(
                f"no plan yet: give a mission first, such as {MISSION_EXAMPLE}, or "
                "'plan FILE...'")
        kind = OutcomeKind.OK if result.status is PlanStatus.OK else OutcomeKind.INFEASIBLE
        return Outcome(command.source, kind,
                       render.plan_result(result, self.state.last_plan_name), result)

    def _explain(self, command: Command) -> Outcome:
        result = self.state.last_plan
        if result is None:
            raise SessionStateError("nothing to explain: no plan yet")
        if result.conflict is None:
            return Outcome(command.source, OutcomeKind.OK,
                           "the last plan is feasible: there is no conflict to explain\n")
        return Outcome(command.source, OutcomeKind.OK, render.explanation(result.conflict),
                       result.conflict)

    def _show(self, command: Command) -> Outcome:
        if command.topic is Topic.STATE:
            return Outcome(command.source, OutcomeKind.OK,
                           render.console_state(self.state_summary()))
        if command.topic is Topic.PLAN:
            return self._plan(dataclasses.replace(command, verb=Verb.PLAN))
        text, value = show.topic(self.session, command.topic)
        return Outcome(command.source, OutcomeKind.OK, text, value)

    # ------------------------------------------------------------ execution

    def _forget_execution(self) -> None:
        self.state.execution = None
        self.state.dispatched = {}
        self.state.trail = []

    def _record_step(self, report: StepReport) -> None:
        """Keep what the map and the plan table show of a step: its events, the path so far."""
        self.state.execution = report
        self.state.dispatched.update({e.id: e.time for e in report.events})
        self._trail(self.session.execution_record().samples)
        if not self.state.trail:
            self.state.trail = [report.state.position[:2]]

    def _record_execution(self, execution: Execution) -> None:
        """Keep what the map and the plan table show of a run: every event, the executed path."""
        self.state.execution = execution
        self.state.dispatched = {e.id: e.time for e in execution.events}
        self._trail(execution.samples)

    def _trail(self, samples: np.ndarray) -> None:
        self.state.trail = [row[1:3] for row in samples]

    def _started(self) -> None:
        if self.session.execution_state() is None:
            self._execute(parse_command("execute"))

    def _ended(self, text: str) -> tuple[OutcomeKind, str]:
        """The outcome's kind, and the summary and files once the execution is over."""
        run, state = self.session.last_run, self.session.execution_state()
        if state is None or state.status is ExecutionStatus.RUNNING:
            return OutcomeKind.OK, text
        execution = run.execution
        written = [n for n in ("execution.json", "executed.csv") if n in run.files]
        text += render.execution_summary(execution) + (
            f"wrote {run.out}: {', '.join(written)}\n" if written else "")
        return (OutcomeKind.OK if execution.succeeded else OutcomeKind.INFEASIBLE), text

    def _execute(self, command: Command) -> Outcome:
        seed, disturbances = command.number or 0, command.disturbances
        self.session.mission_model()
        report = self.session.execute(seed, disturbances)
        self._forget_execution()
        self._record_step(report)
        said = f", disturbances {' '.join(disturbances)}" if disturbances else ""
        return Outcome(command.source, OutcomeKind.OK,
                       f"execution ready (seed {seed}{said}): {report.remaining} events to "
                       f"dispatch; the vehicle is at ({report.state.position[0]:.2f}, "
                       f"{report.state.position[1]:.2f})\n", report)

    def _step(self, command: Command) -> Outcome:
        self._started()
        report = self.session.step(command.number or 1)
        self._record_step(report)
        kind, text = self._ended(render.execution_step(report)
                                 + f"t = {report.time:.2f} s, {report.remaining} events to go\n")
        return Outcome(command.source, kind, text, report)

    def _run(self, command: Command) -> Outcome:
        self._started()
        execution = self.session.run_execution()
        self._record_execution(execution)
        if execution.status is ExecutionStatus.RUNNING:
            paused = self.session.execution_state()
            return Outcome(command.source, OutcomeKind.OK,
                           f"paused at t = {paused.time:.2f} s: 'resume' goes on\n", execution)
        kind, text = self._ended("")
        return Outcome(command.source, kind, text, execution)

    def _pause(self, command: Command) -> Outcome:
        paused = self.session.pause()
        return Outcome(command.source, OutcomeKind.OK,
                       f"paused at t = {paused.time:.2f} s: a run stops after its current step; "
                       "'step' still works, 'resume' runs on\n", paused)

    def _resume(self, command: Command) -> Outcome:
        execution = self.session.resume()
        self._record_execution(execution)
        kind, text = self._ended("")
        return Outcome(command.source, kind, text, execution)

    def _abort(self, command: Command) -> Outcome:
        report = self.session.abort()
        self._record_step(report)
        kind, text = self._ended(render.execution_step(report)
                                 + render.not_run(self.session.execution_state().not_run))
        return Outcome(command.source, kind, text, report)

    # ------------------------------------------------------------ files and state

    def _path(self, text: str) -> Path:
        if "\0" in text:   # no file system takes one; open() would raise a bare ValueError
            raise GroundplanError(f"error: {text!r} cannot be a file name: it holds a NUL "
                                  "character")
        path = Path(os.path.expanduser(text))
        return path if path.is_absolute() else self.base / path

    def _world_name(self, text: str) -> str:
        """A built-in world's name as it is; a spark-dsg file read from the base folder."""
        if "/" in text or text.endswith((".json", ".sparkdsg")):
            return str(self._path(text))
        return text

    def _reset(self, command: Command) -> Outcome:
        self.session.reset()
        self.state = dataclasses.replace(_State(), vehicles=self.state.vehicles)
        return Outcome(command.source, OutcomeKind.OK,
                       "reset: no mission, no plan; the domain is the world's own again\n")

    def _load(self, command: Command) -> Outcome:
        kind, paths = command.topic, command.paths
        if kind is Topic.DOMAIN:
            domain = self.session.load_domain([self._path(p) for p in paths])
            return Outcome(command.source, OutcomeKind.OK, render.domain_summary(domain),
                           domain)
        if kind is Topic.VEHICLES:
            path = self._path(paths[0])
            fleet = self.session.read_vehicles(path)
            self.state.vehicles = path
            return Outcome(command.source, OutcomeKind.OK, render.fleet(fleet), fleet)
        world = self._world_name(paths[0]) if kind is Topic.WORLD else str(self._path(paths[0]))
        described = self.session.describe_world(world)
        self.session.world = world
        self._forget_execution()
        return Outcome(command.source, OutcomeKind.OK,
                       f"world: {os.path.basename(world)}\n"
                       + render.description(described, world), described)

    def _world(self, command: Command) -> Outcome:
        world = self._world_name(command.paths[0]) if command.paths else self.session.world
        described = self.session.describe_world(world)
        return Outcome(command.source, OutcomeKind.OK, render.description(described, str(world)),
                       described)

    def _export(self, command: Command) -> Outcome:
        folder = self._confined(self._path(command.paths[0]), "export")
        exported = self.session.export(folder, within=self.confine)
        notes = ""
        if exported.replaced:
            notes += "  note: these replace the earlier export there\n"
        if exported.outside:
            notes += f"  note: {exported.folder} is outside the working folder {Path.cwd()}\n"
        return Outcome(command.source, OutcomeKind.OK,
                       f"wrote {exported.folder}: {', '.join(p.name for p in exported.files)}\n"
                       + notes, exported)

    def _map(self, command: Command) -> Outcome:
        scene = self.map_scene(regions=command.topic is Topic.REGIONS)
        picture = mapview.draw(scene, self.width, max(8, self.width * 3 // 8))
        return Outcome(command.source, OutcomeKind.OK,
                       picture.text() + mapview.legend(picture), picture)

    def _confined(self, path: Path, verb: str) -> Path:
        """``path`` itself, when the sandbox (if any) holds it; else a SandboxError."""
        if self.confine is None:
            return path
        resolved = path.resolve()
        if any(resolved.is_relative_to(folder) for folder in self.confine):
            return path
        allowed = ", ".join(str(folder) for folder in self.confine)
        raise SandboxError(f"{verb} {path}: outside the folders this replay may use ({allowed}); "
                           "name its folder with --allow DIR")

    def _source(self, command: Command) -> Outcome:
        path = self._confined(self._path(command.paths[0]), "source")
        resolved = path.resolve()
        reading = [place.path for place in self._reading]
        if resolved in reading:
            raise SandboxError("source cycle: " + " -> ".join(str(p) for p in self._reading)
                               + f" -> {resolved}, which is already being read")
        lines = utf8_text(path.read_bytes(), str(path)).splitlines()
        texts, kind = [], OutcomeKind.OK
        for line, text in numbered_commands(lines):
            outcome = self.run(text, at=SourceLine(resolved, line))
            texts.append("".join(f"{line}\n" for line in prompt_lines(text)) + outcome.text)
            if outcome.kind is OutcomeKind.QUIT:
                break
            if not outcome.ok and kind is OutcomeKind.OK:
                kind = outcome.kind
        return Outcome(command.source, kind, "".join(texts))

    def _help(self, command: Command) -> Outcome:
        if command.subject is None:
            return Outcome(command.source, OutcomeKind.OK, render.command_list(COMMANDS))
        name = command.subject.lower()
        name = {"exit": "quit", "?": "help", "rmpl": "("}.get(name, name)
        info = _BY_NAME.get(name)
        if info is None:
            close = did_you_mean(name, [c.name for c in COMMANDS if c.name.isalpha()])
            raise SessionStateError(
                f"no command '{command.subject}'"
                + (f" (did you mean '{close}'?)" if close else "") + "; 'help' lists them")
        return Outcome(command.source, OutcomeKind.OK, render.command_help(info))

    def _quit(self, command: Command) -> Outcome:
        return Outcome(command.source, OutcomeKind.QUIT, "")


def _with_usage(error: CommandSyntaxError) -> CommandSyntaxError:
    """A command line's syntax error, with the usage of its command word when it has one."""
    word = error.text.split(" ", 1)[0].lower()
    info = _BY_NAME.get({"exit": "quit", "?": "help"}.get(word, word))
    if info is None:
        return error
    usage = f"usage: {info.usage} — {info.summary}"
    return CommandSyntaxError(error.message, error.text, error.column, error.width,
                              expected=error.expected,
                              hint=f"{error.hint}; {usage}" if error.hint else usage)


def _line(text: str) -> str:
    return text if text.endswith("\n") else text + "\n"


def prompt_lines(command: str) -> list[str]:
    r"""A command as a transcript writes it: ``> first line``, then ``... more`` lines.

    >>> prompt_lines("(defclass a ()\n  ())")
    ['> (defclass a ()', '...   ())']
    """
    first, *rest = command.split("\n")
    return [f"> {first}", *(f"... {line}" for line in rest)]


def _internal(error: BaseException) -> str:
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    fd, path = tempfile.mkstemp(prefix=f"groundplan-crash-{stamp}-", suffix=".txt")
    with os.fdopen(fd, "w") as handle:
        traceback.print_exception(error, file=handle)
    return (f"internal error: {type(error).__name__}: {error} (traceback written to {path}); "
            "the console goes on\n")

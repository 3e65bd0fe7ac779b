"""Session transcripts (``.session`` files): read them, run them, check them, rewrite them.

Owns the format and its normalisation rules, below. It runs commands through console.commands,
the same as the REPL, so a transcript shows exactly what an operator would see; it prints only
through the ``out`` stream it is given.

The format
----------
- ``> command`` starts a command; ``... more`` lines continue it (multi-line RMPL).
- The lines after a command, up to the next ``>`` line or ``#`` line, are the output it must
  produce. Text before the first ``>`` line is a preamble; ``#`` lines are comments anywhere.
- An output line that begins with ``>``, ``#``, ``...`` or ``\\`` is written with one more
  ``\\`` in front (the commands ``source`` echoes are output, not the transcript's commands).
- ``# requires: NAME [NAME...]`` in the preamble: the transcript needs the environment variables
  (upper case, such as ``GROUNDPLAN_CORPUS``); without them it is skipped, saying why. Commands
  may use ``$NAME`` or ``${NAME}`` of those variables only: no other is expanded. Relative
  paths are read from the transcript's folder.

The sandbox
-----------
A transcript is a script someone else may have written. Its ``source`` and ``export`` commands
reach only the transcript's folder and the folders the command line allows (``--allow DIR``);
a ``source`` of a file already being read is a cycle, named by its chain of file:line.

Normalisation, applied to the expected and the actual output alike before comparing
---------------------------------------------------------------------------------------
1. ANSI escape sequences are removed, and trailing spaces of every line.
2. Blank lines at the end of an output are dropped.
3. The temporary folder the replay's missions write into is written ``<runs>``; the
   transcript's folder ``<here>``; each required variable's value ``<NAME>``.
4. Times measured on the clock, ``NUMBER ms`` and ``in NUMBER s``, are written ``<ms>`` and
   ``in <s>``; the crash file of an internal error ``<crash-file>``.
5. An expected line written ``/regex/`` matches any actual line the regex matches whole.
No line is ever skipped.
"""

from __future__ import annotations

import difflib
import os
import re
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from console.commands import Console, Outcome, OutcomeKind, SourceLine, prompt_lines
from grammar.errors import GroundplanError, utf8_text

__all__ = ["Step", "Transcript", "TranscriptError", "StepResult", "Replay", "read_transcript",
           "parse_transcript", "normalise", "replay", "updated_text", "run_file"]

_ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")
_REQUIRES = re.compile(r"^#\s*requires:(.*)$")
_VARIABLE_NAME = re.compile(r"[A-Z_][A-Z0-9_]*")
_ESCAPED = (">", "#", "...", "\\")


class TranscriptError(GroundplanError, ValueError):
    """A ``.session`` file that does not follow the format."""


@dataclass(frozen=True)
class Step:
    """One command of a transcript, the output it must produce and the line it starts on."""

    command: str
    expected: str
    line: int


@dataclass(frozen=True)
class Transcript:
    """A parsed ``.session`` file: its preamble, its steps and the variables it needs."""

    path: Path
    preamble: str
    steps: tuple[Step, ...]
    requires: tuple[str, ...] = ()

    def missing(self) -> tuple[str, ...]:
        """The required environment variables that are unset here."""
        return tuple(name for name in self.requires if not os.environ.get(name))


def parse_transcript(text: str, path: Path = Path("<text>")) -> Transcript:
    """Read transcript text (the format is in this module's docstring).

    >>> t = parse_transcript("intro\\n> (defclass a ()\\n... ())\\ndefined\\n# note\\n> quit\\n")
    >>> [(s.command, s.expected, s.line) for s in t.steps]
    [('(defclass a ()\\n())', 'defined\\n', 2), ('quit', '', 6)]
    """
    preamble: list[str] = []
    requires: list[str] = []
    steps: list[Step] = []
    command: list[str] | None = None
    output: list[str] = []
    start = 0
    in_output = False

    def finish() -> None:
        if command is not None:
            steps.append(Step("\n".join(command), _join(output), start))

    for number, line in enumerate(text.splitlines(), 1):
        if line.startswith(">"):
            finish()
            command, output, start, in_output = [line[1:].strip()], [], number, False
        elif line.startswith("...") and command is not None and not in_output:
            command.append(line[4:] if line.startswith("... ") else line[3:])
        elif line.startswith("#"):
            if command is None:
                match = _REQUIRES.match(line)
                if match:
                    requires.extend(_required(match.group(1), path, number))
                preamble.append(line)
            else:
                in_output = True   # a comment ends the command's continuation lines too
        elif command is None:
            preamble.append(line)
        else:
            in_output = True
            line = line[1:] if line.startswith("\\") else line
            _check_pattern(line, path, number)
            output.append(line)
    finish()
    return Transcript(path, "\n".join(preamble), tuple(steps), tuple(requires))


def _required(text: str, path: Path, number: int) -> list[str]:
    names = text.replace(",", " ").split()
    bad = [name for name in names if not _VARIABLE_NAME.fullmatch(name)]
    if bad or not names:
        raise TranscriptError(
            f"{path}:{number}: error: '# requires:' names environment variables in upper case "
            f"(such as GROUNDPLAN_CORPUS), not {' '.join(bad) or 'nothing'}")
    return names


def _check_pattern(line: str, path: Path, number: int) -> None:
    if _is_pattern(line):
        try:
            re.compile(line[1:-1])
        except re.error as error:
            raise TranscriptError(f"{path}:{number}: error: invalid /regex/ expected line: "
                                  f"{error}") from None


def _is_pattern(line: str) -> bool:
    return len(line) > 1 and line.startswith("/") and line.endswith("/")


def _escaped(line: str) -> str:
    return "\\" + line if line.startswith(_ESCAPED) else line


def read_transcript(path: str | Path) -> Transcript:
    """Read a ``.session`` file (UTF-8: other bytes are an error naming their line)."""
    path = Path(path)
    return parse_transcript(utf8_text(path.read_bytes(), str(path)), path)


def expand(command: str, names: tuple[str, ...]) -> str:
    """``$NAME`` and ``${NAME}`` of the declared ``names`` replaced by their values; no other.

    >>> os.environ["GP_DOCTEST"] = "/data"
    >>> expand("load dsg $GP_DOCTEST/a.json ${HOME} $GP_DOCTESTS", ("GP_DOCTEST",))
    'load dsg /data/a.json ${HOME} $GP_DOCTESTS'
    """
    def value(match: re.Match) -> str:
        name = match.group(1) or match.group(2)
        return os.environ.get(name, "") if name in names else match.group(0)

    return re.sub(r"\$(?:\{([A-Za-z_][A-Za-z0-9_]*)\}|([A-Za-z_][A-Za-z0-9_]*))", value, command)


def _join(lines: list[str]) -> str:
    while lines and not lines[-1].strip():
        lines = lines[:-1]
    return "".join(f"{line}\n" for line in lines)


def normalise(text: str, replacements: dict[str, str]) -> str:
    """Apply rules 1 to 4 of the module docstring to one output."""
    text = _ANSI.sub("", text)
    for value, name in sorted(replacements.items(), key=lambda kv: -len(kv[0])):
        if value:
            text = text.replace(value, name)
    text = re.sub(r"\b\d+(\.\d+)? ms\b", "<ms>", text)
    text = re.sub(r"\bin \d+(\.\d+)? s\b", "in <s>", text)
    text = re.sub(r"\S*groundplan-crash-\S*\.txt", "<crash-file>", text)
    return _join([line.rstrip() for line in text.splitlines()])


def _matches(expected: str, actual: str) -> bool:
    want, got = expected.splitlines(), actual.splitlines()
    if len(want) != len(got):
        return False
    for w, g in zip(want, got):
        if _is_pattern(w):
            if not re.fullmatch(w[1:-1], g):
                return False
        elif w != g:
            return False
    return True


@dataclass(frozen=True)
class StepResult:
    """A step as it ran: the normalised output and the command's outcome."""

    step: Step
    actual: str
    outcome: Outcome

    @property
    def matches(self) -> bool:
        return _matches(self.step.expected, self.actual)


@dataclass(frozen=True)
class Replay:
    """A transcript run: each step's result, up to the first mismatch when checking."""

    transcript: Transcript
    results: tuple[StepResult, ...]

    @property
    def mismatch(self) -> StepResult | None:
        return next((r for r in self.results if not r.matches), None)

    def diff(self) -> str:
        """A unified diff of the first mismatch (empty when every step matched)."""
        bad = self.mismatch
        if bad is None:
            return ""
        name = f"{self.transcript.path}:{bad.step.line}"
        return (f"{name}: > {bad.step.command.splitlines()[0]}\n" + "".join(
            difflib.unified_diff(bad.step.expected.splitlines(True),
                                 bad.actual.splitlines(True),
                                 fromfile=f"{name} expected", tofile=f"{name} actual")))


def replay(transcript: Transcript, *, stop_at_mismatch: bool = False,
           on_step: Callable[[StepResult], None] | None = None,
           console: Console | None = None, allow: tuple[Path, ...] = ()) -> Replay:
    """Run a transcript's commands in a fresh console whose missions write to a temporary folder.

    Parameters
    ----------
    transcript
        What to run; its folder is where relative paths are read from.
    stop_at_mismatch
        Stop after the first step whose output differs from the expected.
    on_step
        Called after each step (``groundplan replay`` prints as it runs).
    console
        The console to run in (default: a new one on the office, confined to the transcript's
        folder and ``allow``).
    allow
        Folders besides the transcript's that its ``source`` and ``export`` may reach.
    """
    here = transcript.path.parent.resolve()
    origin = transcript.path.resolve()
    with tempfile.TemporaryDirectory(prefix="groundplan-replay-") as runs:
        console = console or Console(runs=Path(runs), base=here, confine=(here, *allow))
        replacements = {str(Path(runs).resolve()): "<runs>", runs: "<runs>", str(here): "<here>"}
        replacements.update({os.environ.get(n, ""): f"<{n}>" for n in transcript.requires})
        results: list[StepResult] = []
        for step in transcript.steps:
            outcome = console.run(expand(step.command, transcript.requires),
                                  at=SourceLine(origin, step.line))
            result = StepResult(step, normalise(outcome.text, replacements), outcome)
            results.append(result)
            if on_step is not None:
                on_step(result)
            if outcome.kind is OutcomeKind.QUIT or (stop_at_mismatch and not result.matches):
                break
    return Replay(transcript, tuple(results))


def updated_text(run: Replay) -> str:
    """The transcript's text with each step's expected output replaced by what it produced.

    The preamble, the comments and any steps after the last one run are kept as they were.
    """
    lines = run.transcript.path.read_text(encoding="utf-8").splitlines()
    by_line = {r.step.line: r for r in run.results}
    out: list[str] = []
    replacing = False
    for number, line in enumerate(lines, 1):
        if number in by_line:
            result = by_line[number]
            out.extend(prompt_lines(result.step.command))
            out.extend(_escaped(line) for line in result.actual.splitlines())
            replacing = True
        elif replacing and not line.startswith(("#", ">")):
            continue    # the old continuation and expected lines of the step just written
        else:
            replacing = False
            out.append(line)
    return "".join(f"{line}\n" for line in out)


def run_file(path: str | Path, out: TextIO, *, check: bool = False,
             update: bool = False, allow: tuple[str | Path, ...] = ()) -> int:
    """``groundplan replay FILE [--check] [--update] [--allow DIR]``; returns the exit code.

    Prints each command and its output as it runs; with ``check``, stops at the first mismatch
    and prints its unified diff (exit 1), and ends with one summary line either way; with
    ``update``, rewrites the file's expected output. A transcript that needs an unset variable
    is skipped (exit 0, saying why).

    Raises
    ------
    TranscriptError
        A file with no commands, an invalid ``/regex/`` line or ``# requires:`` line (exit 2).
    """
    transcript = read_transcript(path)
    if not transcript.steps:
        raise TranscriptError(f"{path}: error: no commands (a command line starts with '> ')")
    missing = transcript.missing()
    if missing:
        out.write(f"{path}: skipped: {', '.join(missing)} is unset "
                  "(this transcript needs it)\n")
        return 0

    def show(result: StepResult) -> None:
        out.write("".join(f"{line}\n" for line in prompt_lines(result.step.command)))
        out.write(result.actual)
        out.flush()

    run = replay(transcript, stop_at_mismatch=check and not update, on_step=show,
                 allow=tuple(Path(folder) for folder in allow))
    if update:
        from engine.session import Session   # the writer is the engine's: atomic, no input lost

        Session.write_text(Path(path), updated_text(run))
        out.write(f"updated {path}: {len(run.results)} commands\n")
        return 0
    if check:
        bad = run.mismatch
        total = len(transcript.steps)
        if bad is not None:
            out.write(run.diff())
            out.write(f"{path}: {total} commands, first difference at "
                      f"{path}:{bad.step.line}\n")
            return 1
        out.write(f"{path}: {total} commands, all as expected\n")
    return 0

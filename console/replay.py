"""Session transcripts (``.session`` files): read them, run them, check them, rewrite them.

Owns the format and its normalisation rules, below. It runs commands through console.commands,
the same as the REPL, so a transcript shows exactly what an operator would see; it prints only
through the ``out`` stream it is given.

The format
----------
- ``> command`` starts a command; ``... more`` lines continue it (multi-line RMPL).
- The lines after a command, up to the next ``>`` line or ``#`` line, are the output it must
  produce. Text before the first ``>`` line is a preamble; ``#`` lines are comments anywhere.
- ``# requires: NAME`` in the preamble: the transcript needs the environment variable NAME
  (``GROUNDPLAN_CORPUS``); without it the transcript is skipped, saying why. Paths in commands
  may use ``$NAME``; relative paths are read from the transcript's folder.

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

from console.commands import Console, Outcome, OutcomeKind, prompt_lines
from grammar.errors import GroundplanError

__all__ = ["Step", "Transcript", "TranscriptError", "StepResult", "Replay", "read_transcript",
           "parse_transcript", "normalise", "replay", "updated_text", "run_file"]

_ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")
_REQUIRES = re.compile(r"^#\s*requires:\s*([A-Z_][A-Z0-9_]*)\s*$")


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
                    requires.append(match.group(1))
                preamble.append(line)
            else:
                in_output = True   # a comment ends the command's continuation lines too
        elif command is None:
            preamble.append(line)
        else:
            in_output = True
            output.append(line)
    finish()
    return Transcript(path, "\n".join(preamble), tuple(steps), tuple(requires))


def read_transcript(path: str | Path) -> Transcript:
    """Read a ``.session`` file."""
    path = Path(path)
    return parse_transcript(path.read_text(encoding="utf-8"), path)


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
        if len(w) > 1 and w.startswith("/") and w.endswith("/"):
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
           console: Console | None = None) -> Replay:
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
        The console to run in (default: a new one on the office).
    """
    here = transcript.path.parent.resolve()
    with tempfile.TemporaryDirectory(prefix="groundplan-replay-") as runs:
        console = console or Console(runs=Path(runs), base=here, confine=(here,))
        replacements = {str(Path(runs).resolve()): "<runs>", runs: "<runs>", str(here): "<here>"}
        replacements.update({os.environ.get(n, ""): f"<{n}>" for n in transcript.requires})
        results: list[StepResult] = []
        for step in transcript.steps:
            outcome = console.run(os.path.expandvars(step.command))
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
            out.extend(result.actual.splitlines())
            replacing = True
        elif replacing and not line.startswith(("#", ">")):
            continue    # the old continuation and expected lines of the step just written
        else:
            replacing = False
            out.append(line)
    return "".join(f"{line}\n" for line in out)


def run_file(path: str | Path, out: TextIO, *, check: bool = False,
             update: bool = False) -> int:
    """``groundplan replay FILE [--check] [--update]``; returns the exit code.

    Prints each command and its output as it runs; with ``check``, stops at the first mismatch
    and prints its unified diff (exit 1); with ``update``, rewrites the file's expected output.
    A transcript that needs an unset variable is skipped (exit 0, saying why).
    """
    transcript = read_transcript(path)
    missing = transcript.missing()
    if missing:
        out.write(f"{path}: skipped: {', '.join(missing)} is unset "
                  "(this transcript needs it)\n")
        return 0

    def show(result: StepResult) -> None:
        out.write("".join(f"{line}\n" for line in prompt_lines(result.step.command)))
        out.write(result.actual)
        out.flush()

    run = replay(transcript, stop_at_mismatch=check and not update, on_step=show)
    if update:
        from engine.session import Session   # the writer is the engine's: atomic, no input lost

        Session.write_text(Path(path), updated_text(run))
        out.write(f"updated {path}: {len(run.results)} commands\n")
        return 0
    if check and run.mismatch is not None:
        out.write(run.diff())
        return 1
    return 0

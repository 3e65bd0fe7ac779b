"""The REPL (prompt_toolkit): one command per prompt, run by console.commands, its text printed.

Owns the terminal side only: completion from the command words, the domain and the scene; the
highlighting of commands, RMPL and node ids; input that continues while RMPL parentheses are open;
the history file in the user's state folder; Ctrl-C to cancel a line (or a running command), Ctrl-D
to leave; while a command works, the stage it is at on a line of its own (console.progress).
Piped input is read line by line the same way, each error naming its line (``<stdin>:3:``).
No reasoning happens here.
"""

from __future__ import annotations

import os
import re
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import TextIO

from prompt_toolkit import PromptSession
from prompt_toolkit.completion import CompleteEvent, Completer, Completion, PathCompleter
from prompt_toolkit.document import Document
from prompt_toolkit.filters import Condition
from prompt_toolkit.formatted_text import FormattedText
from prompt_toolkit.history import FileHistory, History
from prompt_toolkit.key_binding import KeyBindings
from prompt_toolkit.lexers import Lexer
from prompt_toolkit.shortcuts import print_formatted_text
from prompt_toolkit.styles import Style

from console.commands import Console, Outcome, OutcomeKind, numbered_commands, open_parentheses
from console.progress import ProgressLine
from console.show import Vocabulary
from grammar.command import next_words
from grammar.symbols import Word

__all__ = ["history_path", "ConsoleCompleter", "ConsoleLexer", "make_prompt", "loop",
           "located", "run_piped", "main"]

STYLE = Style.from_dict({
    "command": "bold ansiblue", "keyword": "ansimagenta", "string": "ansigreen",
    "number": "ansicyan", "node": "ansiyellow", "comment": "ansibrightblack",
    "paren": "ansibrightblack", "error": "ansired", "infeasible": "ansiyellow",
    "prompt": "bold",
})

# RMPL's form words (grammar.symbols, the parser's own), and the list form's words of a mission.
_KEYWORDS = frozenset({str(word).lstrip(":") for word in Word} | {"mission", "within", "any"})
_TOKENS = re.compile(r"""
    (?P<comment>;[^\n]*|\#[^\n]*)
  | (?P<string>"[^"\n]*"?|'[^'\n]*'?)
  | (?P<node>\b[A-Za-z]\(\d+\))
  | (?P<number>(?<![\w-])[+-]?\d+(\.\d+)?\b)
  | (?P<paren>[()\[\]])
  | (?P<word>:?[A-Za-z][\w-]*)
""", re.VERBOSE)


def history_path() -> Path:
    """``$XDG_STATE_HOME/groundplan/history``, else ``~/.local/state/groundplan/history``."""
    base = os.environ.get("XDG_STATE_HOME") or Path.home() / ".local" / "state"
    return Path(base) / "groundplan" / "history"


class ConsoleLexer(Lexer):
    """Colours command words, RMPL keywords, strings, numbers, node ids and comments."""

    def __init__(self, commands: Iterable[str]) -> None:
        self.commands = frozenset(commands)

    def lex_document(self, document: Document):
        lines = document.lines

        def line(number: int):
            text = lines[number]
            fragments, at = [], 0
            for match in _TOKENS.finditer(text):
                if match.start() > at:
                    fragments.append(("", text[at:match.start()]))
                kind = match.lastgroup
                word = match.group(0)
                if kind == "word":
                    first = number == 0 and not text[:match.start()].strip()
                    kind = ("command" if first and word in self.commands
                            else "keyword" if word.lstrip(":") in _KEYWORDS or
                            word.startswith(":") else "")
                fragments.append((f"class:{kind}" if kind else "", word))
                at = match.end()
            fragments.append(("", text[at:]))
            return fragments

        return line


class ConsoleCompleter(Completer):
    """Completes what fits where the cursor is: a command word, a topic, a path, a name.

    The words the grammar takes there come from grammar.command.next_words (the same grammar
    every face parses with); the domain's classes and actions and the scene's room types,
    rooms, objects and ids from the console's vocabulary, read again after every command
    (``refresh``).
    """

    def __init__(self, console: Console) -> None:
        self.console = console
        self.paths = PathCompleter(expanduser=True)
        self._vocabulary: Vocabulary | None = None

    def refresh(self) -> None:
        self._vocabulary = None

    @property
    def vocabulary(self) -> Vocabulary:
        if self._vocabulary is None:
            self._vocabulary = self.console.vocabulary()
        return self._vocabulary

    def _candidates(self, before: str) -> tuple[Iterable[str], bool]:
        """The words that fit after ``before`` (the grammar's keywords there, then the names
        of the domain or the scene when a name fits), and whether a path fits."""
        fits = next_words(before)
        v = self.vocabulary
        names: tuple[str, ...] = ()
        if fits.names:
            first = before.split(" ", 1)[0]
            if first in ("help", "?"):
                names = v.commands
            elif first in ("mission", "verify", "plan") or "[" in before:
                names = (*v.actions, *v.classes, *v.room_types)
            elif not before.strip():
                names = v.classes
            else:
                names = (*v.classes, *v.room_types, *v.rooms, *v.objects, *v.ids)
        return (*fits.keywords, *names), fits.paths

    def get_completions(self, document: Document, complete_event: CompleteEvent):
        text = document.text_before_cursor
        if "\n" in text or text.lstrip().startswith("("):
            return
        partial = "" if not text or text[-1].isspace() else text.split()[-1]
        before = text[:len(text) - len(partial)]
        stem = partial.lstrip("[\"'")
        # the list form's bracket is read, a name's opening quote is left to the name
        words, paths = self._candidates(before + partial[:len(partial) - len(stem)]
                                        .replace('"', "").replace("'", ""))
        if paths:
            yield from self.paths.get_completions(Document(partial), complete_event)
        seen = set()
        for word in words:
            if word.lower().startswith(stem.lower()) and word not in seen:
                seen.add(word)
                yield Completion(word, start_position=-len(stem), display=word)


def _bindings() -> KeyBindings:
    keys = KeyBindings()

    @Condition
    def inside_rmpl() -> bool:
        from prompt_toolkit.application import get_app

        text = get_app().current_buffer.text
        return text.lstrip().startswith("(") and open_parentheses(text) > 0

    @keys.add("enter", filter=inside_rmpl)
    def _(event) -> None:
        event.current_buffer.insert_text("\n")

    @keys.add("enter", filter=~inside_rmpl)
    def _(event) -> None:
        event.current_buffer.validate_and_handle()

    return keys


def make_prompt(console: Console, *, history: History | None = None, input=None,
                output=None) -> PromptSession:
    """The prompt: completion, highlighting, multi-line RMPL, history (default: the file)."""
    if history is None:
        path = history_path()
        path.parent.mkdir(parents=True, exist_ok=True)
        history = FileHistory(str(path))
    return PromptSession(
        message=FormattedText([("class:prompt", "groundplan> ")]), multiline=True,
        prompt_continuation=lambda width, line, wrap: "." * (width - 1) + " ",
        completer=ConsoleCompleter(console), complete_while_typing=False,
        lexer=ConsoleLexer(c for c in console.vocabulary().commands), style=STYLE,
        key_bindings=_bindings(), history=history, input=input, output=output,
        enable_history_search=True)


def _show(kind: OutcomeKind, text: str, output=None) -> None:
    style = {OutcomeKind.ERROR: "class:error", OutcomeKind.INTERNAL: "class:error",
             OutcomeKind.INFEASIBLE: "class:infeasible"}.get(kind, "")
    print_formatted_text(FormattedText([(style, text)]), end="", style=STYLE, output=output)


def _working(text: str, stream: TextIO | None) -> ProgressLine:
    """The progress line of a command that takes a while, labelled with its verb (the list
    form's is ``mission``, a typed RMPL form's ``rmpl``)."""
    words = text.split()
    first = words[0] if words else ""
    label = "mission" if first.startswith("[") else "rmpl" if first.startswith("(") else first
    if stream is None:
        return ProgressLine(sys.stdout, label, terminal=False)
    return ProgressLine(stream, label)


def loop(console: Console, prompt: PromptSession, output=None,
         progress: TextIO | None = None) -> int:
    """Read, run and print until ``quit`` or Ctrl-D; Ctrl-C cancels the line or the command.

    While a command runs, ``progress`` (a terminal; none by default) shows what it is doing:
    the mission's stage and the cover's count, as the TUI's status line does.
    """
    completer = prompt.completer
    while True:
        try:
            text = prompt.prompt()
        except KeyboardInterrupt:
            continue
        except EOFError:
            return 0
        try:
            with _working(text, progress):
                outcome = console.run(text)
        except KeyboardInterrupt:
            _show(OutcomeKind.ERROR, "cancelled\n", output)
            continue
        if isinstance(completer, ConsoleCompleter):
            completer.refresh()
        if outcome.kind is OutcomeKind.QUIT:
            return 0
        _show(outcome.kind, outcome.text, output)


# An error the console located in the command's own text (an RMPL form's <console>:LINE:COL).
_LOCATED = re.compile(r"<console>:(\d+):")


def located(outcome: Outcome, name: str, line: int) -> str:
    """An error's text led by the input line it came from, ``NAME:LINE: error: ...``; a line
    inside a multi-line command keeps its column: ``<console>:2:5:`` from line 7 is ``NAME:8:5:``.
    Any other outcome's text as it is."""
    text = outcome.text
    if outcome.kind not in (OutcomeKind.ERROR, OutcomeKind.INTERNAL):
        return text
    found = _LOCATED.match(text)
    if found:
        return f"{name}:{line + int(found.group(1)) - 1}:" + text[found.end():]
    return f"{name}:{line}: {text}"


def run_piped(console: Console, lines: Iterable[str], out: TextIO, *, name: str = "<stdin>",
              progress: TextIO | None = None) -> int:
    """Run commands read from a pipe; exit 0 unless a command failed (then 2, after the rest).

    Each error names the line its command starts on (``<stdin>:3: error: ...``); ``progress``
    (a terminal, such as stderr when it is one) shows what a long command is doing.
    """
    status = 0
    for line, text in numbered_commands(list(lines)):
        with _working(text, progress):
            outcome = console.run(text)
        if outcome.kind is OutcomeKind.QUIT:
            break
        out.write(located(outcome, name, line))
        out.flush()
        if outcome.kind in (OutcomeKind.ERROR, OutcomeKind.INTERNAL):
            status = 2
    return status


def main(world: str = "office") -> int:
    """``groundplan repl``: the prompt on a terminal, the same commands from a pipe."""
    console = Console(world=world)
    if not sys.stdin.isatty():
        return run_piped(console, sys.stdin, sys.stdout, progress=sys.stderr)
    print(f"groundplan console on {world}: 'help' lists the commands, Tab completes, "
          "Ctrl-D leaves.")
    with _working("world", sys.stdout):
        loaded = console.run("world")   # the scene, loaded now, gives completion its names
    if loaded.kind is not OutcomeKind.OK:
        _show(loaded.kind, loaded.text)
    return loop(console, make_prompt(console), progress=sys.stdout)

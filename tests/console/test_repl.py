"""The REPL through prompt_toolkit's pipe input (completion, multi-line RMPL, history, Ctrl-C and
Ctrl-D), piped standard input, and the real `groundplan repl` in a pseudo-terminal.
"""

from __future__ import annotations

import io
import os
import pty
import select
import subprocess
import sys
import time
from pathlib import Path

import pytest
from prompt_toolkit.application import create_app_session
from prompt_toolkit.completion import CompleteEvent
from prompt_toolkit.document import Document
from prompt_toolkit.history import FileHistory, InMemoryHistory
from prompt_toolkit.input import create_pipe_input
from prompt_toolkit.output import DummyOutput

from console import repl
from console.commands import Console
from engine.session import Session


@pytest.fixture()
def console(coarse_office_file, coarse_office_index, tmp_path) -> Console:
    session = Session(str(coarse_office_file))
    session.scenes[str(coarse_office_file)] = coarse_office_index
    return Console(session, runs=tmp_path / "runs", base=tmp_path)


def _complete(console: Console, text: str) -> list[str]:
    completer = repl.ConsoleCompleter(console)
    return [c.text for c in completer.get_completions(Document(text), CompleteEvent())]


def test_completion_offers_commands_topics_and_load_kinds(console):
    assert "show" in _complete(console, "sh")
    # the topics first, then the classes: 'show plants in hallway' is a question
    after_show = _complete(console, "show ")
    assert after_show[:6] == ["plan", "rmpl", "tpn", "model", "regions", "state"]
    assert "plant" in after_show[6:]
    assert sorted(_complete(console, "load d")) == ["domain", "dsg"]
    assert _complete(console, "map ") == ["regions"]
    assert {"run", "resume", "reset"} <= set(_complete(console, "help r"))


def test_completion_takes_its_words_from_the_command_grammar(console):
    """The first word offered on an empty line is any the command grammar starts a line with."""
    from grammar.command import command_words

    offered = _complete(console, "")
    assert set(command_words()) <= set(offered)
    assert {"step", "load", "where", "plant"} <= set(offered)


def test_completion_knows_the_domain_and_the_scene(console, coarse_office_index):
    names = _complete(console, "where is plant-1")
    assert set(names) == {n for n in coarse_office_index.by_name if n.startswith("plant-1")}
    assert "move-and-water" in _complete(console, "mission robot move-and")
    assert "hallway" in _complete(console, "plants in hall")
    assert "O(70)" in _complete(console, "where is O(7")


def test_completion_inside_the_list_form_keeps_the_quote(console):
    completer = repl.ConsoleCompleter(console)
    (only,) = [c for c in completer.get_completions(Document('["robot", "move-and-wa'),
                                                     CompleteEvent())]
    assert only.text == "move-and-water" and only.start_position == -len("move-and-wa")


def test_completion_of_paths_after_load_kind(console, tmp_path, monkeypatch):
    (tmp_path / "fleet.yaml").write_text("")
    monkeypatch.chdir(tmp_path)
    assert "fleet.yaml" in _complete(console, "load vehicles fl") or \
        "eet.yaml" in _complete(console, "load vehicles fl")


def _prompt(console, inp, history=None):
    return repl.make_prompt(console, history=history or InMemoryHistory(), input=inp,
                            output=DummyOutput())


def test_multi_line_rmpl_continues_until_the_parentheses_balance(console):
    with create_pipe_input() as inp:
        inp.send_text("(defclass gadget ()\r  ())\r")
        assert _prompt(console, inp).prompt() == "(defclass gadget ()\n  ())"


def test_a_command_ends_at_enter(console):
    with create_pipe_input() as inp:
        inp.send_text("plants in hallway?\r")
        assert _prompt(console, inp).prompt() == "plants in hallway?"


def test_the_loop_runs_commands_survives_errors_and_leaves_on_ctrl_d(console):
    out = io.StringIO()
    with create_pipe_input() as inp, create_app_session(input=inp, output=DummyOutput()):
        inp.send_text("frobnicate\rplants in kitchen?\r\x03(defclass gadget ()\r())\r\x04")
        from prompt_toolkit.output.plain_text import PlainTextOutput

        code = repl.loop(console, _prompt(console, inp), output=PlainTextOutput(out))
    text = out.getvalue()
    assert code == 0
    assert "error: no class 'frobnicate'" in text
    assert "plant-10" in text and "defined: class gadget" in text
    assert "gadget" in console.session.domain().classes


def test_history_is_written_to_the_file_and_recalled(console, tmp_path):
    path = tmp_path / "history"
    with create_pipe_input() as inp:
        inp.send_text("plants in kitchen?\r")
        _prompt(console, inp, FileHistory(str(path))).prompt()
    with create_pipe_input() as inp:
        inp.send_text("\x1b[A\r")     # up arrow recalls it in a new session
        assert _prompt(console, inp, FileHistory(str(path))).prompt() == "plants in kitchen?"
    assert "plants in kitchen?" in path.read_text()


def test_history_lives_in_the_xdg_state_folder(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path))
    assert repl.history_path() == tmp_path / "groundplan" / "history"


def test_the_lexer_colours_commands_rmpl_and_node_ids():
    lexer = repl.ConsoleLexer(["map", "show"])
    line = lexer.lex_document(Document('show (define-control-program p () "x" 12) R(2)'))(0)
    styles = {text: style for style, text in line}
    assert styles["show"] == "class:command"
    assert styles["define-control-program"] == "class:keyword"
    assert styles['"x"'] == "class:string" and styles["12"] == "class:number"
    assert styles["R(2)"] == "class:node"


def test_piped_input_runs_every_command_and_reports_failure(console):
    out = io.StringIO()
    code = repl.run_piped(console, ["plants in kitchen?\n", "(defclass g ()\n", " ())\n",
                                    "nonsense words\n", "help quit\n"], out)
    assert code == 2
    assert "plant-10" in out.getvalue() and "quit — leave" in out.getvalue()


def test_piped_errors_name_the_line_they_came_from(console):
    out = io.StringIO()
    lines = ["plants in kitchen?\n", "\n", "frobnicate\n", "(defclass g ()\n",
             " (x :initform)))\n", "help zzz\n", "help quit\n"]
    assert repl.run_piped(console, lines, out) == 2
    text = out.getvalue()
    assert "<stdin>:3: error: no class 'frobnicate'" in text
    # an RMPL form's own line (its second) is the input's fifth, the column kept
    assert "<stdin>:5:5: error: unexpected :initform" in text
    assert "<stdin>:6: error: no command 'zzz'" in text
    assert "<stdin>:1" not in text and "<stdin>:7" not in text   # answers are not errors
    assert "<console>" not in text


def test_a_piped_file_is_named_as_given(console):
    out = io.StringIO()
    repl.run_piped(console, ["help\n", "frobnicate\n"], out, name="script.txt")
    assert "script.txt:2: error:" in out.getvalue()


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_the_loop_shows_what_a_mission_is_doing_then_only_its_answer(console):
    """On a terminal the stages of a mission are drawn on a line of their own while it runs,
    and erased before its answer is printed (the answer itself is the same as without)."""
    from prompt_toolkit.output.plain_text import PlainTextOutput

    out, progress = io.StringIO(), _Terminal()
    mission = "plan mission robot move-and-water plant hallway within 0..3600"
    with create_pipe_input() as inp, create_app_session(input=inp, output=DummyOutput()):
        inp.send_text(mission + "\r\x04")
        assert repl.loop(console, _prompt(console, inp), output=PlainTextOutput(out),
                         progress=progress) == 0
    label = "plan"
    # the stages, in order, each as a line (a slow machine adds "working" and ticks between)
    stages = [d.removeprefix(f"{label}: ").rsplit(" (", 1)[0]
              for d in progress.getvalue().split("\r\x1b[K") if d]
    stages = [s for i, s in enumerate(stages) if s != "working" and s not in stages[:i]]
    assert stages == ["verifying and grounding", "planning"]
    assert progress.getvalue().endswith("\r\x1b[K")    # erased before the answer
    assert "plan: ok" in out.getvalue() and "planning" not in out.getvalue()


def test_piped_commands_show_their_progress_on_a_terminal_only(console):
    mission = ["plan mission robot move-and-water plant hallway within 0..3600\n"]
    out, progress = io.StringIO(), _Terminal()
    repl.run_piped(console, mission, out, progress=progress)
    assert "planning" in progress.getvalue() and "planning" not in out.getvalue()
    quiet = io.StringIO()
    repl.run_piped(console, mission, io.StringIO(), progress=quiet)
    assert quiet.getvalue() == ""


class _Pty:
    """The parent side of a pseudo-terminal, read up to a marker at a time; what came after the
    marker in the same read is kept for the next (an answer and the prompt after it often come
    in one chunk)."""

    def __init__(self, fd: int) -> None:
        self.fd, self.pending = fd, b""

    def until(self, marker: bytes, timeout: float = 180.0) -> bytes:
        end = time.monotonic() + timeout
        while marker not in self.pending:
            left = end - time.monotonic()
            if left <= 0:
                raise AssertionError(f"no {marker!r} in {self.pending[-2000:]!r}")
            ready, _, _ = select.select([self.fd], [], [], left)
            if ready:
                try:
                    chunk = os.read(self.fd, 65536)
                except OSError:
                    break
                if not chunk:
                    break
                self.pending += chunk
        cut = self.pending.find(marker) + len(marker) if marker in self.pending else \
            len(self.pending)
        seen, self.pending = self.pending[:cut], self.pending[cut:]
        return seen


def _drain(fd: int, timeout: float = 120.0) -> None:
    """Read until the child closes its side of the terminal (it has left)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        ready, _, _ = select.select([fd], [], [], 0.5)
        if ready:
            try:
                if not os.read(fd, 65536):
                    return
            except OSError:
                return


@pytest.mark.slow
def test_the_real_groundplan_repl_in_a_pseudo_terminal(coarse_office_file, tmp_path):
    env = dict(os.environ, XDG_STATE_HOME=str(tmp_path), PROMPT_TOOLKIT_NO_CPR="1",
               TERM="xterm", COLUMNS="100", LINES="30")
    parent, child = pty.openpty()
    process = subprocess.Popen(
        [sys.executable, "-m", "console.cli", "repl", "--world", str(coarse_office_file)],
        stdin=child, stdout=child, stderr=child, env=env, cwd=tmp_path,
        close_fds=True)
    os.close(child)
    try:
        terminal = _Pty(parent)
        terminal.until(b"groundplan>", timeout=180)   # a cold start on a busy machine
        os.write(parent, b"plants in kitchen?\r")
        assert b"plant-10" in terminal.until(b"plant-10")
        terminal.until(b"groundplan>")
        os.write(parent, b"frobnicate\r")
        assert b"error" in terminal.until(b"frobnicate'")
        terminal.until(b"groundplan>")
        os.write(parent, b"\x04")
        _drain(parent)
        assert process.wait(timeout=120) == 0
    finally:
        if process.poll() is None:
            process.kill()
        os.close(parent)
    assert "plants in kitchen?" in (Path(tmp_path) / "groundplan" / "history").read_text()

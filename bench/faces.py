"""The console's faces, timed as an operator feels them (DESIGN.md's targets, issues 13 and 20).

- ``tui-first-frame``: ``groundplan tui`` as a whole process in a pseudo-terminal (140 x 45), from
  exec to its first frame on the terminal (the command line's placeholder drawn); beside it a
  bare ``python -c pass``, the floor any process starts from. Target under 1 s on a quiet
  machine.
- ``tui-quit``: the same process, once its engine has imported (numpy, shapely, yaml mapped)
  and its world is loading on the engine thread, from ``quit`` typed (and Enter) to the
  process's exit; target under 0.5 s.
- ``tui-first-screen``: a new TUI on the office (world in the user cache) until its first screen
  is drawn and the scene tree is filled, then closed; target under 1.5 s.
- ``tui-step``: one ``step`` typed into a live TUI until the screen shows it: the engine's
  step (dispatch, tracking, simulation up to the next event) and the screen's update; target
  under 100 ms. Baseline: the same steps through the command layer alone (the engine's share).
- ``tui-redraw``: the screen's share alone: the panes updated from a step's result, as a step
  does (its plan-table statuses rewritten, a new map scene drawn over the cached layers, the
  log written), with no engine work; the time from the result to the refresh that shows it.
- ``repl-query``: a question read by the REPL's prompt from pipe input, answered and printed;
  target under 50 ms. Baseline: the same question through the command layer alone.
"""

from __future__ import annotations

import asyncio
import atexit
import concurrent.futures
import fcntl
import os
import pty
import re
import select
import struct
import subprocess
import sys
import tempfile
import termios
import threading
import time
from pathlib import Path

from textual import on

from bench.harness import Case, register
from console.commands import Console, Outcome
from console.tui import CommandDone, GroundplanApp
from grammar.symbols import MISSION_EXAMPLE

_QUESTION = "plants in hallways?"
_SIZE = (140, 45)


def _office_console() -> Console:
    console = Console(runs=Path(tempfile.mkdtemp(prefix="groundplan-bench-runs-")))
    console.session.scene()   # the world from the cache, outside the timing
    return console


def _own_terminal() -> None:
    """In the child: a session of its own whose controlling terminal is the pty (its stdin),
    as a terminal emulator sets it up."""
    os.setsid()
    fcntl.ioctl(0, termios.TIOCSCTTY, 0)


class _TerminalProcess:
    """``groundplan tui`` in a pseudo-terminal of ``_SIZE``, read until it has drawn a text."""

    _PLACEHOLDER = b"a question, a mission or a command"

    def __init__(self, folder: str) -> None:
        master, slave = pty.openpty()
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", _SIZE[1], _SIZE[0], 0, 0))
        env = dict(os.environ, TERM="xterm-256color", COLUMNS=str(_SIZE[0]),
                   LINES=str(_SIZE[1]))
        self.master, self.seen = master, b""
        self.process = subprocess.Popen([sys.executable, "-m", "console.cli", "tui"],
                                        stdin=slave, stdout=slave, stderr=slave, cwd=folder,
                                        env=env, preexec_fn=_own_terminal)
        os.close(slave)

    def wait_for(self, text: bytes, timeout: float = 120.0) -> None:
        """Read the terminal until ``text`` has been drawn (or the process ended, or
        ``timeout`` seconds passed: a bound for a broken case, not a measure)."""
        deadline = time.monotonic() + timeout
        while text not in self.seen:
            left = deadline - time.monotonic()
            ready, _, _ = select.select([self.master], [], [], max(left, 0))
            if not ready:
                self.close()
                shown = re.sub(rb"\x1b\[[0-9;?]*[A-Za-z]", b" ", self.seen)[-300:]
                raise TimeoutError(f"no {text!r} on the terminal after {timeout} s; it "
                                   f"showed last: {shown.decode(errors='replace')}")
            try:
                chunk = os.read(self.master, 65536)
            except OSError:   # the process closed the terminal
                chunk = b""
            if not chunk:
                raise RuntimeError(f"the TUI ended before drawing {text!r}")
            self.seen = self.seen[-4096:] + chunk

    def first_frame(self) -> None:
        self.wait_for(self._PLACEHOLDER)

    def wait_mapped(self, names: tuple[str, ...], timeout: float = 120.0) -> None:
        """Drain the terminal until the process has mapped a library of each of ``names``."""
        deadline = time.monotonic() + timeout
        maps = Path(f"/proc/{self.process.pid}/maps")
        while not all(name in maps.read_text(errors="replace") for name in names):
            if time.monotonic() > deadline:
                self.close()
                raise TimeoutError(f"the TUI did not load {', '.join(names)} in {timeout} s")
            ready, _, _ = select.select([self.master], [], [], 0.05)
            if ready:
                try:
                    os.read(self.master, 65536)
                except OSError:
                    pass

    def type(self, text: str) -> None:
        os.write(self.master, text.encode())

    def wait_exit(self) -> None:
        """Drain the terminal (a full one would hold the process) until the process ends."""
        while self.process.poll() is None:
            ready, _, _ = select.select([self.master], [], [], 0.01)
            if ready:
                try:
                    os.read(self.master, 65536)
                except OSError:
                    pass
        self.close()

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
        self.process.wait()
        try:
            os.close(self.master)
        except OSError:
            pass


class _Processes:
    """The TUI processes a case starts: each ready before its timed run, all gone at exit."""

    def __init__(self) -> None:
        self.folder = tempfile.mkdtemp(prefix="groundplan-bench-tui-")
        self.current: _TerminalProcess | None = None
        atexit.register(self.close)

    def start(self) -> _TerminalProcess:
        self.close()
        self.current = _TerminalProcess(self.folder)
        return self.current

    def close(self) -> None:
        if self.current is not None:
            self.current.close()
            self.current = None


@register("tui-first-frame", repeat=5)
def tui_first_frame() -> Case:
    _office_console()    # the world in the cache, as after the first use
    processes = _Processes()
    return Case(size=f"groundplan tui, exec to first frame, {_SIZE[0]} x {_SIZE[1]} cells",
                run=lambda: processes.start().first_frame(), prepare=processes.close,
                baseline_name="python -c pass",
                baseline=lambda: subprocess.run([sys.executable, "-c", "pass"], check=False))


@register("tui-quit", repeat=5)
def tui_quit() -> Case:
    _office_console()
    processes = _Processes()

    def ready() -> None:
        # The engine's imports read from outside (the process's mapped libraries): in a bare
        # pseudo-terminal, which answers none of Textual's queries, the screen now and then
        # stops after its first frame (main's TUI's too), so the screen cannot say it.
        terminal = processes.start()
        terminal.first_frame()
        terminal.wait_mapped(("_multiarray_umath", "shapely", "_yaml"))

    def quit_() -> None:
        terminal = processes.current
        terminal.type("quit\r")
        terminal.wait_exit()

    return Case(size="groundplan tui, 'quit' and Enter to the process's exit", run=quit_,
                prepare=ready)


async def _first_screen() -> None:
    app = GroundplanApp(Console())
    async with app.run_test(size=_SIZE) as pilot:
        await pilot.pause()
        while app.working:
            await asyncio.sleep(0.005)
        await pilot.pause()


@register("tui-first-screen", repeat=5)
def tui_first_screen() -> Case:
    _office_console()    # builds the world into the cache once if it is not there yet
    return Case(size="office, 140 x 45 cells", run=lambda: asyncio.run(_first_screen()))


class _TimedApp(GroundplanApp):
    """The TUI, telling when the screen has been drawn after a command's result arrived."""

    def __init__(self, console: Console) -> None:
        super().__init__(console)
        self.drawn = asyncio.Event()   # bound to the app's loop when first awaited

    @on(CommandDone)
    def _after_result(self, message: CommandDone) -> None:
        # Textual runs the app's own CommandDone handler as well; the refresh follows both.
        # A command's echo comes first, with no outcome: the result is what is timed.
        if message.outcome is not None:
            self.call_after_refresh(self.drawn.set)


class _LiveApp:
    """A TUI kept running (under Pilot) on an event loop of its own thread, one command at a time.

    One task holds the app (Textual keeps the active app in that task's context) and takes
    commands from a queue; ``command`` returns when the screen shows the result: the time from
    the command line's Enter to the refresh after the result, without Pilot's idle waits.
    """

    def __init__(self, app: _TimedApp) -> None:
        self.app = app
        self.loop = asyncio.new_event_loop()
        self.requests: asyncio.Queue | None = None
        ready = concurrent.futures.Future()
        threading.Thread(target=self.loop.run_until_complete, args=(self._serve(ready),),
                         daemon=True).start()
        ready.result()

    async def _serve(self, ready: concurrent.futures.Future) -> None:
        self.requests = asyncio.Queue()
        async with self.app.run_test(size=_SIZE):
            while self.app.working:
                await asyncio.sleep(0.005)
            ready.set_result(None)
            while True:
                text, done, outcome = await self.requests.get()
                self.app.drawn.clear()
                if outcome is not None:   # a result arrives, as from the engine thread
                    self.app.post_message(CommandDone(outcome, self.app.panes_now()))
                else:
                    self.app.run_command(text)      # what Enter on the command line does
                await self.app.drawn.wait()
                while self.app.working:   # a mission's later stages
                    await asyncio.sleep(0.005)
                done.set_result(None)

    def command(self, text: str) -> None:
        """Type ``text`` and Enter; return when the screen shows the result (and any work the
        command started in the background, a mission's regions and trajectory, is done)."""
        done = concurrent.futures.Future()
        self.loop.call_soon_threadsafe(self.requests.put_nowait, (text, done, None))
        done.result()

    def show(self, outcome: Outcome) -> None:
        """Hand the screen a command's result, as the engine thread does; return when it
        shows it."""
        done = concurrent.futures.Future()
        self.loop.call_soon_threadsafe(self.requests.put_nowait, (outcome.command, done,
                                                                  outcome))
        done.result()


@register("tui-step", repeat=10)
def tui_step() -> Case:
    console = _office_console()
    live = _LiveApp(_TimedApp(console))
    live.command(MISSION_EXAMPLE)
    live.command("execute")   # the mission has 13 dispatch instants: every timed step is real
    alone = _office_console()
    alone.run(MISSION_EXAMPLE)
    alone.run("execute")
    return Case(size="'step' in the plant mission (engine and screen), 140 x 45 cells",
                run=lambda: live.command("step"),
                baseline_name="the engine's share: the command layer alone",
                baseline=lambda: alone.run("step"))


@register("tui-redraw", repeat=20)
def tui_redraw() -> Case:
    console = _office_console()
    live = _LiveApp(_TimedApp(console))
    live.command(MISSION_EXAMPLE)
    live.command("execute")
    steps = [console.run("step") for _ in range(12)]   # the results a run's steps hand over
    results = iter(steps * 2)

    def redraw() -> None:
        outcome = next(results)
        console.state.execution = outcome.value   # a new execution report: its statuses shown
        live.show(outcome)

    return Case(size="the panes updated from a step's result (no engine), 140 x 45 cells",
                run=redraw)


@register("repl-query", repeat=50)
def repl_query() -> Case:
    from prompt_toolkit.history import InMemoryHistory
    from prompt_toolkit.input import create_pipe_input
    from prompt_toolkit.output import DummyOutput

    from console import repl

    console = _office_console()
    console.run(_QUESTION)   # the parser is built once per process, not per question
    output = DummyOutput()
    opened = create_pipe_input()   # kept open for the process: the case is one prompt's reading
    pipe = opened.__enter__()
    prompt = repl.make_prompt(console, history=InMemoryHistory(), input=pipe, output=output)

    def ask(_open=opened) -> None:   # holding the context keeps the pipe open
        pipe.send_text(_QUESTION + "\r")
        outcome = console.run(prompt.prompt())
        repl._show(outcome.kind, outcome.text, output)

    return Case(size=f"'{_QUESTION}' on the office", run=ask,
                baseline_name="command layer alone", baseline=lambda: console.run(_QUESTION))

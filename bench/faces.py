"""The console's faces, timed as an operator feels them (DESIGN.md's targets, issue 13 section 7).

- ``tui-first-screen``: a new TUI on the office (world in the user cache) until its first screen
  is drawn and the scene tree is filled, then closed; target under 1.5 s.
- ``tui-step``: one ``step`` typed into a live TUI until the screen shows it: the engine's
  step (dispatch, tracking, simulation up to the next event) and the screen's update.
- ``tui-redraw``: the screen's share alone: a command whose result refills the plan table's
  statuses and redraws the map, as a step does, with next to no engine work; target under
  100 ms for the update.
- ``repl-query``: a question read by the REPL's prompt from pipe input, answered and printed;
  target under 50 ms. Baseline: the same question through the command layer alone.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import tempfile
import threading
from pathlib import Path

from textual import on

from bench.harness import Case, register
from console.commands import Console
from console.tui import CommandDone, GroundplanApp

_MISSION = '["robot", "move-and-water", "plant", "hallway", (0,3600)]'
_QUESTION = "plants in hallways?"
_SIZE = (140, 45)


def _office_console() -> Console:
    console = Console(runs=Path(tempfile.mkdtemp(prefix="groundplan-bench-runs-")))
    console.session.scene()   # the world from the cache, outside the timing
    return console


async def _first_screen() -> None:
    app = GroundplanApp(Console())
    async with app.run_test(size=_SIZE) as pilot:
        await pilot.pause()
        await app.workers.wait_for_complete()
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
        # Textual runs the app's own CommandDone handler as well; the refresh follows both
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
            await self.app.workers.wait_for_complete()
            ready.set_result(None)
            while True:
                text, done, redraw = await self.requests.get()
                if redraw:   # as a step would: the plan table refilled, the map redrawn
                    self.app._shown = (None, None, None)
                self.app.drawn.clear()
                self.app.run_command(text)      # what Enter on the command line does
                await self.app.drawn.wait()
                done.set_result(None)

    def command(self, text: str, redraw: bool = False) -> None:
        done = concurrent.futures.Future()
        self.loop.call_soon_threadsafe(self.requests.put_nowait, (text, done, redraw))
        done.result()


@register("tui-step", repeat=10)
def tui_step() -> Case:
    console = _office_console()
    live = _LiveApp(_TimedApp(console))
    live.command(_MISSION)
    live.command("execute")   # the mission has 13 dispatch instants: every timed step is real
    return Case(size="'step' in the plant mission (engine and screen), 140 x 45 cells",
                run=lambda: live.command("step"))


@register("tui-redraw", repeat=20)
def tui_redraw() -> Case:
    console = _office_console()
    live = _LiveApp(_TimedApp(console))
    live.command(_MISSION)
    live.command("step 3")
    return Case(size="the plan table and map redrawn after a command, 140 x 45 cells",
                run=lambda: live.command("show state", redraw=True))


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

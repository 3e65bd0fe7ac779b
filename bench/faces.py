"""The console's faces, timed as an operator feels them (DESIGN.md's targets, issue 13 section 7).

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
import concurrent.futures
import tempfile
import threading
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
                text, done, outcome = await self.requests.get()
                self.app.drawn.clear()
                if outcome is not None:   # a result arrives, as from the worker
                    self.app.post_message(CommandDone(outcome))
                else:
                    self.app.run_command(text)      # what Enter on the command line does
                await self.app.drawn.wait()
                while self.app.stage or any(not w.is_finished for w in self.app.workers):
                    await self.app.workers.wait_for_complete()   # a mission's later stages
                    await asyncio.sleep(0.01)
                done.set_result(None)

    def command(self, text: str) -> None:
        """Type ``text`` and Enter; return when the screen shows the result (and any work the
        command started in the background, a mission's regions and trajectory, is done)."""
        done = concurrent.futures.Future()
        self.loop.call_soon_threadsafe(self.requests.put_nowait, (text, done, None))
        done.result()

    def show(self, outcome: Outcome) -> None:
        """Hand the screen a command's result, as its worker does; return when it shows it."""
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

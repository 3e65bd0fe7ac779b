"""The full-screen console (Textual): what `groundplan` opens.

Owns the screen: the map pane (console.mapview's braille cells, coloured by layer; zoom and
pan), the plan table, the scene tree, the log, the command line with completion, the footer's
keys of the focused pane, the keys screen (``?``, F1), the viewer of long results and the
command palette. Every command runs through console.commands on one engine thread, in the order
typed, so the screen never waits for the engine; Escape cancels the wait (the engine finishes
the step it is in, and its text is dropped). It decides nothing itself.

The first frame is drawn before the engine is imported: the command layer, the world and the
completion's vocabulary load on the engine thread, with their stage on the status line. That
thread is a daemon and quitting never waits for it.
"""

from __future__ import annotations

import asyncio
import functools
import os
import queue
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from rich.segment import Segment
from rich.style import Style
from rich.text import Text
from textual import events, on
from textual.app import App, ComposeResult
from textual.binding import Binding
from textual.command import DiscoveryHit, Hit, Hits, Provider
from textual.containers import Horizontal, Vertical
from textual.content import Content
from textual.geometry import Region, Size
from textual.message import Message
from textual.reactive import reactive
from textual.screen import ModalScreen
from textual.strip import Strip
from textual.suggester import Suggester
from textual.widget import Widget
from textual.widgets import DataTable, Footer, Header, Input, RichLog, Static, Tree
from textual.widgets.data_table import ColumnKey, RowKey

from grammar.symbols import MISSION_EXAMPLE

if TYPE_CHECKING:
    from console import mapview
    from console.commands import Console, Outcome
    from console.show import SceneOutline, Vocabulary

__all__ = ["GroundplanApp", "ConsoleCommands", "MapPane", "CommandSuggester", "CommandLine",
           "CommandDone", "TextViewer", "KeysScreen", "main"]

# The map's colours by layer value (console.mapview.Layer), read when the map is first drawn
# so that the first frame does not wait for numpy.
_LAYER_COLOURS = ("none", "grey70", "dodger_blue2", "yellow", "cyan", "bold magenta",
                  "bold yellow", "bold red", "bold bright_white on blue")
_LAYER_STYLES = tuple(Style.parse(style) for style in _LAYER_COLOURS)
_HINT = Style.parse("italic grey50")
_STAGE_LABELS = {"regions": "safe regions (stage 1 of 2)",
                 "trajectory": "trajectory (stage 2 of 2)"}
_SPINNER = "⠋⠙⠹⠸⠼⠴⠦⠧⠇⠏"
_IDLE = "ready"
_OUTLINE_CHANGES = frozenset({"world", "load", "reset"})   # the scene tree follows these verbs
_VIEWED = frozenset({"show", "help", "plan", "explain"})   # long answers open in the viewer
_STATUS_WIDTH = len("done at 99999.99 s")


def _first_word(text: str) -> str:
    words = text.split(None, 1)
    return words[0].lower() if words else ""


class _MapRow(Strip):
    """One row of map cells as a Strip, with the text and layers it was made from."""

    row: str
    layer_bytes: bytes

    @classmethod
    def of(cls, row: str, layers) -> _MapRow:
        segments, start = [], 0
        for i in range(1, len(row) + 1):
            if i == len(row) or layers[i] != layers[start]:
                segments.append(Segment(row[start:i], _LAYER_STYLES[int(layers[start])]))
                start = i
        strip = cls(segments, len(row))
        strip.row, strip.layer_bytes = row, layers.tobytes()
        return strip


class MapPane(Widget, can_focus=True):
    """The executive model in braille cells; + and - zoom, the arrow keys pan, 0 resets.

    Drawn line by line: each row of cells becomes a Strip, kept while the row stays the same,
    and a new scene (a step moves the vehicle) repaints only the rows that changed.
    """

    BINDINGS = [
        Binding("plus,equals_sign", "zoom(1.5)", "zoom in", key_display="+"),
        Binding("minus", "zoom(0.6667)", "zoom out", key_display="-"),
        Binding("left", "pan(-1, 0)", "pan", key_display="←↑↓→"),
        Binding("right", "pan(1, 0)", "pan", show=False),
        Binding("up", "pan(0, 1)", "pan", show=False),
        Binding("down", "pan(0, -1)", "pan", show=False),
        Binding("0", "reset_view", "whole map"),
    ]

    scene: reactive[mapview.MapScene | None] = reactive(None, repaint=False)
    zoom: reactive[float] = reactive(1.0)
    centre: reactive[tuple[float, float] | None] = reactive(None)

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._strips: list[Strip] = []
        self._drawn_for: tuple | None = None   # what _strips show: scene, view and size

    def _lines(self) -> list[Strip]:
        """The strips of the map as it is now (drawn again only when something changed)."""
        width, height = self.content_size.width, self.content_size.height
        key = (self.scene, self.zoom, self.centre, width, height)
        if key == self._drawn_for:
            return self._strips
        if self.scene is None:
            lines = ["no map yet: give a mission, such as", MISSION_EXAMPLE]
            strips = [Strip([Segment(line, _HINT)]) for line in lines]
        else:
            from console import mapview

            picture = mapview.draw(self.scene, max(width, 1), max(height - 1, 1),
                                   zoom=self.zoom, centre=self.centre)
            kept = {(s.row, s.layer_bytes): s for s in self._strips if isinstance(s, _MapRow)}
            strips = [kept.get((row, layers.tobytes())) or _MapRow.of(row, layers)
                      for row, layers in zip(picture.rows, picture.layers)]
            strips.append(Strip([Segment(mapview.legend(picture).rstrip("\n"), _HINT)]))
        self._strips, self._drawn_for = strips, key
        return strips

    def render_line(self, y: int) -> Strip:
        strips = self._lines()
        width = self.content_size.width
        return (strips[y] if y < len(strips) else Strip.blank(width)).crop_extend(0, width,
                                                                                   None)

    def watch_scene(self, old, new) -> None:
        """Repaint the rows that the new scene changed, and only those."""
        before = list(self._strips)
        after = self._lines()
        if len(before) != len(after):
            self.refresh()
            return
        width = self.content_size.width
        for y, (a, b) in enumerate(zip(before, after)):
            if a is not b:   # a region of the content, which Textual offsets by the gutter
                self.refresh(Region(0, y, width, 1))

    def action_zoom(self, factor: float) -> None:
        self.zoom = min(max(self.zoom * factor, 1.0), 40.0)

    def action_pan(self, dx: int, dy: int) -> None:
        if self.scene is None:
            return
        x0, y0, x1, y1 = self.scene.bounds
        cx, cy = self.centre or ((x0 + x1) / 2, (y0 + y1) / 2)
        step = max(x1 - x0, y1 - y0) / (8 * self.zoom)
        self.centre = (cx + dx * step, cy + dy * step)

    def action_reset_view(self) -> None:
        self.zoom, self.centre = 1.0, None


_NEXT_PANE = Binding("tab", "app.focus_next", "next pane")


class PlanTable(DataTable):
    """The plan's events: windows, activities and each event's status."""

    BINDINGS = [Binding("up", "cursor_up", "rows", key_display="↑↓"),
                Binding("down", "cursor_down", "rows", show=False), _NEXT_PANE]

    def set_status(self, row: str, status: Text) -> None:
        """``update_cell`` of a row's status, repainting that row alone: update_cell repaints
        the whole table, most of a step's time on the screen. (It reaches into DataTable's
        data as update_cell does; the column keeps its fixed width.)"""
        key = RowKey(row)
        self._data[key][ColumnKey("status")] = status
        self._update_count += 1   # the rendered rows' cache is keyed by it
        self.refresh_row(self.get_row_index(key))


class SceneTree(Tree):
    """The world as buildings, rooms and objects; Enter on an object shows it on the map."""

    BINDINGS = [Binding("up", "cursor_up", "move", key_display="↑↓"),
                Binding("down", "cursor_down", "move", show=False),
                Binding("enter", "select_cursor", "show on the map"), _NEXT_PANE]


class LogPane(RichLog, can_focus=True):
    """The log: every command and its answer, wrapped to the pane's width.

    A line written makes the log taller, and a widget's new virtual size asks for a layout
    pass of the whole screen (every pane drawn again, most of a step's time on the screen):
    here it updates the log's own scrollbar and repaints the log alone.
    """

    BINDINGS = [Binding("c", "app.copy_last", "copy last answer"),
                Binding("o", "app.open_log", "open in a window"), _NEXT_PANE]

    virtual_size = reactive(Size(0, 0), layout=False)

    def watch_virtual_size(self, size: Size) -> None:
        self._scroll_update(size)


class CommandLine(Input):
    """The command line: Enter hands the line over and empties it at once (typing ahead is
    never merged into it); a paste of several lines runs each (RMPL until it balances)."""

    BINDINGS = [Binding("right", "cursor_right", "accept suggestion", key_display="→"),
                _NEXT_PANE]

    class Lines(Message):
        """Commands to run in order, from Enter or a paste."""

        def __init__(self, commands: list[str]) -> None:
            super().__init__()
            self.commands = commands

    async def _on_key(self, event: events.Key) -> None:
        # Enter is taken here, in the order the keys came: left to the bindings, it would
        # bubble to the app and run after the keys typed behind it (a burst of typing, or keys
        # queued while the screen was busy, merged two commands into one).
        if event.key == "enter":
            event.stop()
            event.prevent_default()
            await self.action_submit()
            return
        await super()._on_key(event)

    async def action_submit(self) -> None:
        text, self.value = self.value, ""
        if text.strip():
            self.post_message(self.Lines([text.strip()]))

    def _on_paste(self, event: events.Paste) -> None:
        if "\n" not in event.text.strip("\r\n"):
            super()._on_paste(events.Paste(event.text.strip("\r\n")))
            event.stop()
            return
        event.stop()
        from console.commands import split_commands

        before, after = self.value[:self.cursor_position], self.value[self.cursor_position:]
        self.value = ""
        lines = (before + event.text + after).replace("\r\n", "\n").split("\n")
        self.post_message(self.Lines(list(split_commands(lines))))


class CommandSuggester(Suggester):
    """The REPL's completion as Textual's inline suggestion (the right arrow accepts it).

    Completion runs off the event loop (a thread, one at a time), on the vocabulary the engine
    thread read after the last command: it never touches the Session, and a suggestion that
    comes back after the line changed is dropped by the Input.
    """

    def __init__(self) -> None:
        super().__init__(use_cache=False, case_sensitive=True)
        self.words: Vocabulary | None = None
        self._completer = None
        self._lock = threading.Lock()

    def vocabulary(self) -> Vocabulary:
        """The words to complete from (ConsoleCompleter asks its console for them)."""
        from console.show import Vocabulary

        return self.words or Vocabulary(commands=())

    def update(self, words: Vocabulary) -> None:
        self.words = words
        if self._completer is not None:
            self._completer.refresh()

    async def get_suggestion(self, value: str) -> str | None:
        if not value or value.endswith(" "):
            return None
        return await asyncio.to_thread(self._suggest, value)

    def warm(self) -> None:
        """Make the completer now (it imports prompt_toolkit), off the event loop, so that the
        first keystroke's suggestion and a quit right after it wait for nothing."""
        with self._lock:
            self._completer_made()

    def _completer_made(self):
        if self._completer is None:
            from console.repl import ConsoleCompleter

            self._completer = ConsoleCompleter(self)
        return self._completer

    def _suggest(self, value: str) -> str | None:
        from prompt_toolkit.completion import CompleteEvent
        from prompt_toolkit.document import Document

        with self._lock:
            for completion in self._completer_made().get_completions(Document(value),
                                                                     CompleteEvent()):
                return value[:len(value) + completion.start_position] + completion.text
        return None


@dataclass(frozen=True)
class PanesUpdate:
    """What the panes show after a command, read on the engine thread: the plan (by identity),
    each event's dispatch time, the events an ended execution never dispatched (the Session's
    ``not_run``), and a new map scene when the model or the execution changed."""

    plan: object
    dispatched: dict[str, float]
    not_run: frozenset[str]
    scene_changed: bool
    scene: mapview.MapScene | None
    title: str


class CommandDone(Message):
    """A command's Outcome, posted from the engine thread, with what the panes show after it."""

    def __init__(self, outcome: Outcome | None, panes: PanesUpdate | None = None, *,
                 outline: SceneOutline | None = None, words: Vocabulary | None = None,
                 job: _Job | None = None, echo: str = "") -> None:
        super().__init__()
        self.outcome, self.panes, self.outline, self.words, self.job = (
            outcome, panes, outline, words, job)
        self.echo = echo   # a command about to run, for the log (no outcome yet)


class StageStarted(Message):
    """A mission stage (or the console's loading) began on the engine thread."""

    def __init__(self, label: str) -> None:
        super().__init__()
        self.label = label


class JobDone(Message):
    """The engine thread finished a job (or dropped a cancelled one)."""

    def __init__(self, job: _Job) -> None:
        super().__init__()
        self.job = job


class JobFailed(Message):
    """A job raised on the engine thread (a bug: Console.run itself never raises)."""

    def __init__(self, job: _Job, error: BaseException) -> None:
        super().__init__()
        self.job, self.error = job, error


@dataclass(eq=False)
class _Job:
    """One piece of engine work: the command it runs (as the status line shows it)."""

    text: str
    run: Callable[[_Job], None]
    stage: bool = False   # a mission's later stages, not a command typed
    cancelled: threading.Event = field(default_factory=threading.Event)


class _EngineThread:
    """The one thread that uses the Session: it runs the jobs in the order they come.

    A daemon, so that quitting never waits for a stage or a step under way.
    """

    def __init__(self, done: Callable[[_Job], None],
                 failed: Callable[[_Job, BaseException], None]) -> None:
        self._jobs: queue.SimpleQueue[_Job] = queue.SimpleQueue()
        self._done, self._failed = done, failed
        self._thread = threading.Thread(target=self._loop, name="groundplan-engine",
                                        daemon=True)
        self._thread.start()

    def submit(self, job: _Job) -> None:
        self._jobs.put(job)

    def _loop(self) -> None:
        while True:
            job = self._jobs.get()
            try:
                if not job.cancelled.is_set():
                    job.run(job)
            except Exception as error:   # Console.run never raises: this is a bug of ours
                self._failed(job, error)
            self._done(job)


class ConsoleCommands(Provider):
    """The palette's groundplan commands, shown by their usage as written (``step [N]``).

    Textual's own system-command provider reads titles as markup, where ``[N]`` and ``[seed N]``
    are tags and vanish; these titles are plain text, highlighted where the query matches.
    """

    def _entries(self):
        from console.commands import COMMANDS

        app = self.app
        for info in COMMANDS:
            if not info.name.isalpha():
                continue
            if info.usage == info.name:
                action = (lambda name=info.name: app.run_command(name))
            else:
                action = (lambda name=info.name: app.prefill(name + " "))
            yield info, action

    async def discover(self) -> Hits:
        for info, action in self._entries():
            yield DiscoveryHit(Content(info.usage), action, text=info.usage, help=info.summary)

    async def search(self, query: str) -> Hits:
        matcher = self.matcher(query)
        for info, action in self._entries():
            score, offsets = matcher.fuzzy_search.match(query, info.usage)
            if score > 0:
                shown = Content(info.usage)
                for offset in offsets:
                    shown = shown.stylize(matcher.match_style, offset, offset + 1)
                yield Hit(score, shown, action, text=info.usage, help=info.summary)


class TextViewer(ModalScreen):
    """A long answer in a window of its own: scrolls, selects (mouse or shift and the arrows,
    Ctrl-C copies the selection), ``c`` copies all of it; Escape closes."""

    BINDINGS = [Binding("escape,q", "dismiss", "close"),
                Binding("c", "copy_all", "copy all"),
                Binding("ctrl+c", "copy_selection", "copy selection", show=False)]

    def __init__(self, title: str, text: str) -> None:
        super().__init__()
        self.title_text, self.text = title, text

    def compose(self) -> ComposeResult:
        from textual.widgets import TextArea

        area = TextArea(self.text, read_only=True, soft_wrap=True, show_cursor=True,
                        id="viewer")
        area.border_title = self.title_text
        area.border_subtitle = "Esc closes · c copies all · shift+arrows select"
        yield area
        yield Footer()

    def on_mount(self) -> None:
        self.query_one("#viewer").focus()

    def action_copy_all(self) -> None:
        self.app.copy_to_clipboard(self.text)
        self.notify("copied to the clipboard", timeout=2)

    def action_copy_selection(self) -> None:
        area = self.query_one("#viewer")
        self.app.copy_to_clipboard(area.selected_text or self.text)


class KeysScreen(TextViewer):
    """The keys of the pane that had the focus, and the console's own (``?`` or F1)."""


def _keys_text(app: App, pane: Widget | None) -> str:
    """A line per key the focused pane and the app answer to, the pane's first."""
    name = pane.border_title if pane is not None and pane.border_title else (
        type(pane).__name__ if pane is not None else "screen")
    own: dict[str, str] = {}       # description -> keys, the first (shown) binding's
    general: dict[str, str] = {}
    for active in app.active_bindings.values():
        binding = active.binding
        if binding.description:
            keys = own if active.node is pane else general
            keys.setdefault(binding.description,
                            binding.key_display or app.get_key_display(binding))
    lines = [[f"  {key:<12} {what}" for what, key in keys.items()] for keys in (own, general)]
    return (f"{name}:\n" + "\n".join(lines[0] or ["  (no keys of its own)"])
            + "\n\neverywhere:\n" + "\n".join(lines[1]) + "\n")


class GroundplanApp(App):
    """The mission console: map, plan, scene tree, log and a command line.

    Parameters
    ----------
    console
        The command layer to drive (a new one on ``world``, made on the engine thread, when
        None).
    world
        The world to open.
    load_world
        Load the world when the screen opens (tests that script every step pass False).
    """

    CSS_PATH = Path(__file__).with_name("tui.tcss")   # also for subclasses elsewhere
    COMMANDS = App.COMMANDS | {ConsoleCommands}
    TITLE = "groundplan"
    BINDINGS = [
        Binding("f5", "command('step')", "step"),
        Binding("f6", "command('run')", "run"),
        Binding("f7", "command('pause')", "pause"),
        Binding("f8", "command('plan')", "plan"),
        Binding("f9", "mission", "mission"),
        Binding("f2", "focus_map", "map"),
        Binding("f1", "keys", "keys"),
        Binding("question_mark", "keys", "keys", show=False),
        Binding("escape", "cancel", "cancel", key_display="Esc"),
        Binding("ctrl+l", "clear_log", "clear log", key_display="^L"),
    ]

    busy: reactive[str] = reactive("")    # the command under way
    stage: reactive[str] = reactive("")   # the mission stage (or loading) under way

    def __init__(self, console: Console | None = None, *, world: str | Path = "office",
                 load_world: bool = True) -> None:
        super().__init__()
        self.commands: Console | None = console
        self.world = world
        if console is not None:
            self._prepare(console)
        self.load_world = load_world
        self._jobs: list[_Job] = []   # submitted, not yet done, oldest first
        self._engine: _EngineThread | None = None
        self._run_job: _Job | None = None   # the run (or resume) under way or waiting
        self._pause_requested = threading.Event()   # set here, read on the engine thread
        self._frame = 0
        self._shown_plan: object = None
        self._statuses: dict[str, str] = {}   # event id -> the status its row shows
        self._basis: tuple = (None, None)     # engine thread: the model and execution drawn
        self._last_answer = ""
        self.command_suggester = CommandSuggester()
        self.sub_title = Path(str(console.session.world if console else world)).name

    @staticmethod
    def _prepare(console: Console) -> None:
        from engine.session import Stage

        # A mission command stops at its model so that the plan shows at once; its safe regions
        # and trajectory follow as a job of their own (``_finish_mission``).
        console.mission_stage = Stage.MODEL

    def compose(self) -> ComposeResult:
        yield Header()
        with Horizontal(id="main"):
            with Vertical(id="left"):
                yield MapPane(id="map")
                yield PlanTable(id="plan", cursor_type="row", zebra_stripes=True)
            with Vertical(id="right"):
                yield SceneTree("scene", id="scene")
                yield LogPane(id="log", wrap=True, min_width=1, markup=False,
                              highlight=False)
        yield Static(_IDLE, id="status")
        yield CommandLine(placeholder="a question, a mission or a command (help lists them)",
                          id="command", suggester=self.command_suggester)
        yield Footer()

    def on_mount(self) -> None:
        table = self.query_one("#plan", DataTable)
        # the status second, wide enough for any status, so that it shows in a narrow pane and
        # a step never changes the table's layout
        table.add_column("event", key="event")
        table.add_column("status", key="status", width=_STATUS_WIDTH)
        for label in ("earliest", "latest", "activity"):
            table.add_column(label, key=label)
        for pane, title in (("#map", "map"), ("#plan", "plan"), ("#scene", "scene"),
                            ("#log", "log")):
            self.query_one(pane).border_title = title
        self.query_one("#command", Input).border_title = "command"
        self.query_one("#command", Input).focus()
        self.set_interval(0.1, self._spin)
        self._engine = _EngineThread(lambda job: self.post_message(JobDone(job)),
                                     lambda job, error: self.post_message(JobFailed(job, error)))
        if self.commands is not None and self.load_world:
            self.run_command("world", echo=False)

    def on_ready(self) -> None:
        """The first frame is on the terminal: now the engine may load (its imports would
        only slow that frame down)."""
        if self.commands is None:
            self._submit(_Job(f"opening {Path(str(self.world)).name}", self._open, stage=True))

    @property
    def working(self) -> bool:
        """Whether a command or a stage is under way or waiting."""
        return bool(self._jobs)

    # ------------------------------------------------------------ running commands

    def _submit(self, job: _Job) -> None:
        self._jobs.append(job)
        self._show_status()
        self._engine.submit(job)

    def run_command(self, text: str, *, echo: bool = True) -> None:
        """Run one command on the engine thread, after those typed before it.

        ``run`` and ``resume`` step the execution one event instant at a time, so that the
        plan table and the map follow it; ``pause`` during one stops it after the step under
        way and says where it stopped then; ``quit`` leaves at once.
        """
        word = _first_word(text)
        if word in ("quit", "exit") and text.split() == [word]:
            self.exit()
            return
        run = self._run_job
        if word == "pause" and run is not None and not run.cancelled.is_set():
            if echo:
                self._write(Text(f"> {text}", style="bold"))
            self._pause_requested.set()
            self._write(Text("pausing: the run stops after the step under way", style="grey70"))
            return
        if word in ("run", "resume"):
            self._pause_requested.clear()
            job = self._run_job = _Job(text, functools.partial(self._run_steps, echo=echo))
        else:
            job = _Job(text, functools.partial(self._command, text, echo=echo))
        self._submit(job)

    # -- on the engine thread

    def _post(self, outcome: Outcome, job: _Job, **extra) -> None:
        self.post_message(CommandDone(outcome, self.panes_now(), job=job, **extra))

    def _open(self, job: _Job) -> None:
        """Make the command layer (importing the engine), then load the world."""
        from console.commands import Console

        console = Console(world=self.world)
        self._prepare(console)
        self.commands = console
        self.command_suggester.warm()
        if self.load_world:
            self.post_message(StageStarted(f"loading the world {Path(str(self.world)).name}"))
            self._command("world", job, echo=False)
        else:
            self.post_message(CommandDone(None, job=job, words=console.vocabulary()))

    def _command(self, text: str, job: _Job, *, echo: bool = True) -> None:
        if echo:
            self.post_message(CommandDone(None, job=job, echo=text))
        outcome = self.commands.run(text)
        verb = _first_word(text)
        outline = (self.commands.scene_outline()
                   if outcome.ok and verb in _OUTLINE_CHANGES else None)
        self._post(outcome, job, outline=outline, words=self.commands.vocabulary())

    def _run_steps(self, job: _Job, *, echo: bool = True) -> None:
        if echo:
            self.post_message(CommandDone(None, job=job, echo=job.text))
        from engine.session import ExecutionStatus

        while not job.cancelled.is_set():
            if self._pause_requested.is_set():
                # where the run really stopped: no event is dispatched after this message
                self._post(self.commands.run("pause"), job)
                return
            outcome = self.commands.run("step")
            self._post(outcome, job)
            report = outcome.value
            if not outcome.ok or report is None or report.status is not ExecutionStatus.RUNNING:
                return

    def _finish_mission(self, job: _Job) -> None:
        """The last mission's safe regions, then its trajectory; Escape stops between them."""
        def starting(stage) -> None:
            self.post_message(StageStarted(_STAGE_LABELS[stage.value]))

        outcome = self.commands.finish_mission(on_stage=starting,
                                               cancelled=job.cancelled.is_set)
        if outcome is not None:
            self._post(outcome, job)

    def panes_now(self) -> PanesUpdate:
        """What the panes show now (on the engine thread, which alone uses the Session)."""
        console = self.commands
        run = console.session.last_run
        state = console.state
        model = run.model if run is not None else None
        basis = (model, state.execution)
        changed = basis[0] is not self._basis[0] or basis[1] is not self._basis[1]
        scene = console.map_scene() if changed and model is not None else None
        self._basis = basis
        execution = console.session.execution_state()
        not_run = frozenset(execution.not_run if execution is not None else ())
        title = (Path(str(console.session.world)).name
                 + (f" — {run.command.source}" if run is not None else ""))
        return PanesUpdate(state.last_plan, dict(state.dispatched), not_run, changed, scene,
                           title)

    # -- on the screen's thread

    def on_command_done(self, message: CommandDone) -> None:
        job, outcome = message.job, message.outcome
        if message.words is not None:
            self.command_suggester.update(message.words)
        if message.panes is not None:
            self._follow(message.panes)   # the panes show the truth, a cancelled job's too
        if message.outline is not None:
            self._fill_tree(message.outline)
        if job is not None and job.cancelled.is_set():
            return
        if outcome is None:
            if message.echo:
                self._write(Text(f"> {message.echo}", style="bold"))
            return
        self._answer(outcome)
        run = self.commands.session.last_run
        if (job is not None and not job.stage and outcome.value is run is not None
                and run.feasible and run.model is not None and run.trajectory is None):
            self._submit(_Job("mission", self._finish_mission, stage=True))

    def _answer(self, outcome: Outcome) -> None:
        """The log gets every answer, wrapped; a long one of ``show``, ``help``, ``plan`` or
        ``explain`` opens in the viewer as well."""
        from console.commands import OutcomeKind

        style = {OutcomeKind.ERROR: "red", OutcomeKind.INTERNAL: "bold red",
                 OutcomeKind.INFEASIBLE: "yellow"}.get(outcome.kind, "")
        text = outcome.text.rstrip("\n")
        if not text:
            return
        self._last_answer = text
        self._write(Text(text, style=style))
        log = self.query_one("#log", RichLog)
        if (_first_word(outcome.command) in _VIEWED and outcome.kind is OutcomeKind.OK
                and text.count("\n") + 1 > max(log.scrollable_content_region.height - 2, 4)):
            self._write(Text("(opened in a window: Esc closes it; 'o' on the log opens the "
                             "log)", style="grey50"))
            self.push_screen(TextViewer(outcome.command, text + "\n"))

    def _write(self, text: Text) -> None:
        self.query_one("#log", RichLog).write(text)

    def on_job_failed(self, message: JobFailed) -> None:
        self._write(Text(f"internal error in {message.job.text.splitlines()[0]!r}: "
                         f"{type(message.error).__name__}: {message.error}", style="bold red"))

    def on_stage_started(self, message: StageStarted) -> None:
        self.stage = message.label

    def on_job_done(self, message: JobDone) -> None:
        if message.job in self._jobs:
            self._jobs.remove(message.job)
        if message.job is self._run_job:
            self._run_job = None
        if message.job.stage:
            self.stage = ""
        self._show_status()

    def watch_stage(self, stage: str) -> None:
        self._show_status()

    def _spin(self) -> None:
        if self._jobs:
            self._frame = (self._frame + 1) % len(_SPINNER)
            self._show_status()

    def _show_status(self) -> None:
        """The status line: what runs (with a spinner) and how many wait, or that nothing
        does. Its text changes, never its size: a layout pass redraws the whole screen."""
        live = [job for job in self._jobs if not job.cancelled.is_set()]
        commands = [job for job in live if not job.stage]
        self.busy = commands[0].text if commands else ""
        doing = [text.splitlines()[0] for text in (self.stage, self.busy) if text]
        waiting = len(commands) - 1
        text = (f"{_SPINNER[self._frame]} running: {'; then '.join(doing)}"
                + (f" (+{waiting} waiting)" if waiting > 0 else "") + "  (Escape cancels)"
                if doing else _IDLE)
        self.query_one("#status", Static).update(text, layout=False)

    def _follow(self, panes: PanesUpdate) -> None:
        """Update the panes from what the command changed (the plan, the model, the execution).

        A new plan refills the plan table; otherwise only the status cells that changed are
        rewritten. The map gets a new scene when the model or the execution changed (its
        static layers stay drawn: console.mapview caches them).
        """
        if panes.plan is not self._shown_plan:
            self._fill_plan(panes.plan, panes)
        else:
            self._update_statuses(panes)
        if panes.scene_changed:
            self.query_one(MapPane).scene = panes.scene
        if panes.title != self.sub_title:
            self.sub_title = panes.title

    @staticmethod
    def _status(time: float | None, not_run: bool) -> Text:
        if time is not None:
            return Text(f"done at {time:.2f} s", style="green")
        if not_run:
            return Text("not run", style="yellow")
        return Text("planned", style="grey50")

    def _update_statuses(self, panes: PanesUpdate) -> None:
        """Rewrite the status cells whose event was dispatched (or forgotten) since last time."""
        table = self.query_one("#plan", PlanTable)
        for event_id, shown in self._statuses.items():
            now = self._status(panes.dispatched.get(event_id), event_id in panes.not_run)
            if now.plain != shown:
                table.set_status(event_id, now)
                self._statuses[event_id] = now.plain

    def _fill_plan(self, result, panes: PanesUpdate) -> None:
        table = self.query_one("#plan", DataTable)
        table.clear()
        self._statuses = {}
        self._shown_plan = result
        qsp = getattr(result, "qsp", None)
        if qsp is None:
            if result is not None and result.conflict is not None:
                table.add_row("-", "infeasible", "-", "-",
                              Text("infeasible: " + result.conflict.explanation,
                                   style="yellow"))
            return
        starts: dict[str, list[str]] = {}
        for episode in qsp.episodes:
            starts.setdefault(episode.start, []).append(f"{episode.text} starts")
            starts.setdefault(episode.end, []).append(f"{episode.text} ends")
        for event in sorted(qsp.events, key=lambda e: (e.earliest, e.latest, e.id)):
            status = self._status(panes.dispatched.get(event.label),
                                  event.label in panes.not_run)
            self._statuses[event.label] = status.plain
            table.add_row(event.label, status, f"{event.earliest + 0.0:g}", f"{event.latest + 0.0:g}",
                          "; ".join(starts.get(event.id, [])) or event.name, key=event.label)

    def _fill_tree(self, outline: SceneOutline) -> None:
        tree = self.query_one("#scene", Tree)
        tree.clear()
        tree.root.set_label(Path(outline.world).name)
        for building in outline.buildings:
            branch = tree.root.add(f"{building.name} ({len(building.rooms)} rooms)",
                                   expand=True)
            for room in building.rooms:
                node = branch.add(f"{room.name} · {room.type} · {room.symbol}")
                for obj in room.objects:
                    node.add_leaf(f"{obj.name} ({obj.cls}) {obj.symbol}", data=obj)
        if outline.elsewhere:
            node = tree.root.add(f"in no room ({len(outline.elsewhere)})")
            for obj in outline.elsewhere:
                node.add_leaf(f"{obj.name} ({obj.cls}) {obj.symbol}", data=obj)
        tree.root.expand()

    @on(Tree.NodeSelected, "#scene")
    def _highlight(self, event: Tree.NodeSelected) -> None:
        obj = event.node.data
        if obj is None:
            return
        pane = self.query_one(MapPane)
        if pane.scene is not None:
            pane.scene = replace(pane.scene, highlight=obj.position)
        self._write(Text(f"selected {obj.name} ({obj.cls}, {obj.symbol}) at "
                         f"({obj.position[0]:.2f}, {obj.position[1]:.2f})", style="grey70"))

    @on(CommandLine.Lines)
    def _typed(self, message: CommandLine.Lines) -> None:
        for text in message.commands:
            self.run_command(text)

    # ------------------------------------------------------------ actions and palette

    def action_command(self, text: str) -> None:
        self.run_command(text)

    def action_mission(self) -> None:
        self.prefill(MISSION_EXAMPLE)

    def action_focus_map(self) -> None:
        self.query_one(MapPane).focus()

    def action_clear_log(self) -> None:
        self.query_one("#log", RichLog).clear()

    def action_keys(self) -> None:
        if isinstance(self.screen, ModalScreen):
            return
        focused = self.focused
        self.push_screen(KeysScreen("keys", _keys_text(self, focused)))

    def action_copy_last(self) -> None:
        if self._last_answer:
            self.copy_to_clipboard(self._last_answer)
            self.notify("the last answer is on the clipboard", timeout=2)

    def action_open_log(self) -> None:
        log = self.query_one("#log", RichLog)
        self.push_screen(TextViewer("log", "\n".join(line.text for line in log.lines) + "\n"))

    def action_cancel(self) -> None:
        """Stop waiting: the commands under way and waiting are dropped (the engine finishes
        the step it is in), or else the mission's later stages stop after the one running."""
        commands = [job for job in self._jobs if not job.stage and not job.cancelled.is_set()]
        stages = [job for job in self._jobs if job.stage and not job.cancelled.is_set()]
        if commands:
            for job in commands:
                job.cancelled.set()
                self._write(Text(f"cancelled: {job.text.splitlines()[0]}", style="yellow"))
        elif stages:
            for job in stages:
                job.cancelled.set()
            self._write(Text(f"cancelled: {self.stage or 'the later stages'} (a stage under "
                             "way finishes; the mission stops there)", style="yellow"))
            self.stage = ""
        self._show_status()
        self.query_one("#command", Input).focus()

    def prefill(self, text: str) -> None:
        """Put ``text`` on the command line, the cursor after it, for the operator to finish."""
        command = self.query_one("#command", Input)
        command.value = text
        command.cursor_position = len(text)
        command.focus()


def main(world: str = "office") -> NoReturn:
    """``groundplan`` (and ``groundplan tui``): the full-screen console on a world.

    Ends the process when the screen closes, without tearing the heap down (a loaded world
    takes a second to free) and without waiting for the engine thread: every file the
    console writes was written whole (atomically) when it was made, so nothing is pending.
    """
    GroundplanApp(world=world).run()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)

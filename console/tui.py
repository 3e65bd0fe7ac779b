"""The full-screen console (Textual): what `groundplan` opens.

Owns the screen: the map pane (console.mapview's braille cells, coloured by layer; zoom and
pan), the plan table, the scene tree, the log, the command line with completion, the footer's
key bindings and the command palette. Every command runs through console.commands in a worker
thread, one at a time, so the screen never waits for the engine; Escape cancels the wait (the
engine finishes the step it is in, and its result is dropped). It decides nothing itself.
"""

from __future__ import annotations

import threading
from pathlib import Path

from rich.segment import Segment
from rich.style import Style
from rich.text import Text
from textual import on, work
from textual.app import App, ComposeResult
from textual.binding import Binding
from textual.command import DiscoveryHit, Hit, Hits, Provider
from textual.content import Content
from textual.containers import Horizontal, Vertical
from textual.message import Message
from textual.geometry import Region
from textual.reactive import reactive
from textual.suggester import Suggester
from textual.widget import Widget
from textual.widgets import DataTable, Footer, Header, Input, RichLog, Static
from textual.widgets import Tree
from textual.strip import Strip
from textual.worker import get_current_worker

from console import mapview
from console.commands import COMMANDS, Console, Outcome, OutcomeKind
from console.repl import ConsoleCompleter
from console.show import SceneOutline
from engine.session import ExecutionStatus, Stage
from grammar.command import CommandSyntaxError, Verb, parse_command
from grammar.symbols import MISSION_EXAMPLE

__all__ = ["GroundplanApp", "ConsoleCommands", "MapPane", "CommandSuggester", "main"]

_LAYER_STYLES = {layer: Style.parse(style) for layer, style in {
    mapview.Layer.EMPTY: "none",
    mapview.Layer.OBSTACLE: "grey70", mapview.Layer.SAFE_REGION: "dodger_blue2",
    mapview.Layer.INTEREST: "yellow", mapview.Layer.PLANNED: "cyan",
    mapview.Layer.EXECUTED: "bold magenta", mapview.Layer.TARGET: "bold yellow",
    mapview.Layer.HIGHLIGHT: "bold red", mapview.Layer.VEHICLE: "bold bright_white on blue",
}.items()}
_HINT = Style.parse("italic grey50")


class _MapRow(Strip):
    """One row of map cells as a Strip, with the text and layers it was made from."""

    row: str
    layer_bytes: bytes

    @classmethod
    def of(cls, row: str, layers) -> _MapRow:
        segments, start = [], 0
        for i in range(1, len(row) + 1):
            if i == len(row) or layers[i] != layers[start]:
                segments.append(Segment(row[start:i],
                                        _LAYER_STYLES[mapview.Layer(int(layers[start]))]))
                start = i
        strip = cls(segments, len(row))
        strip.row, strip.layer_bytes = row, layers.tobytes()
        return strip
_STAGE_LABELS = {Stage.REGIONS: "safe regions (stage 1 of 2)",
                 Stage.TRAJECTORY: "trajectory (stage 2 of 2)"}
_SPINNER = "⠋⠙⠹⠸⠼⠴⠦⠧⠇⠏"
_IDLE = "ready"
_OUTLINE_CHANGES = frozenset({Verb.WORLD, Verb.LOAD, Verb.RESET})   # the scene tree follows


def _verb(text: str) -> Verb | None:
    """What a command line asks for; None for a line the grammar does not read (the console
    says why when it runs it)."""
    try:
        return parse_command(text).verb
    except CommandSyntaxError:
        return None


class MapPane(Widget, can_focus=True):
    """The executive model in braille cells; + and - zoom, the arrow keys pan, 0 resets.

    Drawn line by line: each row of cells becomes a Strip, kept while the row stays the same,
    and a new scene (a step moves the vehicle) repaints only the rows that changed.
    """

    BINDINGS = [
        Binding("plus,equals_sign", "zoom(1.5)", "zoom in", show=False),
        Binding("minus", "zoom(0.6667)", "zoom out", show=False),
        Binding("left", "pan(-1, 0)", "pan", show=False),
        Binding("right", "pan(1, 0)", "pan", show=False),
        Binding("up", "pan(0, 1)", "pan", show=False),
        Binding("down", "pan(0, -1)", "pan", show=False),
        Binding("0", "reset_view", "whole map", show=False),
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


class CommandSuggester(Suggester):
    """The REPL's completion as Textual's inline suggestion (the right arrow accepts it)."""

    def __init__(self, console: Console) -> None:
        super().__init__(use_cache=False, case_sensitive=True)
        self.completer = ConsoleCompleter(console)

    async def get_suggestion(self, value: str) -> str | None:
        from prompt_toolkit.completion import CompleteEvent
        from prompt_toolkit.document import Document

        if not value or value.endswith(" "):
            return None
        for completion in self.completer.get_completions(Document(value), CompleteEvent()):
            return value[:len(value) + completion.start_position] + completion.text
        return None


class CommandDone(Message):
    """A command's Outcome, posted from the worker thread."""

    def __init__(self, outcome: Outcome) -> None:
        super().__init__()
        self.outcome = outcome


class OutlineReady(Message):
    """The scene tree's content, read in a worker after the world loaded."""

    def __init__(self, outline: SceneOutline) -> None:
        super().__init__()
        self.outline = outline


class ConsoleCommands(Provider):
    """The palette's groundplan commands, shown by their usage as written (``step [N]``).

    Textual's own system-command provider reads titles as markup, where ``[N]`` and ``[seed N]``
    are tags and vanish; these titles are plain text, highlighted where the query matches.
    """

    def _entries(self):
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


class GroundplanApp(App):
    """The mission console: map, plan, scene tree, log and a command line.

    Parameters
    ----------
    console
        The command layer to drive (a new one on ``world`` when None).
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
        Binding("escape", "cancel", "cancel", show=False),
        Binding("ctrl+l", "clear_log", "clear log", show=False),
    ]

    busy: reactive[str] = reactive("")    # the command under way
    stage: reactive[str] = reactive("")   # the mission stage under way after its command

    def __init__(self, console: Console | None = None, *, world: str | Path = "office",
                 load_world: bool = True) -> None:
        super().__init__()
        self.commands = console or Console(world=world)
        # A mission command stops at its model so that the plan shows at once; its safe regions
        # and trajectory follow in a worker of their own (``_finish_mission``).
        self.commands.mission_stage = Stage.MODEL
        self.load_world = load_world
        self._engine_lock = threading.Lock()   # the Session is used by one thread at a time
        self._shown: tuple = (None, None, None)   # the plan, model and execution on screen
        self._pause_requested = False
        self._frame = 0
        self._statuses: dict[str, float | None] = {}   # event id -> the time its row shows
        self.sub_title = str(Path(str(self.commands.session.world)).name)

    def compose(self) -> ComposeResult:
        yield Header()
        with Horizontal(id="main"):
            with Vertical(id="left"):
                yield MapPane(id="map")
                yield DataTable(id="plan", cursor_type="row", zebra_stripes=True)
            with Vertical(id="right"):
                yield Tree("scene", id="scene")
                yield RichLog(id="log", wrap=False, markup=False, highlight=False)
        yield Static(_IDLE, id="status")
        yield Input(placeholder="a question, a mission or a command (help lists them)",
                    id="command", suggester=CommandSuggester(self.commands))
        yield Footer()

    def on_mount(self) -> None:
        table = self.query_one("#plan", DataTable)
        for label in ("event", "earliest", "latest", "activity"):
            table.add_column(label, key=label)
        # wide enough for any status, so that a step never changes the table's layout
        table.add_column("status", key="status", width=len("done at 99999.99 s"))
        self.query_one("#map").border_title = "map"
        table.border_title = "plan"
        self.query_one("#scene").border_title = "scene"
        self.query_one("#log").border_title = "log"
        self.query_one("#command", Input).focus()
        self.set_interval(0.1, self._spin)
        if self.load_world:
            self.run_command("world", echo=False)

    # ------------------------------------------------------------ running commands

    def run_command(self, text: str, *, echo: bool = True) -> None:
        """Run one command in the worker; the log shows it, the panes follow its Outcome.

        ``run`` and ``resume`` step the execution in the worker, one event instant at a time,
        so that the plan table and the map follow it; ``pause`` stops that loop at once.
        """
        if echo:
            self.query_one("#log", RichLog).write(Text(f"> {text}", style="bold"))
        verb = _verb(text)
        if verb is Verb.PAUSE:
            self._pause_requested = True
            outcome = self.commands.run(text)   # a flag: it never waits for the engine's lock
            self.post_message(CommandDone(outcome))
            return
        self.busy = text
        if verb in (Verb.RUN, Verb.RESUME):
            self._pause_requested = False
            self._run_steps()
        else:
            self._work(text, verb)

    @work(thread=True, exclusive=True, group="command")
    def _run_steps(self) -> None:
        worker = get_current_worker()
        while not worker.is_cancelled and not self._pause_requested:
            with self._engine_lock:
                outcome = self.commands.run("step")
            if worker.is_cancelled:
                return
            self.post_message(CommandDone(outcome))
            report = outcome.value
            if outcome.kind is not OutcomeKind.OK or report is None or \
                    report.status is not ExecutionStatus.RUNNING:
                return

    @work(thread=True, exclusive=True, group="command")
    def _work(self, text: str, verb: Verb | None) -> None:
        worker = get_current_worker()
        with self._engine_lock:
            if worker.is_cancelled:
                return
            outcome = self.commands.run(text)
            outline = (self.commands.scene_outline()
                       if outcome.ok and verb in _OUTLINE_CHANGES else None)
        if not worker.is_cancelled:
            self.post_message(CommandDone(outcome))
            if outline is not None:
                self.post_message(OutlineReady(outline))

    @work(thread=True, exclusive=True, group="stages")
    def _finish_mission(self) -> None:
        """The last mission's safe regions, then its trajectory; Escape stops between them."""
        worker = get_current_worker()

        def starting(stage: Stage) -> None:
            label = _STAGE_LABELS[stage]
            self.call_from_thread(setattr, self, "stage", label)

        with self._engine_lock:
            outcome = self.commands.finish_mission(on_stage=starting,
                                                   cancelled=lambda: worker.is_cancelled)
        if outcome is not None and not worker.is_cancelled:
            self.post_message(CommandDone(outcome))
        else:
            self.call_from_thread(setattr, self, "stage", "")

    def watch_busy(self, busy: str) -> None:
        self._show_status()

    def watch_stage(self, stage: str) -> None:
        self._show_status()

    def _spin(self) -> None:
        if self.busy or self.stage:
            self._frame = (self._frame + 1) % len(_SPINNER)
            self._show_status()

    def _show_status(self) -> None:
        """The status line: what runs (with a spinner), or that nothing does. Its text changes,
        never its size: a layout pass redraws the whole screen."""
        doing = [text.splitlines()[0] for text in (self.stage, self.busy) if text]
        text = (f"{_SPINNER[self._frame]} running: {'; then '.join(doing)}  (Escape cancels)"
                if doing else _IDLE)
        self.query_one("#status", Static).update(text, layout=False)

    def on_command_done(self, message: CommandDone) -> None:
        outcome = message.outcome
        run = self.commands.session.last_run   # a mission's outcome carries the session's run
        finished = outcome.value is run is not None and run.trajectory is not None
        if finished:
            self.stage = ""
        elif not (outcome.command == "step" and self.busy in ("run", "resume")
                  and not self._pause_requested and outcome.ok and outcome.value is not None
                  and outcome.value.status is ExecutionStatus.RUNNING):
            self.busy = ""
        log = self.query_one("#log", RichLog)
        style = {OutcomeKind.ERROR: "red", OutcomeKind.INTERNAL: "bold red",
                 OutcomeKind.INFEASIBLE: "yellow"}.get(outcome.kind, "")
        if outcome.text:
            log.write(Text(outcome.text.rstrip("\n"), style=style))
        if outcome.kind is OutcomeKind.QUIT:
            self.exit()
            return
        self._follow(outcome)
        if (outcome.value is run is not None and run is self.commands.session.last_run
                and run.feasible and run.model is not None and run.trajectory is None):
            self._finish_mission()

    def _follow(self, outcome: Outcome) -> None:
        """Update the panes from what the command changed (the plan, the model, the execution).

        A new plan refills the plan table; otherwise only the status cells that changed are
        rewritten. The map gets a new scene when the model or the execution changed (its
        static layers stay drawn: console.mapview caches them).
        """
        run = self.commands.session.last_run
        state = self.commands.state
        shown = (state.last_plan, run.model if run else None, state.execution)
        if shown[0] is not self._shown[0]:
            self._fill_plan(state.last_plan)
        elif shown[2] is not self._shown[2]:
            self._update_statuses()
        if shown[1] is not self._shown[1] or shown[2] is not self._shown[2]:
            pane = self.query_one(MapPane)
            pane.scene = self.commands.map_scene() if shown[1] is not None else None
        self._shown = shown
        title = (f"{Path(str(self.commands.session.world)).name}"
                 + (f" — {run.command.source}" if run else ""))
        if title != self.sub_title:
            self.sub_title = title

    @staticmethod
    def _status(time: float | None) -> Text:
        if time is None:
            return Text("planned", style="grey50")
        return Text(f"done at {time:.2f} s", style="green")

    def _update_statuses(self) -> None:
        """Rewrite the status cells whose event was dispatched (or forgotten) since last time."""
        table = self.query_one("#plan", DataTable)
        dispatched = self.commands.state.dispatched
        for event_id, shown in self._statuses.items():
            now = dispatched.get(event_id)
            if now != shown:
                table.update_cell(event_id, "status", self._status(now))
                self._statuses[event_id] = now

    def _fill_plan(self, result) -> None:
        table = self.query_one("#plan", DataTable)
        table.clear()
        self._statuses = {}
        qsp = getattr(result, "qsp", None)
        if qsp is None:
            if result is not None and result.conflict is not None:
                table.add_row("-", "-", "-", Text("infeasible: " + result.conflict.explanation,
                                                  style="yellow"), "infeasible")
            return
        starts: dict[str, list[str]] = {}
        for episode in qsp.episodes:
            starts.setdefault(episode.start, []).append(f"{episode.text} starts")
            starts.setdefault(episode.end, []).append(f"{episode.text} ends")
        dispatched = self.commands.state.dispatched
        for event in sorted(qsp.events, key=lambda e: (e.earliest, e.latest, e.id)):
            time = dispatched.get(event.label)
            self._statuses[event.label] = time
            table.add_row(event.label, f"{event.earliest:g}", f"{event.latest:g}",
                          "; ".join(starts.get(event.id, [])) or event.name,
                          self._status(time), key=event.label)

    @on(OutlineReady)
    def _fill_tree(self, message: OutlineReady) -> None:
        tree = self.query_one("#scene", Tree)
        tree.clear()
        outline = message.outline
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
            from dataclasses import replace

            pane.scene = replace(pane.scene, highlight=obj.position)
        self.query_one("#log", RichLog).write(
            Text(f"selected {obj.name} ({obj.cls}, {obj.symbol}) at "
                 f"({obj.position[0]:.2f}, {obj.position[1]:.2f})", style="grey70"))

    @on(Input.Submitted, "#command")
    def _submitted(self, event: Input.Submitted) -> None:
        text = event.value.strip()
        if not text:
            return
        event.input.value = ""
        self.run_command(text)

    # ------------------------------------------------------------ actions and palette

    def action_command(self, text: str) -> None:
        self.run_command(text)

    def action_mission(self) -> None:
        command = self.query_one("#command", Input)
        command.value = MISSION_EXAMPLE
        command.cursor_position = len(MISSION_EXAMPLE)
        command.focus()

    def action_focus_map(self) -> None:
        self.query_one(MapPane).focus()

    def action_clear_log(self) -> None:
        self.query_one("#log", RichLog).clear()

    def action_cancel(self) -> None:
        log = self.query_one("#log", RichLog)
        if self.busy:
            self.workers.cancel_group(self, "command")
            log.write(Text(f"cancelled: {self.busy.splitlines()[0]}", style="yellow"))
            self.busy = ""
        elif self.stage:
            self.workers.cancel_group(self, "stages")
            log.write(Text(f"cancelled: {self.stage} (a stage under way finishes; the mission "
                           "stops there)", style="yellow"))
            self.stage = ""
        self.query_one("#command", Input).focus()

    def prefill(self, text: str) -> None:
        """Put ``text`` on the command line, the cursor after it, for the operator to finish."""
        command = self.query_one("#command", Input)
        command.value = text
        command.cursor_position = len(text)
        command.focus()


def main(world: str = "office") -> int:
    """``groundplan`` (and ``groundplan tui``): the full-screen console on a world."""
    GroundplanApp(world=world).run()
    return 0

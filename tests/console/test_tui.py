"""The TUI through Textual's Pilot (behaviour) and SVG snapshots (layout), on the coarse office.

Snapshots use a fixed terminal size, the cursor not blinking, a runs folder relative to the
test's own folder, and a fixed engine result for the safe regions, so that nothing in them varies
between machines and a snapshot changes only when the screen does: the regions stage returns the
60 regions of tests/fixtures/office-hallway-regions.json (recorded once from a fresh IRIS cover of
the coarse office, the 60 of its 146 regions seeded in the lobby and the hallways, the mission's
ground; ``engine.motion.iris.to_json`` with 6 digits), never a live cover or the cache's state.
The trajectory stage runs on them: a convex problem per leg, the same on every run.
"""

from __future__ import annotations

import asyncio
import json
import re
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from console.commands import Console, Outcome, OutcomeKind
from console.tui import GroundplanApp, MapPane
from engine.mission import SafeRegions
from engine.motion import iris
from engine.session import Session
from grammar.symbols import MISSION_EXAMPLE

SIZE = (130, 42)


def _console(coarse_office_file, coarse_office_index, runs: Path) -> Console:
    session = Session(str(coarse_office_file))
    session.scenes[str(coarse_office_file)] = coarse_office_index
    return Console(session, runs=runs, base=runs.parent)


@pytest.fixture()
def app(coarse_office_file, coarse_office_index, tmp_path, monkeypatch) -> GroundplanApp:
    monkeypatch.chdir(tmp_path)
    return GroundplanApp(_console(coarse_office_file, coarse_office_index, Path("runs")))


async def _settle(pilot) -> None:
    """Wait until no job runs or waits on the engine thread, the ones a finished command
    starts included (a mission's safe regions and trajectory follow its command as a job of
    their own), and the screen has taken in what they posted."""
    await pilot.pause()
    while pilot.app.working or any(not w.is_finished for w in pilot.app.workers):
        await pilot.pause(0.01)
    await pilot.pause()


async def _type(pilot, text: str) -> None:
    command = pilot.app.query_one("#command")
    command.value = text
    await pilot.press("enter")
    await _settle(pilot)


def _status_line(app) -> str:
    return str(app.query_one("#status").render())


def _log(app) -> str:
    return "\n".join(line.text for line in app.query_one("#log").lines)


@pytest.mark.asyncio
async def test_the_world_loads_into_the_scene_tree(app, coarse_office_index):
    async with app.run_test(size=SIZE) as pilot:
        await _settle(pilot)
        tree = app.query_one("#scene")
        leaves = [n for n in _walk(tree.root) if n.data is not None]
        assert {n.data.id for n in leaves} == {int(i) for i in coarse_office_index.object_ids}
        assert "objects by class" in _log(app)


def _walk(node):
    yield node
    for child in node.children:
        yield from _walk(child)


@pytest.mark.asyncio
async def test_a_query_fills_the_log(app):
    async with app.run_test(size=SIZE) as pilot:
        await _settle(pilot)
        await _type(pilot, "plants in kitchen?")
        log = _log(app)
        assert "> plants in kitchen?" in log and "plant-10" in log


@pytest.mark.asyncio
async def test_a_bad_command_shows_an_error_and_the_app_lives_on(app):
    async with app.run_test(size=SIZE) as pilot:
        await _settle(pilot)
        await _type(pilot, "frobnicate the thing")
        assert "error: no class 'frobnicate the thing'" in _log(app)
        assert "'frobnicate' is not a command either" in _log(app)
        await _type(pilot, "help quit")
        assert "quit — leave the console" in _log(app)
        assert app.is_running


@pytest.mark.asyncio
async def test_a_mission_fills_the_plan_table_and_the_map(app):
    async with app.run_test(size=SIZE) as pilot:
        await _settle(pilot)
        await _type(pilot, MISSION_EXAMPLE)
        run = app.commands.session.last_run
        table = app.query_one("#plan")
        assert table.row_count == len(run.plan.qsp.events)
        first = table.get_row_at(0)
        earliest = min(run.plan.qsp.events, key=lambda e: (e.earliest, e.latest, e.id))
        assert first[0] == earliest.label
        pane = app.query_one(MapPane)
        assert pane.scene is not None and pane.scene.vehicle == tuple(run.model.start)
        assert len(pane.scene.interest_regions) == len(run.model.interest_regions)


@pytest.mark.asyncio
async def test_an_infeasible_mission_says_so_in_the_plan_table(app):
    async with app.run_test(size=SIZE) as pilot:
        await _settle(pilot)
        await _type(pilot, '["robot", "move-and-water", "plant", "hallway", (0,10)]')
        table = app.query_one("#plan")
        assert str(table.get_cell_at((0, table.get_column_index("status")))) == "infeasible"


@pytest.mark.asyncio
async def test_selecting_an_object_highlights_it_on_the_map(app):
    async with app.run_test(size=SIZE) as pilot:
        await _settle(pilot)
        await _type(pilot, MISSION_EXAMPLE)
        tree = app.query_one("#scene")
        leaf = next(n for n in _walk(tree.root) if n.data is not None)
        tree.select_node(leaf)
        await pilot.pause()
        assert app.query_one(MapPane).scene.highlight == leaf.data.position
        assert f"selected {leaf.data.name}" in _log(app)


@pytest.mark.asyncio
async def test_the_map_zooms_and_pans_with_keys(app):
    async with app.run_test(size=SIZE) as pilot:
        await _settle(pilot)
        await _type(pilot, MISSION_EXAMPLE)
        await pilot.press("f2", "plus", "plus", "left")
        pane = app.query_one(MapPane)
        assert pane.zoom == pytest.approx(2.25) and pane.centre is not None
        await pilot.press("0")
        assert pane.zoom == 1.0 and pane.centre is None


class _SlowConsole(Console):
    """Holds 'slow' until released, so that a test can cancel a command mid-way."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.release = threading.Event()

    def run(self, text: str) -> Outcome:
        if text == "slow":
            self.release.wait()   # no timeout: a loaded machine must not finish it early
            return Outcome(text, OutcomeKind.OK, "slow finished")
        return super().run(text)


@pytest.mark.asyncio
async def test_a_cancelled_worker_leaves_a_usable_screen(coarse_office_file, tmp_path):
    console = _SlowConsole(Session(str(coarse_office_file)), runs=tmp_path / "runs")
    app = GroundplanApp(console, load_world=False)
    async with app.run_test(size=SIZE) as pilot:
        try:
            app.query_one("#command").value = "slow"
            await pilot.press("enter")
            await pilot.pause()
            assert app.busy == "slow" and "running: slow" in _status_line(app)
            await pilot.press("escape")
            await pilot.pause()
            assert app.busy == "" and _status_line(app) == "ready"
            assert "cancelled: slow" in _log(app)
        finally:
            console.release.set()   # a failed assertion must not leave the worker waiting
        await _settle(pilot)
        assert "slow finished" not in _log(app)   # the cancelled result is dropped
        await _type(pilot, "help quit")
        assert "quit — leave the console" in _log(app)


async def _palette_shows(pilot, query: str, wanted: str) -> str:
    """What the command palette shows for ``query`` once ``wanted`` is among its lines (its
    search streams hits in as they are found), or after many frames if it never is."""
    from textual.command import CommandList, CommandPalette

    await pilot.press("ctrl+p")
    await pilot.press(*query)
    palette = pilot.app.screen
    assert isinstance(palette, CommandPalette)
    hits = palette.query_one(CommandList)
    shown = ""
    for _ in range(500):
        await pilot.pause()
        shown = "\n".join(line.text.rstrip()
                          for line in hits.render_lines(hits.region.reset_offset))
        if wanted in shown:
            break
    await pilot.press("escape")
    return shown


@pytest.mark.asyncio
async def test_the_palette_shows_each_command_with_its_arguments(app):
    async with app.run_test(size=SIZE) as pilot:
        assert "step [N]" in await _palette_shows(pilot, "step", "step [N]")
        wanted = "execute [seed N] [DISTURBANCE...]"
        assert wanted in await _palette_shows(pilot, "execute", wanted)



@pytest.mark.asyncio
async def test_f9_puts_a_mission_on_the_command_line(app):
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("f9")
        assert app.query_one("#command").value == MISSION_EXAMPLE


@pytest.mark.asyncio
async def test_quit_leaves(app):
    async with app.run_test(size=SIZE) as pilot:
        await _type(pilot, "quit")
        assert not app.is_running


@pytest.mark.asyncio
async def test_the_command_line_suggests_completions(app):
    async with app.run_test(size=SIZE) as pilot:
        await _settle(pilot)
        suggester = app.query_one("#command").suggester
        assert await suggester.get_suggestion("sho") == "show"
        assert await suggester.get_suggestion("where is plant-1") in {
            "where is plant-1", "where is plant-10", "where is plant-11", "where is plant-12"}


# ---------------------------------------------------------------- snapshots

@pytest.fixture(scope="module")
def recorded_cover(fixtures) -> iris.RegionCover:
    return iris.cover_from_json(json.loads(
        (fixtures / "office-hallway-regions.json").read_text(encoding="utf-8")))


def _snapshot_app(coarse_office_file, coarse_office_index, tmp_path, monkeypatch,
                  recorded_cover: iris.RegionCover) -> GroundplanApp:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr("engine.mission.safe_regions", lambda scene, space, start: SafeRegions(
        space.vehicle.name, recorded_cover, iris.region_graph(recorded_cover.regions)))
    return GroundplanApp(_console(coarse_office_file, coarse_office_index, Path("runs")))


async def _steady(pilot) -> None:
    pilot.app.query_one("#command").cursor_blink = False
    await _settle(pilot)


def test_snapshot_first_screen(snap_compare, coarse_office_file, coarse_office_index, tmp_path,
                               monkeypatch, recorded_cover):
    app = _snapshot_app(coarse_office_file, coarse_office_index, tmp_path, monkeypatch,
                        recorded_cover)
    assert snap_compare(app, terminal_size=SIZE, run_before=_steady)


def test_snapshot_after_a_mission(snap_compare, coarse_office_file, coarse_office_index,
                                  tmp_path, monkeypatch, recorded_cover):
    app = _snapshot_app(coarse_office_file, coarse_office_index, tmp_path, monkeypatch,
                        recorded_cover)

    async def mission(pilot) -> None:
        await _steady(pilot)
        await _type(pilot, MISSION_EXAMPLE)

    assert snap_compare(app, terminal_size=SIZE, run_before=mission)


def test_snapshot_of_an_error(snap_compare, coarse_office_file, coarse_office_index, tmp_path,
                              monkeypatch, recorded_cover):
    app = _snapshot_app(coarse_office_file, coarse_office_index, tmp_path, monkeypatch,
                        recorded_cover)

    async def error(pilot) -> None:
        await _steady(pilot)
        await _type(pilot, "plnts in hallway?")

    assert snap_compare(app, terminal_size=SIZE, run_before=error)


@pytest.mark.asyncio
async def test_a_step_updates_the_plan_table_and_the_map(app):
    async with app.run_test(size=SIZE) as pilot:
        await _settle(pilot)
        await _type(pilot, MISSION_EXAMPLE)
        pane = app.query_one(MapPane)
        start = pane.scene.vehicle
        await pilot.press("f5")   # step
        await _settle(pilot)
        await pilot.press("f5")
        await _settle(pilot)
        table = app.query_one("#plan")
        dispatched = app.commands.state.dispatched
        assert dispatched
        for event_id, time in dispatched.items():
            assert str(table.get_cell(event_id, "status")) == f"done at {time:.2f} s"
        waiting = [k.value for k in table.rows if k.value not in dispatched]
        assert all(str(table.get_cell(k, "status")) == "planned" for k in waiting)
        assert pane.scene.vehicle != start and pane.scene.executed is not None
        assert "events to go" in _log(app)


def _gate_steps(app) -> tuple[threading.Event, threading.Event]:
    """Make each ``step`` of the console wait for a gate: (entered, gate). ``entered`` is set
    when a step is under way on the engine thread; the step goes on once ``gate`` is set."""
    entered, gate = threading.Event(), threading.Event()
    real = app.commands.run

    def run(text: str, **kwargs) -> Outcome:
        if text == "step":
            entered.set()
            gate.wait()
        return real(text, **kwargs)

    app.commands.run = run
    return entered, gate


async def _until(pilot, condition) -> None:
    while not condition():
        await pilot.pause(0.01)


@pytest.mark.asyncio
async def test_pause_during_a_run_says_where_the_run_really_stopped(app):
    async with app.run_test(size=SIZE) as pilot:
        await _settle(pilot)
        await _type(pilot, MISSION_EXAMPLE)
        entered, gate = _gate_steps(app)
        try:
            await pilot.press("f6")   # run
            await _until(pilot, entered.is_set)   # a step is under way
            await pilot.press("f7")   # pause, while it runs
        finally:
            gate.set()
        await _settle(pilot)
        log = _log(app).splitlines()
        pausing = log.index("pausing: the run stops after the step under way")
        paused = [i for i, line in enumerate(log) if line.startswith("paused at t = ")]
        assert len(paused) == 1 and paused[0] > pausing
        # the message comes after the last event dispatched, and gives the engine's clock then
        events = [i for i, line in enumerate(log) if re.match(r"\s*\d+\.\d\d s  ", line)]
        assert all(i < paused[0] for i in events)
        state = app.commands.session.execution_state()
        assert log[paused[0]].startswith(f"paused at t = {state.time:.2f} s")
        assert max(app.commands.state.dispatched.values()) <= state.time
        total = len(app.commands.session.last_run.plan.qsp.events)
        assert len(app.commands.state.dispatched) < total
        assert app.busy == ""
        await _type(pilot, "resume")
        await _settle(pilot)
        assert len(app.commands.state.dispatched) == total
        assert "execution: succeeded" in _log(app)


@pytest.mark.asyncio
async def test_abort_marks_the_events_never_run(app):
    async with app.run_test(size=SIZE) as pilot:
        await _settle(pilot)
        await _type(pilot, MISSION_EXAMPLE)
        await _type(pilot, "step 2")
        await _type(pilot, "abort")
        table = app.query_one("#plan")
        dispatched = app.commands.state.dispatched
        state = app.commands.session.execution_state()
        planned = {e.label for e in app.commands.session.last_run.plan.qsp.events}
        assert set(state.not_run) == planned - set(dispatched) and state.not_run
        for key in table.rows:
            status = str(table.get_cell(key.value, "status"))
            assert status == ("not run" if key.value in state.not_run
                              else f"done at {dispatched[key.value]:.2f} s")
        assert f"not run: {len(state.not_run)} events" in _log(app)


@pytest.mark.asyncio
async def test_the_plan_table_follows_the_trajectory_stage(app, coarse_office_file,
                                                           coarse_office_index, tmp_path):
    """The plan table's end is the 'can end from' figure of the same mission run whole, as the
    REPL runs it (a console of its own, not the TUI's)."""
    whole = _console(coarse_office_file, coarse_office_index, tmp_path / "whole")
    said = whole.run(MISSION_EXAMPLE).text
    can_end = float(re.search(r"can end from (\S+) s", said).group(1))
    async with app.run_test(size=SIZE) as pilot:
        await _settle(pilot)
        await _type(pilot, MISSION_EXAMPLE)
        assert app.commands.session.last_run.trajectory is not None
        table = app.query_one("#plan")
        ends = [float(table.get_cell(key.value, "earliest")) for key in table.rows]
        assert max(ends) == pytest.approx(can_end, abs=1e-3)
        # and the trajectory did move it: the mission's first answer (at its model) said less
        first = float(re.search(r"can end from (\S+) s", _log(app)).group(1))
        assert first < can_end
        assert app.commands.state.last_plan is app.commands.session.last_run.plan


def test_snapshot_while_stepping(snap_compare, coarse_office_file, coarse_office_index, tmp_path,
                                 monkeypatch, recorded_cover):
    app = _snapshot_app(coarse_office_file, coarse_office_index, tmp_path, monkeypatch,
                        recorded_cover)

    async def stepped(pilot) -> None:
        await _steady(pilot)
        await _type(pilot, MISSION_EXAMPLE)
        await _type(pilot, "step 4")

    assert snap_compare(app, terminal_size=SIZE, run_before=stepped)


# ---------------------------------------------------------------- readable, responsive, keys

async def _type_ahead(pilot, lines: list[str], gap: float) -> None:
    """Type each line and Enter as a terminal would deliver the keys, ``gap`` seconds apart,
    without waiting for the screen between them."""
    from textual import events
    from textual.keys import _character_to_key

    for line in lines:
        for char in line:
            pilot.app.post_message(events.Key(_character_to_key(char), char))
        pilot.app.post_message(events.Key("enter", "\r"))
        await asyncio.sleep(gap)


@pytest.mark.asyncio
@pytest.mark.parametrize("gap", [0.02, 0.0], ids=["20ms-apart", "one-burst"])
async def test_typing_ahead_never_merges_or_loses_a_command(app, gap):
    """Five questions typed ahead, 20 ms apart or all at once (as a terminal delivers keys
    that queued while the screen was busy): five answers, in order."""
    questions = [f"where is plant-{i}?" for i in range(1, 6)]
    async with app.run_test(size=SIZE) as pilot:
        await _settle(pilot)
        await _type_ahead(pilot, questions, gap)
        await _settle(pilot)
        log = _log(app).splitlines()
        echoed = [line for line in log if line.startswith("> ")]
        assert echoed == [f"> {q}" for q in questions]
        # each answer follows its own question, in order
        answers = [next(line for line in log[log.index(f"> {q}") + 1:]
                        if f"plant-{q.split('-')[1][:-1]}" in line) for q in questions]
        positions = [log.index(a, log.index(f"> {q}")) for a, q in zip(answers, questions)]
        assert positions == sorted(positions)
        assert app.query_one("#command").value == ""


@pytest.mark.asyncio
async def test_pasting_two_lines_runs_each(app):
    from textual import events

    async with app.run_test(size=SIZE) as pilot:
        await _settle(pilot)
        app.query_one("#command").post_message(
            events.Paste("where is plant-1?\nwhere is plant-2?\n"))
        await _settle(pilot)
        echoed = [line for line in _log(app).splitlines() if line.startswith("> ")]
        assert echoed == ["> where is plant-1?", "> where is plant-2?"]


@pytest.mark.asyncio
async def test_the_log_wraps_and_long_answers_open_in_a_viewer(app):
    from console.commands import COMMANDS
    from console.tui import TextViewer

    async with app.run_test(size=(78, 30)) as pilot:
        await _settle(pilot)
        await _type(pilot, "help")
        assert isinstance(app.screen, TextViewer)
        viewer = app.screen.query_one("#viewer")
        for info in COMMANDS:   # every summary whole in the viewer
            assert info.summary in viewer.text
        await pilot.press("c")   # copy-pasteable: the whole answer, as shown
        assert app.clipboard == viewer.text
        await pilot.press("escape")
        assert not isinstance(app.screen, TextViewer)
        log = app.query_one("#log")
        assert log.virtual_size.width <= log.scrollable_content_region.width   # no sideways
        joined = " ".join(" ".join(line.text.split()) for line in log.lines)
        summary = " ".join(COMMANDS[2].summary.split())
        assert summary in joined   # wrapped onto several rows, nothing cut
        await _type(pilot, "where is plant-1?")
        # new output after the long one shows at the bottom, in words, not blank rows
        tail = [line.text for line in log.lines[-4:]]
        assert "plant-1" in " ".join(tail) and all(t.strip() for t in tail)
        assert log.scroll_offset.y == log.max_scroll_y
        log.focus()
        await pilot.press("c")   # the log's last answer, whole
        assert "plant-1" in app.clipboard and "is in R(" in app.clipboard


@pytest.mark.asyncio
async def test_a_cjk_word_gets_carets_as_wide_as_it_shows(app):
    from rich.cells import cell_len

    async with app.run_test(size=SIZE) as pilot:
        await _settle(pilot)
        await _type(pilot, "植物 in hallway?")
        lines = _log(app).splitlines()
        caret = next(line for line in lines if line.strip().startswith("^"))
        source = lines[lines.index(caret) - 1]
        assert caret.strip() == "^^^^"
        start = source.index("植物")
        assert caret.index("^") == cell_len(source[:start])   # under the word, in cells


@pytest.mark.asyncio
async def test_every_pane_shows_its_focus_and_its_keys(app):
    from textual.widgets import Footer
    from textual.widgets._footer import FooterKey

    from console.tui import KeysScreen

    async with app.run_test(size=(200, 55)) as pilot:
        await _settle(pilot)
        for pane, keys in (("#map", {"zoom in", "pan", "whole map"}),
                           ("#plan", {"rows", "next pane"}),
                           ("#scene", {"show on the map", "next pane"}),
                           ("#log", {"copy last answer", "open in a window"}),
                           ("#command", {"accept suggestion", "next pane"})):
            widget = app.query_one(pane)
            before = widget.styles.border_top
            widget.focus()
            await pilot.pause()
            assert widget.has_focus and widget.styles.border_top != before, pane
            shown = {key.description for key in app.screen.query_one(Footer).query(FooterKey)}
            assert keys | {"cancel", "clear log", "keys"} <= shown, pane
            await pilot.press("f1")
            assert isinstance(app.screen, KeysScreen)
            text = app.screen.text
            assert all(key in text.split("everywhere:")[0] for key in keys - {"next pane"})
            await pilot.press("escape")
            assert not isinstance(app.screen, KeysScreen)
        app.query_one("#map").focus()
        await pilot.press("question_mark")   # ? on a pane that does not type it
        assert isinstance(app.screen, KeysScreen) and "zoom in" in app.screen.text


def test_importing_the_tui_loads_no_engine():
    """The first frame waits for Textual alone: the engine comes on the engine thread."""
    code = ("import sys, console.tui; heavy = [m for m in ('numpy', 'console.commands', "
            "'engine.session', 'prompt_toolkit') if m in sys.modules]; print(heavy)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert done.stdout.strip() == "[]"


_QUIT_WHILE_BUSY = '''
import sys, threading
from console.commands import Console, Outcome, OutcomeKind
from console.tui import GroundplanApp

class Stuck(Console):
    def run(self, text, **kwargs):
        if text == "mission":
            threading.Event().wait()   # a mission that never finishes
        return super().run(text, **kwargs)

app = GroundplanApp(Stuck(runs=sys.argv[1]), load_world=False)

async def drive(pilot):
    app.run_command("mission")
    while app.busy != "mission":
        await pilot.pause(0.01)
    app.run_command("quit")

app.run(headless=True, auto_pilot=drive)
print("left")
'''


def test_quit_does_not_wait_for_a_running_mission(tmp_path):
    """A process whose engine thread never finishes its mission still leaves on quit."""
    done = subprocess.run([sys.executable, "-c", _QUIT_WHILE_BUSY, str(tmp_path / "runs")],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().endswith("left")

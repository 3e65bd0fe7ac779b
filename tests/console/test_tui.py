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

import json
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
    """Wait until no worker runs, the ones a finished command starts included (a mission's
    safe regions and trajectory follow its command in a worker of their own)."""
    await pilot.pause()
    while any(not w.is_finished for w in pilot.app.workers):
        await pilot.app.workers.wait_for_complete()
        await pilot.pause()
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
        row = app.query_one("#plan").get_row_at(0)
        assert str(row[-1]) == "infeasible"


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


@pytest.mark.asyncio
async def test_run_steps_to_the_end_and_pause_stops_it(app):
    async with app.run_test(size=SIZE) as pilot:
        await _settle(pilot)
        await _type(pilot, MISSION_EXAMPLE)
        # The executive runs a step in milliseconds: hold its lock so that the pause lands
        # while the run is under way, as an operator's would on a longer mission.
        with app._engine_lock:
            await pilot.press("f6")   # run
            await pilot.press("f7")   # pause, while it runs
        await _settle(pilot)
        paused_at = len(app.commands.state.dispatched)
        assert paused_at < len(app.commands.session.last_run.plan.qsp.events)
        assert app.busy == ""
        await _type(pilot, "resume")
        await app.workers.wait_for_complete()
        await _settle(pilot)
        assert len(app.commands.state.dispatched) == len(
            app.commands.session.last_run.plan.qsp.events)
        assert "execution: succeeded" in _log(app)


def test_snapshot_while_stepping(snap_compare, coarse_office_file, coarse_office_index, tmp_path,
                                 monkeypatch, recorded_cover):
    app = _snapshot_app(coarse_office_file, coarse_office_index, tmp_path, monkeypatch,
                        recorded_cover)

    async def stepped(pilot) -> None:
        await _steady(pilot)
        await _type(pilot, MISSION_EXAMPLE)
        await _type(pilot, "step 4")

    assert snap_compare(app, terminal_size=SIZE, run_before=stepped)

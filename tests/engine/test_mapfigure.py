"""map.png checked on the matplotlib objects before they are saved, and on the saved pixels.

The run is the office's plant watering with the lobby's door to the south hallway closed (a
trajectory replan, then a schedule replan). What is checked does not come from the figure's
code: the free space is the model's obstacles (shapely), the door is recomputed from the scene
graph, where a label sits is what the Agg renderer measures.
"""

from __future__ import annotations

import dataclasses
import io

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, box

import engine.mapfigure
import office_case
from engine.execution.simulation import door_blocker
from engine.mapfigure import draw_map
from engine.mission import MissionSetup, run_mission, write_execution_files
from engine.stage import Stage

# Every element the legend must name (a substring of its entry).
ELEMENTS = ("start", "target", "standing area", "safe regions", "planned path",
            "replanned path", "executed path", "blocked door")


@pytest.fixture(scope="module")
def drawn(blocked_office, monkeypatch_module):
    """The figure the mission itself draws for the blocked run's map.png, and the run."""
    figures = []
    original = engine.mapfigure.draw_map

    def recording(*args, **kwargs):
        figures.append(original(*args, **kwargs))
        return figures[-1]

    monkeypatch_module.setattr(engine.mapfigure, "draw_map", recording)
    session = blocked_office
    run = write_execution_files(session.last_setup, session.last_run, session.last_run.execution)
    (figure,) = figures
    return figure, run, session


@pytest.fixture(scope="module")
def monkeypatch_module():
    with pytest.MonkeyPatch.context() as patch:
        yield patch


def _paths(axes) -> list[np.ndarray]:
    """The drawn lines that are lines (not single markers), as (n, 2) arrays."""
    return [np.asarray(line.get_xydata()) for line in axes.lines
            if line.get_linestyle() not in ("None", "", " ") and len(line.get_xydata()) >= 2]


def _inside_obstacles(xy: np.ndarray, obstacles) -> float:
    return LineString(xy).intersection(obstacles).length


def test_every_line_drawn_follows_the_free_space(drawn):
    figure, run, _ = drawn
    obstacles = shapely.union_all(list(run.model.obstacles))
    paths = _paths(figure.axes[0])
    # The planned trajectory, the replanned paths and the executed one, at least.
    assert len(paths) >= 3
    for xy in paths:
        assert _inside_obstacles(xy, obstacles) <= 1e-6, xy[:3]
    # The model alone: the tour's free paths, one per leg.
    alone = draw_map(run.model)
    legs = _paths(alone.axes[0])
    assert len(legs) == len([p for p in run.model.problem.paths if p is not None]) > 0
    assert all(_inside_obstacles(xy, obstacles) <= 1e-6 for xy in legs)


def test_no_straight_line_joins_events_through_the_walls(drawn):
    """The planned path is the trajectory's samples, not a line from event to event."""
    figure, run, _ = drawn
    planned = [line for line in figure.axes[0].lines
               if line.get_label().startswith("planned path")]
    (line,) = planned
    assert np.allclose(line.get_xydata(), run.trajectory.trajectory.positions)
    assert not any(line.get_label() in ("events", "trajectory") for line in figure.axes[0].lines)


def test_every_legend_entry_names_an_element_drawn(drawn):
    figure, _, _ = drawn
    axes = figure.axes[0]
    (legend,) = figure.legends
    entries = [t.get_text() for t in legend.get_texts()]
    artists = {a.get_label(): a for a in axes.get_children() if a.get_visible()}
    for entry in entries:
        assert entry in artists, entry
        artist = artists[entry]
        if hasattr(artist, "get_xydata"):
            assert len(artist.get_xydata()), entry
        else:
            assert len(artist.get_path().vertices), entry
    for element in ELEMENTS:
        assert any(element in entry for entry in entries), (element, entries)
    assert len(set(entries)) == len(entries)


def test_the_closed_door_is_drawn_where_the_scene_graph_has_it(drawn, coarse_office):
    figure, _, _ = drawn
    axes = figure.axes[0]
    door = door_blocker(coarse_office, "lobby", "hallway-south")
    (patch,) = [p for p in axes.patches if str(p.get_label()).startswith("blocked door")]
    outline = shapely.Polygon(patch.get_path().vertices)
    assert outline.symmetric_difference(door).area <= 0.01 * door.area
    assert any(t.get_text() == "closed: lobby/hallway-south" for t in axes.texts)


def _extents(figure):
    """Each text of the map's axes with its box in data units, as the renderer lays it out."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(figure)
    canvas.draw()
    renderer = canvas.get_renderer()
    axes = figure.axes[0]
    inverse = axes.transData.inverted()
    found = []
    for text in axes.texts:
        if not text.get_text() or text.get_bbox_patch() is not None:
            continue     # a leg's number sits on its end: a marker, not a label
        (x0, y0), (x1, y1) = inverse.transform(text.get_window_extent(renderer).get_points())
        found.append((text, box(x0, y0, x1, y1)))
    return found


def test_labels_sit_off_the_regions_with_a_white_halo(drawn):
    figure, run, _ = drawn
    regions = [r.box for r in run.model.interest_regions]
    labels = _extents(figure)
    names = {t.get_text() for t, _ in labels}
    assert {r.name for r in run.model.interest_regions} <= names
    for text, extent in labels:
        if text.get_text().endswith(" m"):
            continue     # the scale bar's length, in its corner
        for region in regions:
            assert extent.intersection(region).area <= 1e-3, (text.get_text(), region.bounds)
        (halo,) = text.get_path_effects()
        assert halo._gc["foreground"] == "white"
    for k, (text, extent) in enumerate(labels):
        for other, beside in labels[k + 1:]:
            assert extent.intersection(beside).area <= 1e-3, (text.get_text(), other.get_text())


def test_the_replanned_path_stands_out(drawn):
    figure, _, _ = drawn
    lines = {line.get_label(): line for line in figure.axes[0].lines}
    replanned, executed = lines["replanned path"], lines["executed path"]
    planned = next(v for k, v in lines.items() if k.startswith("planned path"))
    # Wider than the planned path and the executed one, and drawn under them: where the
    # vehicle left the plan, the orange band shows beside them.
    assert replanned.get_linewidth() >= 1.5 * max(planned.get_linewidth(),
                                                  executed.get_linewidth())
    assert replanned.get_zorder() < min(planned.get_zorder(), executed.get_zorder())
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    from matplotlib.image import imread

    pixels = imread(io.BytesIO(buffer.getvalue()))[..., :3]
    orange = np.abs(pixels - np.array([0xff, 0x7f, 0x0e]) / 255).max(axis=2) < 0.12
    assert orange.sum() > 800


def test_a_map_of_unreachable_targets_names_and_crosses_them_off_their_regions(
        coarse_office_index, tmp_path):
    wide = dataclasses.replace(office_case.ROBOT, radius=1.3)   # wider than the hallways
    setup = MissionSetup(office_case.mission(), (office_case.DOMAIN_PROGRAM,),
                         coarse_office_index, (wide,), tmp_path)
    run = run_mission(setup, Stage.MODEL)
    assert run.problem.unreachable and run.model is not None
    figure = draw_map(run.model)
    (legend,) = figure.legends
    entries = [t.get_text() for t in legend.get_texts()]
    assert "unreachable target" in entries and "target" not in entries
    assert not any(e.startswith("planned path") for e in entries)   # nothing to drive to
    crosses = [line for line in figure.axes[0].lines if line.get_marker() == "x"]
    assert len(crosses) == len(run.problem.unreachable)
    regions = [r.box for r in run.model.interest_regions]
    named = {t.get_text(): extent for t, extent in _extents(figure)}
    for lost in run.problem.unreachable:
        extent = named[f"{lost.name} (unreachable)"]
        assert all(extent.intersection(r).area <= 1e-3 for r in regions), lost.name

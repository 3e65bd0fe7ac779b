"""The map picture (``map.png``): the executive's model drawn for a robotics user.

Owns the drawing of thesis figure 4.4 (obstacles, reachable space, interest regions, the tour, room
names, a scale bar) with the safe regions and the trajectory of figures 6.1 and 6.2 when a mission
has them, an execution's replanned and executed paths and its closed doors. Every line it draws
is a path the vehicle plans or drives (never a straight line between events), and the legend
names every element drawn. It reads what it is given and decides nothing; matplotlib is
imported only when a map is drawn.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from engine.files import write_atomic
from engine.motion.geometry import polygons

if TYPE_CHECKING:
    from matplotlib.figure import Figure
    from shapely.geometry import Polygon

    from engine.execution.record import Execution
    from engine.grounding.model import ExecutiveModel
    from engine.motion.trajectory import Trajectory

__all__ = ["draw_map", "write_map"]


def _compound(shapes) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and path codes drawing many polygons (with holes) as one matplotlib path."""
    from matplotlib.path import Path as PlotPath

    vertices, codes = [], []
    for polygon in shapes:
        for ring in (polygon.exterior, *polygon.interiors):
            xy = np.asarray(ring.coords)
            if len(xy) < 3:
                continue
            vertices.append(xy)
            codes.append(np.concatenate([[PlotPath.MOVETO], np.full(len(xy) - 2, PlotPath.LINETO),
                                         [PlotPath.CLOSEPOLY]]))
    if not vertices:
        return np.zeros((0, 2)), np.zeros(0, dtype=np.uint8)
    return np.concatenate(vertices), np.concatenate(codes).astype(np.uint8)


# The colours each element keeps wherever it is drawn (the legend names them).
PLANNED, EXECUTED, DOOR = "#1f77b4", "#6a1b9a", "#d62728"
_STAND, _TARGET, _LOST, _ROOM, _START = "#2ca02c", "#1a6e1a", "#d62728", "#4444aa", "#ff69b4"


def _halo():
    """A white outline around text, so that a label stays readable over whatever it crosses."""
    from matplotlib import patheffects

    return [patheffects.withStroke(linewidth=2.5, foreground="white")]


class _Labels:
    """Places text where it covers no region and no label placed before (in data units), a
    little off the point it names, or not at all."""

    def __init__(self, axes, char_width: float, height: float) -> None:
        self.axes, self.char_width, self.height = axes, char_width, height
        self.taken: list[tuple[float, float, float, float]] = []

    def claim(self, x0: float, y0: float, x1: float, y1: float) -> None:
        """Keep a box (an interest region, a door, a leg's number) free of labels."""
        self.taken.append((x0, y0, x1, y1))

    def put(self, around: tuple[float, float, float, float], text: str, **style) -> bool:
        """``text`` just outside the box ``around`` (above, below, right, left, then the
        corners), on the first side where it covers nothing taken."""
        x0, y0, x1, y1 = around
        width, height = self.char_width * len(text), self.height
        cx, cy, gap = (x0 + x1) / 2, (y0 + y1) / 2, 0.15
        sides = ((cx, y1 + gap + height / 2), (cx, y0 - gap - height / 2),
                 (x1 + gap + width / 2, cy), (x0 - gap - width / 2, cy),
                 (x1 + gap + width / 2, y1 + gap + height / 2),
                 (x0 - gap - width / 2, y0 - gap - height / 2))
        for x, y in sides:
            box = (x - width / 2, y - height / 2, x + width / 2, y + height / 2)
            if all(box[2] < t[0] or box[0] > t[2] or box[3] < t[1] or box[1] > t[3]
                   for t in self.taken):
                self.taken.append(box)
                self.axes.text(x, y, text, ha="center", va="center", path_effects=_halo(),
                               **style)
                return True
        return False


def draw_map(model: ExecutiveModel, title: str = "", trajectory: Trajectory | None = None,
             execution: Execution | None = None,
             doors: Mapping[str, Polygon] | None = None) -> Figure:
    """The map as a matplotlib Figure, not saved (write_map saves it; tests inspect it).

    Obstacles black; where the vehicle fits but cannot get to from the start, grey; the safe
    regions, when the model has them, in translucent blue; each target a green diamond with
    its interest region outlined and the part to stand in filled (an unreachable one red,
    crossed); closed ``doors`` (name -> the polygon that closes it) red and hatched; the
    planned path: the tour's free paths, or the ``trajectory`` when there is one, or the
    ``execution``'s first plan, blue; each path a trajectory replan gave, orange and wide;
    the executed path purple. Every line drawn is a path the vehicle plans or drives, so it
    follows the free space. Legs numbered at their ends, names beside the targets, rooms and
    doors, never on a region; a scale bar; the start pink; a legend of every element drawn.
    """
    import matplotlib

    matplotlib.use("Agg", force=True)
    from matplotlib.figure import Figure

    x0, y0, x1, y1 = model.bounds
    width = 11.5
    aspect = (y1 - y0) / max(x1 - x0, 1e-6)
    figure = Figure(figsize=(width, min(max(3.0, width * 0.7 * aspect), 14.0) + 0.8), dpi=130)
    axes = figure.add_axes((0.05, 0.07, 0.7, 0.86))
    labels = _Labels(axes, char_width=(x1 - x0) / 150, height=(y1 - y0) / 60)
    _draw_space(axes, model)
    for region in model.interest_regions:
        labels.claim(*region.box.bounds)
    closed = dict(doors or {})
    for door in closed.values():
        labels.claim(*door.bounds)
    _draw_interest_regions(axes, model)
    _draw_paths(axes, labels, model, trajectory, execution)
    _draw_doors(axes, labels, closed)
    _name_targets(labels, model)
    _draw_rooms(axes, labels, model)
    _list_tour(figure, model)
    axes.plot(*model.start, marker="o", markersize=9, color=_START, markeredgecolor="black",
              linestyle="none", zorder=6, label=f"start of {model.vehicles[0].name}")
    _scale_bar(axes, model.bounds)
    axes.set_xlim(x0, x1)
    axes.set_ylim(y0, y1)
    axes.set_aspect("equal", adjustable="box")
    axes.set_xlabel("x (m)")
    axes.set_ylabel("y (m)")
    axes.set_title(title or f"{len(model.obstacles)} obstacles from the {model.obstacle_source}, "
                            f"{len(model.interest_regions)} interest regions", fontsize=9)
    handles, names = axes.get_legend_handles_labels()
    figure.legend(handles, names, loc="upper left", bbox_to_anchor=(0.76, 0.93), fontsize=7,
                  frameon=False)
    return figure


def write_map(model: ExecutiveModel, path: Path, title: str = "",
              trajectory: Trajectory | None = None, execution: Execution | None = None,
              doors: Mapping[str, Polygon] | None = None) -> Path:
    """Draw the map (``draw_map``) and write it to ``path`` as a PNG, atomically."""
    figure = draw_map(model, title, trajectory, execution, doors)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    return write_atomic(path, buffer.getvalue())


def _fill(axes, shapes, **style) -> None:
    """Fill many polygons (with holes) as one patch; none when they have no ring to draw."""
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path as PlotPath

    vertices, codes = _compound(shapes)
    if len(vertices):
        axes.add_patch(PathPatch(PlotPath(vertices, codes), **style))


def _draw_space(axes, model: ExecutiveModel) -> None:
    """The free space the start cannot reach (grey), the obstacles (black), the safe regions."""
    space = model.configuration_spaces.get(model.vehicles[0].name)
    home = space.component_of(model.start) if space is not None else None
    elsewhere = [c for i, c in enumerate(space.components) if i != home] if space else []
    if elsewhere:
        _fill(axes, elsewhere, facecolor="#d0d0d0", edgecolor="none",
              label="free, not reachable from the start")
    if model.obstacles:
        _fill(axes, model.obstacles, facecolor="black", edgecolor="black", linewidth=0.2,
              label=f"obstacles (from the {model.obstacle_source})")
    if model.safe_regions:
        from engine.motion.iris_region import draw_regions

        patches = draw_regions(axes, model.safe_regions, alpha=0.1)
        patches[0].set_label(f"{len(model.safe_regions)} safe regions (IRIS)")


def _draw_rooms(axes, labels: _Labels, model: ExecutiveModel) -> None:
    """Each room's name beside its middle; its outline too where no mesh draws the walls."""
    from matplotlib.patches import Polygon as PolygonPatch

    outlined = not model.obstacles or model.obstacle_source != "mesh"
    label = "room outline (no mesh draws the walls)"
    for name, outline in model.rooms:
        if outline.is_empty:
            continue
        if outlined:
            axes.add_patch(PolygonPatch(np.asarray(outline.exterior.coords), closed=True,
                                        fill=False, edgecolor="#8888cc", linewidth=0.6,
                                        linestyle="--", label=label))
            label = None    # the legend names the outlines once
        cx, cy = outline.centroid.coords[0]
        labels.put((cx, cy, cx, cy), name, fontsize=7, color=_ROOM, style="italic")


def _draw_interest_regions(axes, model: ExecutiveModel) -> None:
    """Each target: a diamond where it is, its interest region outlined and where to stand in
    it filled; an unreachable one red and crossed."""
    from matplotlib.patches import Polygon as PolygonPatch

    lost_targets = model.problem.unreachable if model.problem is not None else ()
    unreachable = {u.object_id for u in lost_targets}
    shown: set[str] = set()

    def once(label: str) -> str | None:
        # The legend names each kind of element once, whatever the number drawn.
        if label in shown:
            return None
        shown.add(label)
        return label

    for region in model.interest_regions:
        lost = region.object_id in unreachable
        colour = _LOST if lost else _TARGET
        axes.add_patch(PolygonPatch(np.asarray(region.box.exterior.coords), closed=True,
                                    fill=False, edgecolor=colour, linewidth=0.8,
                                    linestyle=":" if lost else "-",
                                    label=once(f"interest region (δ = {model.delta:g} m)"
                                               + (", unreachable" if lost else ""))))
        standing = polygons(region.polygon)
        if standing:
            _fill(axes, standing, facecolor=_STAND, alpha=0.6, edgecolor="none",
                  label=once("standing area (where the robot acts from)"))
        cx, cy = region.box.centroid.coords[0]
        if lost:
            axes.plot(cx, cy, marker="x", markersize=9, color=colour, markeredgewidth=2,
                      linestyle="none", label=once("unreachable target"))
        else:
            axes.plot(cx, cy, marker="D", markersize=5, color=colour, markeredgecolor="white",
                      markeredgewidth=0.6, linestyle="none", zorder=5, label=once("target"))


def _name_targets(labels: _Labels, model: ExecutiveModel) -> None:
    """Each target's name beside its interest region, never on it."""
    lost = {u.object_id for u in (model.problem.unreachable if model.problem else ())}
    for region in model.interest_regions:
        unreachable = region.object_id in lost
        labels.put(region.box.bounds, region.name + (" (unreachable)" if unreachable else ""),
                   fontsize=7, color=_LOST if unreachable else _TARGET, weight="bold")


def _draw_paths(axes, labels: _Labels, model: ExecutiveModel, trajectory: Trajectory | None,
                execution: Execution | None) -> None:
    """The planned path (the tour's free paths, the trajectory, or the execution's first
    plan), the replanned and executed paths, and each leg's number at its end."""
    paths = model.problem.paths if model.problem is not None else ()
    if trajectory is not None:
        axes.plot(trajectory.positions[:, 0], trajectory.positions[:, 1], color=PLANNED,
                  linewidth=2.2, alpha=0.9, zorder=3,
                  label=f"planned path (trajectory, {trajectory.method.value})")
    if execution is not None:
        # Looked up when called, so that a test may watch what is drawn.
        from engine.execution import record

        record.plot_execution(axes, execution, colour=EXECUTED,
                              first_plan=trajectory is None)
    elif trajectory is None:
        drawn = [leg for leg in paths if leg is not None]
        for k, leg in enumerate(drawn):
            axes.plot(leg[:, 0], leg[:, 1], color=PLANNED, linewidth=1.5,
                      label="planned path (the tour's free paths)" if k == 0 else None)
    pad = labels.height * 0.6
    for number, leg in enumerate(paths, start=1):
        if leg is None:
            continue
        x, y = leg[-1]
        axes.annotate(str(number), (x, y), fontsize=6.5, color="white", ha="center",
                      va="center", zorder=7,
                      bbox={"boxstyle": "circle,pad=0.2", "facecolor": PLANNED,
                            "edgecolor": "white", "linewidth": 0.6})
        labels.claim(x - pad, y - pad, x + pad, y + pad)


def _draw_doors(axes, labels: _Labels, doors: Mapping[str, Polygon]) -> None:
    """Each closed door red and hatched, named beside it."""
    for k, (name, door) in enumerate(sorted(doors.items())):
        _fill(axes, polygons(door), facecolor="#ffd0d0", edgecolor=DOOR, hatch="xxx",
              linewidth=1.2, zorder=4, label="blocked door (closed)" if k == 0 else None)
        labels.put(door.bounds, f"closed: {name}", fontsize=7, color=DOOR, weight="bold")


def _list_tour(figure, model: ExecutiveModel) -> None:
    """The tour's targets in order, then the unreachable ones, beside the map."""
    problem = model.problem
    targets = problem.targets if problem is not None else ()
    lost_targets = problem.unreachable if problem is not None else ()
    order = [f"{n}  {t.name}" for n, t in enumerate(targets, start=1)]
    order += [f"x  {u.name}: unreachable" for u in lost_targets]
    if order:
        shown = order[:24] + ([f"... and {len(order) - 24} more"] if len(order) > 24 else [])
        figure.text(0.775, 0.52, "tour\n" + "\n".join(shown), fontsize=7, va="top",
                    family="monospace")


def _scale_bar(axes, bounds: tuple[float, float, float, float]) -> None:
    """A bar of 1, 2 or 5 times a power of ten metres, at most an eighth of the map's width; a
    patch, not a line, as it is no path."""
    from matplotlib.patches import Rectangle

    x0, y0, x1, y1 = bounds
    rough = max((x1 - x0) / 8, 1e-3)
    bar = max(n * 10 ** math.floor(math.log10(rough)) for n in (1, 2, 5)
              if n * 10 ** math.floor(math.log10(rough)) <= rough)
    bx, by = x0 + (x1 - x0) * 0.03, y0 + (y1 - y0) * 0.03
    axes.add_patch(Rectangle((bx, by), bar, (y1 - y0) * 0.006, facecolor="black",
                             edgecolor="white", linewidth=0.5, zorder=8))
    axes.text(bx + bar / 2, by + (y1 - y0) * 0.012, f"{bar:g} m", ha="center", va="bottom",
              fontsize=7, zorder=8, path_effects=_halo())

"""The map picture (``map.png``): the executive's model drawn for a robotics user.

Owns the drawing of thesis figure 4.4 (obstacles, reachable space, interest regions, the tour, room
names, a scale bar) with the safe regions and the trajectory of figures 6.1 and 6.2 when a mission
has them. It reads the model and decides nothing; matplotlib is imported only when a map is drawn.
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from engine.files import write_atomic
from engine.motion.geometry import polygons

if TYPE_CHECKING:
    from engine.grounding.model import ExecutiveModel
    from engine.motion.trajectory import Trajectory

__all__ = ["write_map"]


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


class _Labels:
    """Places text where it covers no label placed before (in data units), or not at all."""

    def __init__(self, axes, char_width: float, height: float) -> None:
        self.axes, self.char_width, self.height = axes, char_width, height
        self.taken: list[tuple[float, float, float, float]] = []

    def claim(self, x: float, y: float, chars: int) -> None:
        """Keep the room of a marker ``chars`` characters wide at (x, y) free of labels."""
        half = self.char_width * chars / 2
        self.taken.append((x - half, y - self.height / 2, x + half, y + self.height / 2))

    def put(self, x: float, y: float, text: str, **style) -> bool:
        width = self.char_width * len(text)
        for dx, dy in ((0, 1.2), (0, -1.2), (1, 0), (-1, 0)):
            cx, cy = x + dx * (width / 2 + 0.3), y + dy * self.height
            box = (cx - width / 2, cy - self.height / 2, cx + width / 2, cy + self.height / 2)
            if all(box[2] < t[0] or box[0] > t[2] or box[3] < t[1] or box[1] > t[3]
                   for t in self.taken):
                self.taken.append(box)
                self.axes.text(cx, cy, text, ha="center", va="center", **style)
                return True
        return False


def write_map(model: ExecutiveModel, path: Path, title: str = "",
              trajectory: Trajectory | None = None,
              overlay: Callable[[Any], list] | None = None) -> Path:
    """Draw the model like the thesis' figure 4.4, for a robotics user.

    Obstacles black; where the vehicle fits but cannot get to from the start, grey; interest
    regions as green outlines with the part to stand in filled; the safe regions, when the model
    has them, filled in translucent blue; a ``trajectory`` as thesis figure 6.2 draws it (red
    between events, dashed black along the motion); what ``overlay(axes)`` draws on top (an
    execution: its labelled artists join the legend); unreachable targets in red with
    a cross; the tour as numbered legs along the free paths; room names; a scale bar; the start
    pink. Labels that would cover one another are left out (a room's name first).
    """
    import matplotlib

    matplotlib.use("Agg", force=True)
    from matplotlib.figure import Figure

    problem = model.problem
    x0, y0, x1, y1 = model.bounds
    width = 11.5
    aspect = (y1 - y0) / max(x1 - x0, 1e-6)
    figure = Figure(figsize=(width, min(max(3.0, width * 0.7 * aspect), 14.0) + 0.8), dpi=110)
    axes = figure.add_axes((0.05, 0.07, 0.7, 0.86))
    _draw_space(axes, model)
    labels = _Labels(axes, char_width=(x1 - x0) / 150, height=(y1 - y0) / 60)
    _draw_rooms(axes, labels, model)
    _draw_tour(axes, labels, problem.paths if problem is not None else ())
    _draw_interest_regions(axes, labels, model)
    _list_tour(figure, model)
    if trajectory is not None:
        from engine.motion.trajectory import plot

        plot(axes, trajectory)
    overlaid = overlay(axes) if overlay is not None else []
    axes.plot(*model.start, marker="o", markersize=9, color="#ff69b4", markeredgecolor="black",
              linestyle="none")
    _scale_bar(axes, model.bounds)
    axes.set_xlim(x0, x1)
    axes.set_ylim(y0, y1)
    axes.set_aspect("equal", adjustable="box")
    axes.set_xlabel("x (m)")
    axes.set_ylabel("y (m)")
    axes.set_title(title or f"{len(model.obstacles)} obstacles from the {model.obstacle_source}, "
                            f"{len(model.interest_regions)} interest regions", fontsize=9)
    _legend(figure, model, trajectory, overlaid)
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
        _fill(axes, elsewhere, facecolor="#d0d0d0", edgecolor="none")
    _fill(axes, model.obstacles, facecolor="black", edgecolor="black", linewidth=0.2)
    if model.safe_regions:
        from engine.motion.iris_region import draw_regions

        draw_regions(axes, model.safe_regions)


def _draw_rooms(axes, labels: _Labels, model: ExecutiveModel) -> None:
    """Each room's name; its outline too where no mesh draws the walls."""
    for name, outline in model.rooms:
        if outline.is_empty:
            continue
        if not model.obstacles or model.obstacle_source != "mesh":
            axes.plot(*np.asarray(outline.exterior.coords).T, color="#8888cc", linewidth=0.6,
                      linestyle="--")
        cx, cy = outline.centroid.coords[0]
        labels.put(cx, cy, name, fontsize=7, color="#4444aa", style="italic")


def _draw_tour(axes, labels: _Labels, paths) -> None:
    """Each leg's free path, numbered at its target; the numbers claim their room first."""
    for number, leg in enumerate(paths, start=1):
        if leg is None:
            continue
        axes.plot(leg[:, 0], leg[:, 1], color="#1f77b4", linewidth=1.2, alpha=0.85)
        x, y = leg[-1]
        axes.annotate(str(number), (x, y), fontsize=6.5, color="white", ha="center",
                      va="center", bbox={"boxstyle": "circle,pad=0.2", "facecolor": "#1f77b4",
                                         "edgecolor": "none"})
        labels.claim(x, y, 2)


def _draw_interest_regions(axes, labels: _Labels, model: ExecutiveModel) -> None:
    """Each interest region's box and where to stand in it; an unreachable one red, crossed."""
    lost_targets = model.problem.unreachable if model.problem is not None else ()
    unreachable = {u.object_id for u in lost_targets}
    for region in model.interest_regions:
        lost = region.object_id in unreachable
        colour = "#d62728" if lost else "#1a6e1a"
        axes.plot(*np.asarray(region.box.exterior.coords).T, color=colour, linewidth=0.7,
                  linestyle=":" if lost else "-")
        standing = polygons(region.polygon)
        if standing:
            _fill(axes, standing, facecolor="#2ca02c", alpha=0.6, edgecolor="none")
        cx, cy = region.box.centroid.coords[0]
        if lost:
            axes.plot(cx, cy, marker="x", markersize=9, color=colour, markeredgewidth=2)
        labels.put(cx, cy, region.name + (" (unreachable)" if lost else ""), fontsize=6.5,
                   color=colour)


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
    """A bar of 1, 2 or 5 times a power of ten metres, at most an eighth of the map's width."""
    x0, y0, x1, y1 = bounds
    rough = max((x1 - x0) / 8, 1e-3)
    bar = max(n * 10 ** math.floor(math.log10(rough)) for n in (1, 2, 5)
              if n * 10 ** math.floor(math.log10(rough)) <= rough)
    bx, by = x0 + (x1 - x0) * 0.03, y0 + (y1 - y0) * 0.03
    axes.plot([bx, bx + bar], [by, by], color="black", linewidth=3, solid_capstyle="butt")
    axes.text(bx + bar / 2, by + (y1 - y0) * 0.012, f"{bar:g} m", ha="center", va="bottom",
              fontsize=7)


def _legend(figure, model: ExecutiveModel, trajectory: Trajectory | None, overlaid: list) -> None:
    """What each colour and line stands for, beside the map, with the overlay's labelled artists."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [Patch(facecolor="black", label="obstacles"),
               Patch(facecolor="#d0d0d0", label="free, not reachable from the start"),
               Patch(facecolor="none", edgecolor="#1a6e1a", label=f"interest region (δ = "
                                                                   f"{model.delta:g} m)"),
               Patch(facecolor="#2ca02c", alpha=0.6, label="where the robot can stand"),
               Line2D([], [], color="#d62728", marker="x", linestyle=":",
                      label="unreachable target"),
               Line2D([], [], color="#1f77b4", label="tour, legs numbered in order"),
               Line2D([], [], color="#ff69b4", marker="o", markeredgecolor="black",
                      linestyle="none", label=f"start of {model.vehicles[0].name}")]
    if trajectory is not None:
        handles.append(Line2D([], [], color="black", linestyle="--",
                              label=f"trajectory ({trajectory.method.value})"))
    handles += [a for a in overlaid if not a.get_label().startswith("_")]
    if model.safe_regions:
        handles.append(Patch(facecolor="#1f77b4", alpha=0.25,
                             label=f"{len(model.safe_regions)} safe regions (IRIS)"))
    figure.legend(handles=handles, loc="upper left", bbox_to_anchor=(0.76, 0.93), fontsize=7,
                  frameon=False)

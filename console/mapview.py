"""The executive model drawn in braille cells, for the REPL's ``map`` and the TUI's map pane.

Owns the picture: which dot of which 2 x 4 braille cell each obstacle, region, path, target and the
vehicle lights, and which layer each cell shows (the TUI colours by layer). It reads the model's
geometry as coordinates and computes nothing about the world; north is up, dots are square.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

__all__ = ["Layer", "MapScene", "MapPicture", "scene_of", "draw", "legend"]

# Braille dot bits by (row, column) inside a cell (Unicode's numbering of the eight dots).
_DOT_BITS = np.array([[0x01, 0x08], [0x02, 0x10], [0x04, 0x20], [0x40, 0x80]], dtype=np.uint8)
_BRAILLE = 0x2800


class Layer(enum.IntEnum):
    """What a cell shows; a cell touched by several shows the highest."""

    EMPTY = 0
    OBSTACLE = 1
    SAFE_REGION = 2
    INTEREST = 3
    PLANNED = 4
    EXECUTED = 5
    TARGET = 6
    HIGHLIGHT = 7
    VEHICLE = 8


_MARKERS = {Layer.TARGET: "◆", Layer.HIGHLIGHT: "◎", Layer.VEHICLE: "●"}


@dataclass(frozen=True, eq=False)
class MapScene:
    """The geometry to draw, in metres: polygons as (N, 2) rings, paths as (N, 2) arrays.

    Scenes compare by identity (arrays have no single truth value): a new scene is a redraw.
    """

    bounds: tuple[float, float, float, float]
    obstacles: tuple[np.ndarray, ...] = ()
    safe_regions: tuple[np.ndarray, ...] = ()
    interest_regions: tuple[np.ndarray, ...] = ()
    targets: tuple[tuple[float, float], ...] = ()
    planned: tuple[np.ndarray, ...] = ()
    executed: np.ndarray | None = None
    vehicle: tuple[float, float] | None = None
    highlight: tuple[float, float] | None = None


@dataclass(frozen=True, eq=False)
class MapPicture:
    """A drawn map: one string per row of cells and the Layer of every cell."""

    rows: tuple[str, ...]
    layers: np.ndarray            # (height, width) of Layer values
    bounds: tuple[float, float, float, float]
    metres_per_cell: float

    def text(self) -> str:
        return "".join(row.rstrip() + "\n" for row in self.rows)


def _ring(polygon) -> np.ndarray:
    return np.asarray(polygon.exterior.coords, dtype=float)[:, :2]


def _rings(area) -> tuple[np.ndarray, ...]:
    """The outline of each part of an area: a standing area may come in pieces, or be empty."""
    return tuple(_ring(p) for p in getattr(area, "geoms", [area]) if not p.is_empty)


def _path(value) -> np.ndarray | None:
    """An (N, 2) float array of a path's points: the array itself when it is one already, so
    that the static layers' cache knows a path it has drawn."""
    if value is None:
        return None
    points = np.asarray(value, dtype=float)
    if points.ndim != 2 or not len(points):
        return None
    return points if points.shape[1] == 2 else points[:, :2]


_last_model: list = [None, None]   # the last model drawn and its rings: a step redraws the same


def _model_geometry(model) -> tuple:
    if _last_model[0] is not model:
        regions = getattr(model, "safe_regions", None) or ()
        _last_model[:] = [model, (
            tuple(_ring(p) for p in model.obstacles),
            tuple(_ring(getattr(r, "polygon", r)) for r in regions),
            tuple(ring for r in model.interest_regions for ring in _rings(r.polygon)),
            # An empty standing area (an unreachable target) has no middle: its box has.
            tuple(tuple(np.asarray((r.box if r.polygon.is_empty else r.polygon).centroid
                                   .coords[0], dtype=float)[:2])
                  for r in model.interest_regions))]
    return _last_model[1]


def scene_of(model, *, planned: tuple[np.ndarray, ...] = (), executed: np.ndarray | None = None,
             vehicle=None, highlight: tuple[float, float] | None = None,
             regions: bool = True) -> MapScene:
    """The map of an executive model, with the routes planned, the path executed, the vehicle.

    ``model`` is an ExecutiveModel (its ``safe_regions`` are drawn when it has them and
    ``regions`` is true); ``planned`` the trajectory and routes planned, ``executed`` the
    vehicle's positions so far; the vehicle is at its last position, else at the model's start.
    """
    obstacles, safe_regions, interest_regions, targets = _model_geometry(model)
    safe_regions = safe_regions if regions else ()
    here = vehicle if vehicle is not None else model.start
    return MapScene(
        bounds=tuple(float(v) for v in model.bounds),
        obstacles=obstacles, safe_regions=safe_regions, interest_regions=interest_regions,
        targets=targets, planned=tuple(_path(p) for p in planned if _path(p) is not None),
        executed=_path(executed), vehicle=(float(here[0]), float(here[1])),
        highlight=highlight)


class _Canvas:
    """A dot grid over a window of the plane: rows are dots from the top, columns from the left."""

    def __init__(self, bounds, width: int, height: int) -> None:
        x0, y0, x1, y1 = bounds
        self.width, self.height = width, height
        self.dots_x, self.dots_y = 2 * width, 4 * height
        self.step = max((x1 - x0) / self.dots_x, (y1 - y0) / self.dots_y, 1e-9)
        # centre the window's content when the map's aspect differs from the pane's
        self.x0 = (x0 + x1) / 2 - self.step * self.dots_x / 2
        self.y1 = (y0 + y1) / 2 + self.step * self.dots_y / 2

    def to_dots(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cols = np.floor((points[:, 0] - self.x0) / self.step).astype(int)
        rows = np.floor((self.y1 - points[:, 1]) / self.step).astype(int)
        return rows, cols

    def empty(self) -> np.ndarray:
        return np.zeros((self.dots_y, self.dots_x), dtype=bool)

    def fill(self, mask: np.ndarray, ring: np.ndarray) -> None:
        """Light the dots whose centres are inside a polygon (even-odd rule, vectorised)."""
        rows, cols = self.to_dots(ring)
        r0, r1 = max(rows.min(), 0), min(rows.max() + 1, self.dots_y)
        c0, c1 = max(cols.min(), 0), min(cols.max() + 1, self.dots_x)
        if r0 >= r1 or c0 >= c1:
            return
        xs = self.x0 + (np.arange(c0, c1) + 0.5) * self.step
        ys = self.y1 - (np.arange(r0, r1) + 0.5) * self.step
        a, b = ring[:-1], ring[1:]
        keep = a[:, 1] != b[:, 1]
        a, b = a[keep], b[keep]
        # for each dot row and each edge: does the edge cross the row, and where
        y = ys[:, None]
        crosses = (a[:, 1] > y) != (b[:, 1] > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
        x_cross = np.where(crosses, x_cross, -np.inf)           # (rows, edges)
        # a dot is inside when an odd number of crossings lie to its right
        right = (xs[None, :, None] < x_cross[:, None, :]).sum(axis=2)
        mask[r0:r1, c0:c1] |= (right % 2).astype(bool)
        self.line(mask, ring)   # a sliver thinner than a dot still shows

    def line(self, mask: np.ndarray, points: np.ndarray) -> None:
        """Light the dots along a polyline, sampled at half a dot."""
        if len(points) < 2:
            self.point(mask, points)
            return
        segments = np.diff(points, axis=0)
        counts = np.maximum(np.ceil(2 * np.hypot(segments[:, 0], segments[:, 1])
                                    / self.step).astype(int), 1)
        which = np.repeat(np.arange(len(segments)), counts)
        starts = np.cumsum(counts) - counts
        fraction = (np.arange(counts.sum()) - starts[which] + 1) / counts[which]
        samples = points[:-1][which] + segments[which] * fraction[:, None]
        self.point(mask, np.concatenate([points[:1], samples]))

    def point(self, mask: np.ndarray, points: np.ndarray) -> None:
        rows, cols = self.to_dots(np.asarray(points, dtype=float).reshape(-1, 2))
        keep = (rows >= 0) & (rows < self.dots_y) & (cols >= 0) & (cols < self.dots_x)
        mask[rows[keep], cols[keep]] = True

    def cells(self, mask: np.ndarray) -> np.ndarray:
        """Each cell's braille bits from its 4 x 2 dots."""
        blocks = mask.reshape(self.height, 4, self.width, 2).transpose(0, 2, 1, 3)
        return (blocks * _DOT_BITS).sum(axis=(2, 3)).astype(np.uint16)


def _view(bounds, zoom: float, centre) -> tuple[float, float, float, float]:
    x0, y0, x1, y1 = bounds
    cx, cy = centre if centre is not None else ((x0 + x1) / 2, (y0 + y1) / 2)
    half_w, half_h = (x1 - x0) / (2 * zoom), (y1 - y0) / (2 * zoom)
    return cx - half_w, cy - half_h, cx + half_w, cy + half_h


def draw(scene: MapScene, width: int, height: int, *, zoom: float = 1.0,
         centre: tuple[float, float] | None = None) -> MapPicture:
    """Draw a scene in ``width`` x ``height`` cells.

    ``zoom`` > 1 shows less of the map, around ``centre`` (default the map's middle).

    Examples
    --------
    >>> square = np.array([[0, 0], [2, 0], [2, 2], [0, 2], [0, 0]], dtype=float)
    >>> picture = draw(MapScene((0, 0, 2, 2), obstacles=(square,)), 4, 2)
    >>> print(picture.text(), end="")
    ⣿⣿⣿⣿
    ⣿⣿⣿⣿
    """
    width, height = max(int(width), 1), max(int(height), 1)
    view = _view(scene.bounds, max(zoom, 1e-3), centre)
    canvas = _Canvas(view, width, height)
    static, static_layers = _static(scene, canvas, (view, width, height))
    bits, layers = static.copy(), static_layers.copy()

    if scene.executed is not None:
        _paint(canvas, bits, layers, Layer.EXECUTED, (scene.executed,), canvas.line)
    chars = np.where(bits > 0, bits + _BRAILLE, ord(" ")).astype(np.uint32)
    markers = [(Layer.TARGET, p) for p in scene.targets]
    markers += [(layer, p) for layer, p in ((Layer.HIGHLIGHT, scene.highlight),
                                            (Layer.VEHICLE, scene.vehicle)) if p is not None]
    for layer, point in markers:
        rows, cols = canvas.to_dots(np.asarray(point, dtype=float).reshape(1, 2))
        row, col = int(rows[0]) // 4, int(cols[0]) // 2
        if 0 <= row < height and 0 <= col < width:
            chars[row, col] = ord(_MARKERS[layer])
            layers[row, col] = layer
    rows = tuple("".join(map(chr, row)) for row in chars)
    x0, y1 = canvas.x0, canvas.y1
    shown = (x0, y1 - canvas.step * canvas.dots_y, x0 + canvas.step * canvas.dots_x, y1)
    return MapPicture(rows, layers, shown, canvas.step * 2)


def _paint(canvas: _Canvas, bits: np.ndarray, layers: np.ndarray, layer: Layer, shapes,
           draw_one) -> None:
    """Light the dots of ``shapes`` (rings or paths) and mark their cells with ``layer``."""
    if not shapes:
        return
    mask = canvas.empty()
    for shape in shapes:
        draw_one(mask, shape)
    cell_bits = canvas.cells(mask)
    bits |= cell_bits
    layers[cell_bits > 0] = np.maximum(layers[cell_bits > 0], layer)


# The layers that do not move while the vehicle does, drawn once per geometry and view and kept:
# the model's (obstacles, regions) and, over them, the planned paths (new with each leg and
# replan), so that a step draws only the path executed and the markers. Arrays are compared by
# identity: a new model or a replan is a new drawing.
_KEPT = 4
_model_layers: list[tuple[tuple, tuple, tuple[np.ndarray, np.ndarray]]] = []
_planned_layers: list[tuple[tuple, tuple, tuple[np.ndarray, np.ndarray]]] = []


def _kept(cache: list, key: tuple, geometry: tuple, draw_layers) -> tuple[np.ndarray, np.ndarray]:
    for cached_key, cached_geometry, drawn in cache:
        if cached_key == key and all(len(a) == len(b) and all(x is y for x, y in zip(a, b))
                                     for a, b in zip(cached_geometry, geometry)):
            return drawn
    drawn = draw_layers()
    cache.insert(0, (key, geometry, drawn))
    del cache[_KEPT:]
    return drawn


def _static(scene: MapScene, canvas: _Canvas, key: tuple) -> tuple[np.ndarray, np.ndarray]:
    def model() -> tuple[np.ndarray, np.ndarray]:
        bits = np.zeros((canvas.height, canvas.width), dtype=np.uint16)
        layers = np.zeros((canvas.height, canvas.width), dtype=np.uint8)
        _paint(canvas, bits, layers, Layer.OBSTACLE, scene.obstacles, canvas.fill)
        _paint(canvas, bits, layers, Layer.SAFE_REGION, scene.safe_regions, canvas.line)
        _paint(canvas, bits, layers, Layer.INTEREST, scene.interest_regions, canvas.line)
        return bits, layers

    base = _kept(_model_layers, key,
                 (scene.obstacles, scene.safe_regions, scene.interest_regions), model)

    def planned() -> tuple[np.ndarray, np.ndarray]:
        bits, layers = base[0].copy(), base[1].copy()
        _paint(canvas, bits, layers, Layer.PLANNED, scene.planned, canvas.line)
        return bits, layers

    return _kept(_planned_layers, key, (scene.obstacles, scene.safe_regions,
                                        scene.interest_regions, scene.planned), planned)


def legend(picture: MapPicture) -> str:
    """One line naming what the picture shows and its scale."""
    shown = {Layer(v) for v in np.unique(picture.layers)} - {Layer.EMPTY}
    names = [(Layer.OBSTACLE, "⣿ obstacles"), (Layer.SAFE_REGION, "⠉ safe regions"),
             (Layer.INTEREST, "⠒ interest regions"), (Layer.PLANNED, "⠤ planned path"),
             (Layer.EXECUTED, "⠶ executed path"), (Layer.TARGET, "◆ targets"),
             (Layer.HIGHLIGHT, "◎ selected"), (Layer.VEHICLE, "● vehicle")]
    parts = [text for layer, text in names if layer in shown]
    return f"{', '.join(parts)}; one cell is {picture.metres_per_cell:.2g} m wide\n"

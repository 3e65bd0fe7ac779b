"""The braille map: lit dots checked against shapely's point-in-polygon, markers and layers."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
import shapely
from shapely.geometry import Polygon

from console.mapview import Layer, MapScene, draw, legend

_BITS = [[0x01, 0x08], [0x02, 0x10], [0x04, 0x20], [0x40, 0x80]]


def _dots(picture) -> np.ndarray:
    """The lit dots of a picture, read back from its characters (rows from the top)."""
    height, width = len(picture.rows), len(picture.rows[0])
    lit = np.zeros((4 * height, 2 * width), dtype=bool)
    for r, row in enumerate(picture.rows):
        for c, char in enumerate(row):
            code = ord(char) - 0x2800
            if 0 <= code < 256:
                for i in range(4):
                    for j in range(2):
                        lit[4 * r + i, 2 * c + j] = bool(code & _BITS[i][j])
    return lit


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0.5, 9.5), st.floats(0.5, 9.5)), min_size=3, max_size=7))
def test_filled_dots_are_the_polygon_within_a_dot(points):
    polygon = Polygon(points).convex_hull
    if not isinstance(polygon, Polygon) or polygon.area < 1e-3:
        return
    ring = np.asarray(polygon.exterior.coords)
    picture = draw(MapScene((0, 0, 10, 10), obstacles=(ring,)), 20, 10)
    lit = _dots(picture)
    x0, _, _, y1 = picture.bounds
    step = picture.metres_per_cell / 2
    rows, cols = np.indices(lit.shape)
    xs, ys = x0 + (cols + 0.5) * step, y1 - (rows + 0.5) * step
    surely_in = shapely.contains_xy(polygon.buffer(-step), xs, ys)
    surely_out = ~shapely.contains_xy(polygon.buffer(step), xs, ys)
    assert lit[surely_in].all()
    assert not lit[surely_out].any()


def test_markers_and_layers():
    square = np.array([[0, 0], [4, 0], [4, 4], [0, 4], [0, 0]], dtype=float)
    path = np.array([[5.0, 1.0], [9.0, 1.0]])
    scene = MapScene((0, 0, 10, 5), obstacles=(square,), planned=(path,), targets=((8.0, 4.0),),
                     vehicle=(5.0, 1.0))
    picture = draw(scene, 20, 5)
    text = "".join(picture.rows)
    assert text.count("●") == 1 and text.count("◆") == 1
    assert picture.layers.max() == Layer.VEHICLE
    assert (picture.layers == Layer.PLANNED).any() and (picture.layers == Layer.OBSTACLE).any()
    assert "planned path" in legend(picture) and "vehicle" in legend(picture)


def test_zoom_shows_less_around_the_centre():
    square = np.array([[4, 4], [6, 4], [6, 6], [4, 6], [4, 4]], dtype=float)
    scene = MapScene((0, 0, 10, 10), obstacles=(square,))
    whole, zoomed = draw(scene, 20, 10), draw(scene, 20, 10, zoom=2.0)
    assert _dots(zoomed).sum() > 3 * _dots(whole).sum()
    assert zoomed.metres_per_cell == whole.metres_per_cell / 2


def test_a_point_outside_the_view_is_not_drawn():
    picture = draw(MapScene((0, 0, 10, 10), vehicle=(50.0, 50.0)), 10, 5)
    assert "●" not in "".join(picture.rows)

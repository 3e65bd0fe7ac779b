"""Algorithm 3 and the interest regions, against the literal loop and hand-made scenes."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from engine.motion.geometry import (
    interest_region,
    obstacle_polygons,
    obstacles_from_boxes,
    project_triangles,
    relevant_faces,
    relevant_faces_by_loop,
)


@st.composite
def meshes(draw):
    count = draw(st.integers(1, 40))
    vertices = draw(arrays(np.float64, (count, 3),
                           elements=st.floats(-1, 3, allow_nan=False, width=32)))
    faces = draw(arrays(np.int64, (draw(st.integers(0, 60)), 3),
                        elements=st.integers(0, count - 1)))
    return vertices, faces


@settings(max_examples=200, deadline=None)
@given(meshes(), st.floats(0.05, 3))
def test_the_vectorised_filter_keeps_exactly_what_the_literal_loop_keeps(mesh, height):
    vertices, faces = mesh
    np.testing.assert_array_equal(relevant_faces(vertices, faces, height),
                                  relevant_faces_by_loop(vertices, faces, height))


def test_the_band_bounds_are_inclusive_and_the_floor_is_dropped():
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 0.05], [0, 0, 1.0],
                         [0, 0, 1.0001], [0, 0, 0.049]])
    faces = np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4], [0, 1, 5], [0, 1, 6], [5, 6, 3]])
    assert relevant_faces(vertices, faces, height=1.0).tolist() == [1, 2, 5]


@pytest.mark.parametrize("vertices, faces, complaint", [
    (np.zeros((3, 2)), np.array([[0, 1, 2]]), "N x 3"),
    (np.zeros((3, 3)), np.array([[0, 1]]), "M x 3"),
    (np.zeros((3, 3)), np.array([[0, 1, 3]]), "outside 0..2"),
])
def test_malformed_meshes_are_refused_with_a_plain_message(vertices, faces, complaint):
    with pytest.raises(ValueError, match=complaint):
        relevant_faces(vertices, faces, 1.0)


def test_a_height_below_the_floor_offset_is_refused():
    with pytest.raises(ValueError, match="below the floor offset"):
        relevant_faces(np.zeros((3, 3)), np.array([[0, 1, 2]]), 0.01)


def _room_mesh() -> trimesh.Trimesh:
    """A 2 m high wall along x, a 0.75 m table, and a lamp hanging above the robot's height."""
    wall = trimesh.creation.box(extents=[4, 0.1, 2]).subdivide().subdivide()
    wall.apply_translation([2, 0, 1])
    table = trimesh.creation.box(extents=[1, 0.6, 0.75])
    table.apply_translation([2, 2, 0.375])
    lamp = trimesh.creation.box(extents=[0.3, 0.3, 0.2])
    lamp.apply_translation([3.5, 2, 1.9])
    floor = trimesh.creation.box(extents=[6, 6, 0.01])
    floor.apply_translation([2, 1, -0.005])
    return trimesh.util.concatenate([wall, table, lamp, floor])


def test_obstacles_of_a_room_are_the_wall_and_the_table_but_not_the_lamp_or_floor():
    mesh = _room_mesh()
    kept = relevant_faces(mesh.vertices, mesh.faces, height=1.0)
    obstacles = obstacle_polygons(project_triangles(mesh.vertices, mesh.faces[kept]))
    assert len(obstacles) == 2
    wall, table = sorted(obstacles, key=lambda p: p.bounds[1])
    assert wall.bounds == pytest.approx((-0.01, -0.06, 4.01, 0.06), abs=0.011)
    # The table's sides are vertical faces: their strips grow it by half the thickness all round.
    assert table.bounds == pytest.approx((1.49, 1.69, 2.51, 2.31), abs=1e-6)
    lamp = shapely.box(3.35, 1.85, 3.65, 2.15)
    assert not any(o.intersects(lamp) for o in obstacles)


def test_a_vertical_face_becomes_a_strip_not_nothing():
    triangles = np.array([[[0, 0], [3, 0], [3, 0]], [[1, 1], [1, 2], [1, 2]]], float)
    strips = obstacle_polygons(triangles, thickness=0.04)
    assert len(strips) == 2
    assert sorted(round(s.area, 6) for s in strips) == [0.04, 0.12]


def test_repeated_edges_of_a_tessellated_wall_merge_into_one_obstacle():
    edge = np.array([[0, 0], [2, 0], [2, 0]], float)
    (strip,) = obstacle_polygons(np.repeat(edge[None], 500, axis=0), thickness=0.02)
    assert strip.area == pytest.approx(0.04)


def test_no_triangles_no_obstacles():
    assert obstacle_polygons(np.zeros((0, 3, 2))) == ()


def test_obstacles_from_boxes_keep_the_boxes_the_agent_could_touch():
    low = np.array([[0, 0, 0], [5, 5, 1.5], [2, 0, 0]])
    high = np.array([[1, 1, 0.8], [6, 6, 2.0], [3, 1, 0.02]])
    (footprint,) = obstacles_from_boxes(low, high, height=1.0)
    assert footprint.bounds == (0.0, 0.0, 1.0, 1.0)


def test_an_interest_region_contains_its_object_with_the_margin():
    low, high = np.array([1.0, 2.0, 0.0]), np.array([1.4, 2.3, 0.9])
    region = interest_region(low, high, delta=0.5)
    assert region.contains(shapely.box(1.0, 2.0, 1.4, 2.3))
    assert region.bounds == pytest.approx((0.5, 1.5, 1.9, 2.8))
    with pytest.raises(ValueError, match="must not be negative"):
        interest_region(low, high, -1)

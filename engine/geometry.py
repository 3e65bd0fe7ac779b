"""The executive's 2D geometry: which mesh faces are obstacles, their merged polygons, and regions.

Algorithm 3 of the thesis, vectorised over whole face arrays, and the interest regions around
targets. Inputs are numpy arrays (vertices N x 3, faces M x 3, boxes K x 3); outputs are numpy
arrays and shapely polygons. It knows nothing of scene graphs, files or missions.
"""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import Polygon, box

__all__ = [
    "Z_OFFSET",
    "relevant_faces",
    "relevant_faces_by_loop",
    "project_triangles",
    "obstacle_polygons",
    "obstacles_from_boxes",
    "fill_narrow_holes",
    "simplify_outward",
    "floor_height",
    "interest_region",
]

Z_OFFSET = 0.05
"""Metres above the floor below which a vertex is ground the agent drives over (thesis, alg. 3)."""


def _check_mesh(vertices: np.ndarray, faces: np.ndarray) -> None:
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"vertices must be an N x 3 array, not {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"faces must be an M x 3 array of vertex indices, not {faces.shape}")
    if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise ValueError(f"faces refer to vertices outside 0..{len(vertices) - 1}")


def relevant_faces(vertices: np.ndarray, faces: np.ndarray, height: float,
                   z_offset: float = Z_OFFSET, floor: float = 0.0) -> np.ndarray:
    """Indices of the faces with at least one vertex at a height the agent could touch.

    Parameters
    ----------
    vertices
        N x 3 float array, metres, z up.
    faces
        M x 3 integer array of vertex indices.
    height
        The agent's height H: vertices above it cannot touch the agent.
    z_offset
        Vertices below it (above the floor) are floor the agent drives over.
    floor
        The floor's height: both bounds are measured from it, not from z = 0.

    Returns
    -------
    numpy.ndarray
        Sorted indices into ``faces`` of the faces kept: those with a vertex z in
        [floor + z_offset, floor + height].

    Examples
    --------
    >>> v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 0.5], [0, 0, 3]], float)
    >>> relevant_faces(v, np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4]]), height=1.0)
    array([1])
    """
    vertices = np.asarray(vertices, dtype=float)
    faces = np.asarray(faces)
    _check_mesh(vertices, faces)
    if height < z_offset:
        raise ValueError(f"the agent height {height} m is below the floor offset {z_offset} m")
    z = vertices[:, 2] - floor
    vertex_in_band = (z >= z_offset) & (z <= height)
    return np.flatnonzero(vertex_in_band[faces].any(axis=1))


def relevant_faces_by_loop(vertices: np.ndarray, faces: np.ndarray, height: float,
                           z_offset: float = Z_OFFSET) -> np.ndarray:
    """Algorithm 3 as the thesis writes it, one face and one vertex at a time.

    The reference that relevant_faces is tested and benchmarked against; never used for work.
    """
    kept = []
    for index, face in enumerate(faces):
        for vertex in face:
            if z_offset <= vertices[vertex][2] <= height:
                kept.append(index)
                break
    return np.array(kept, dtype=np.intp)


def project_triangles(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The faces dropped onto z = 0: a K x 3 x 2 array of triangle corners."""
    vertices = np.asarray(vertices, dtype=float)
    faces = np.asarray(faces)
    _check_mesh(vertices, faces)
    return vertices[faces][:, :, :2]


def obstacle_polygons(triangles: np.ndarray, thickness: float = 0.02,
                      resolution: float = 0.001) -> tuple[Polygon, ...]:
    """Merge projected triangles into obstacle polygons.

    A vertical face (a wall, a table leg) projects to a sliver of no area that a union would drop;
    such a triangle stands for the strip of width ``thickness`` around its longest edge instead.
    A finely tessellated wall projects many faces onto the same edge, so strips are deduplicated
    (to ``resolution``) before the union: that is most of the speed.

    Parameters
    ----------
    triangles
        K x 3 x 2 array from project_triangles.
    thickness
        Width, in metres, given to faces that project to (almost) nothing.
    resolution
        Edges whose ends agree to this many metres are one edge.

    Returns
    -------
    tuple of shapely.Polygon
        Disjoint polygons, largest first.

    Examples
    --------
    >>> wall = np.array([[[0, 0], [4, 0], [4, 0]], [[0, 0], [0, 0], [4, 0]]], float)
    >>> (strip,) = obstacle_polygons(wall, thickness=0.1)
    >>> round(strip.area, 6), strip.bounds
    (0.4, (0.0, -0.05, 4.0, 0.05))
    """
    triangles = np.asarray(triangles, dtype=float)
    if triangles.ndim != 3 or triangles.shape[1:] != (3, 2):
        raise ValueError(f"triangles must be a K x 3 x 2 array, not {triangles.shape}")
    if not len(triangles):
        return ()
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    area = np.abs((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0]) / 2
    edges = np.stack([b - a, c - b, a - c], axis=1)
    lengths = np.linalg.norm(edges, axis=2)
    longest = lengths.argmax(axis=1)
    # Thinner than the strip would be: the triangle's height over its longest edge < thickness.
    thin = area < lengths[np.arange(len(triangles)), longest] * thickness / 2

    solid = triangles[~thin]
    pieces = [shapely.polygons(np.concatenate([solid, solid[:, :1]], axis=1))]

    rows = np.arange(thin.sum())
    starts = triangles[thin][rows, longest[thin]]
    segments = np.round(np.concatenate([starts, starts + edges[thin][rows, longest[thin]]], axis=1)
                        / resolution).astype(np.int64)
    backwards = (segments[:, 0] > segments[:, 2]) | (
        (segments[:, 0] == segments[:, 2]) & (segments[:, 1] > segments[:, 3]))
    segments[backwards] = segments[backwards][:, [2, 3, 0, 1]]
    segments = np.unique(segments, axis=0) * resolution
    starts, ends = segments[:, :2], segments[:, 2:]
    directions = ends - starts
    norms = np.linalg.norm(directions, axis=1)
    keep = norms > resolution
    starts, ends, directions, norms = starts[keep], ends[keep], directions[keep], norms[keep]
    offset = np.stack([-directions[:, 1], directions[:, 0]], axis=1) * (
        thickness / 2 / norms[:, None])
    pieces.append(shapely.polygons(np.stack(
        [starts + offset, ends + offset, ends - offset, starts - offset, starts + offset], axis=1)))

    merged = shapely.union_all(np.concatenate(pieces))
    # Tessellation leaves runs of collinear vertices along every wall; they carry no shape.
    return _parts(shapely.simplify(merged, resolution, preserve_topology=True))


def _parts(geometry) -> tuple[Polygon, ...]:
    parts = [g for g in getattr(geometry, "geoms", [geometry])
             if isinstance(g, Polygon) and g.area > 0]
    return tuple(sorted(parts, key=lambda p: -p.area))


def fill_narrow_holes(obstacles: tuple[Polygon, ...], radius: float) -> tuple[Polygon, ...]:
    """Fill the holes of obstacles that a disc of ``radius`` cannot fit in.

    The inside of a wall (its two faces project to two strips) or of a tall cupboard is a hole in
    the merged polygon, but no robot can be there; keeping it would only add vertices and
    invite a trajectory into it.

    >>> ring = shapely.box(0, 0, 4, 1).difference(shapely.box(0.1, 0.1, 3.9, 0.9))
    >>> [len(p.interiors) for p in fill_narrow_holes((ring,), 0.45)]
    [0]
    >>> [len(p.interiors) for p in fill_narrow_holes((ring,), 0.3)]
    [1]
    """
    filled = []
    for obstacle in obstacles:
        holes = [h for h in obstacle.interiors if not Polygon(h).buffer(-radius).is_empty]
        filled.append(Polygon(obstacle.exterior, holes) if len(holes) != len(obstacle.interiors)
                      else obstacle)
    return tuple(filled)


def floor_height(vertices: np.ndarray | None, box_bottoms: np.ndarray) -> tuple[float, str]:
    """The floor's z and where it came from: the mesh, else the objects' bounding boxes.

    A mapped floor is the lowest dense layer of the mesh: the 2nd percentile of its vertex
    heights (a few stray vertices below it do not count). Without a mesh, the 2nd percentile of
    the objects' box bottoms: objects stand on the floor. (Places are not used: a mapper puts
    them at its own height above the floor, which the file does not say.)

    >>> floor_height(None, np.array([-0.8, -0.78, -0.2, 0.5]))[0] < -0.77
    True
    """
    if vertices is not None and len(vertices):
        return float(np.percentile(np.asarray(vertices)[:, 2], 2)), "the mesh"
    if len(box_bottoms):
        return float(np.percentile(box_bottoms, 2)), "the objects' bounding boxes"
    return 0.0, "nothing (no mesh, no boxes): z = 0"


def obstacles_from_boxes(box_min: np.ndarray, box_max: np.ndarray, height: float,
                         z_offset: float = Z_OFFSET, floor: float = 0.0) -> tuple[Polygon, ...]:
    """Obstacles for a scene graph without a mesh: the footprints of boxes the agent could touch.

    A box counts when its vertical extent meets [floor + z_offset, floor + height]. ``box_min``
    and ``box_max`` are K x 3 arrays of opposite corners.
    """
    box_min = np.atleast_2d(np.asarray(box_min, dtype=float))
    box_max = np.atleast_2d(np.asarray(box_max, dtype=float))
    if box_min.shape != box_max.shape or box_min.shape[1:] != (3,):
        raise ValueError(f"boxes must be two K x 3 arrays, not {box_min.shape} and {box_max.shape}")
    touches = (box_max[:, 2] >= floor + z_offset) & (box_min[:, 2] <= floor + height)
    footprints = shapely.box(box_min[touches, 0], box_min[touches, 1],
                             box_max[touches, 0], box_max[touches, 1])
    if not len(footprints):
        return ()
    return _parts(shapely.union_all(footprints))


def simplify_outward(obstacles: tuple[Polygon, ...], tolerance: float = 0.01
                     ) -> tuple[Polygon, ...]:
    """Obstacle outlines with fewer, longer edges, never smaller than the obstacles they replace.

    Each outline is simplified (Douglas-Peucker within ``tolerance``, keeping its topology), then
    grown by the farthest any original point now sticks out of it, so that it contains the
    original; an outline the two steps cannot make contain the original is kept as it was.

    >>> steps = Polygon([(0, 0), (1, 0), (1, 0.005), (1.005, 0.005), (1.005, 1), (0, 1)])
    >>> (simple,) = simplify_outward((steps,))
    >>> simple.contains(steps), len(simple.exterior.coords) < len(steps.exterior.coords)
    (True, True)
    """
    if not obstacles:
        return ()
    original = np.array(obstacles, dtype=object)
    simple = shapely.simplify(original, tolerance, preserve_topology=True)
    result = []
    for before, after in zip(original, simple):
        outside = before.difference(after)
        if not outside.is_empty:
            corners = shapely.points(shapely.get_coordinates(outside))
            grow = float(shapely.distance(after, corners).max())
            after = after.buffer(grow + 1e-9, join_style="mitre", mitre_limit=2.0)
        result.append(after if isinstance(after, Polygon) and after.contains(before)
                      else before)
    return tuple(result)


def interest_region(box_min: np.ndarray, box_max: np.ndarray, delta: float) -> Polygon:
    """A target's interest region: its bounding box grown by ``delta`` on every side, in 2D.

    >>> interest_region(np.array([1, 1, 0]), np.array([2, 3, 1]), 0.5).bounds
    (0.5, 0.5, 2.5, 3.5)
    """
    if delta < 0:
        raise ValueError(f"the dilation delta must not be negative, not {delta}")
    (x0, y0), (x1, y1) = np.asarray(box_min, float)[:2], np.asarray(box_max, float)[:2]
    return box(x0 - delta, y0 - delta, x1 + delta, y1 + delta)

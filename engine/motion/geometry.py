"""The executive's 2D geometry: which mesh faces are obstacles, their merged polygons, regions, paths.

Algorithm 3 of the thesis, vectorised over whole face arrays, the interest regions around
targets, shortest paths through a polygonal free space (its visibility graph), and the polygon
helpers the rest of engine.motion and engine.grounding share (``polygons``, ``ccw_vertices``).
Inputs are numpy arrays (vertices N x 3, faces M x 3, boxes K x 3) and shapely polygons; outputs
are numpy arrays and shapely polygons. It knows nothing of scene graphs, files or missions.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import networkx as nx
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
    "polygons",
    "ccw_vertices",
    "VisibilityGraph",
    "visibility_graph",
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
    return polygons(shapely.simplify(merged, resolution, preserve_topology=True), min_area=0.0)


def polygons(geometry, min_area: float = 1e-9) -> tuple[Polygon, ...]:
    """The polygons of a shapely geometry (of any kind, or None) larger than ``min_area``,
    largest first.

    Obstacles keep every piece (``min_area=0``): a speck grows into a disc the robot's size once
    dilated. Free space drops the slivers that cutting leaves along edges.
    """
    parts = [g for g in shapely.get_parts(geometry)
             if isinstance(g, Polygon) and not g.is_empty and g.area > min_area]
    return tuple(sorted(parts, key=lambda p: -p.area))


def ccw_vertices(polygon: Polygon) -> np.ndarray:
    """A polygon's exterior as k x 2 counter-clockwise vertices, the closing one left out."""
    ring = shapely.geometry.polygon.orient(polygon, 1.0).exterior
    return np.asarray(ring.coords, dtype=float)[:-1, :2]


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
    return polygons(shapely.union_all(footprints), min_area=0.0)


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


def _side(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Twice the signed area of (o, a, b): > 0 when b is left of the ray o -> a."""
    return (a - o)[..., 0] * (b - o)[..., 1] - (a - o)[..., 1] * (b - o)[..., 0]


def _blocked(segments: np.ndarray, edges: np.ndarray, tree: shapely.STRtree) -> np.ndarray:
    """Which segments (S x 2 x 2) properly cross an outline edge (touching does not count)."""
    blocked = np.zeros(len(segments), dtype=bool)
    if not len(segments):
        return blocked
    lines, outline = tree.query(shapely.linestrings(segments), predicate="intersects")
    a, b = segments[lines, 0], segments[lines, 1]
    c, d = edges[outline, 0], edges[outline, 1]
    eps = 1e-10
    proper = ((_side(a, b, c) * _side(a, b, d) < -eps)
              & (_side(c, d, a) * _side(c, d, b) < -eps))
    blocked[lines[proper]] = True
    return blocked


@dataclass(frozen=True)
class VisibilityGraph:
    """The reflex corners of a free space and the straight free segments between them.

    A shortest path through a polygonal free space bends only at reflex corners, so Dijkstra
    over this graph (with the path's two ends joined to the corners they see) finds it.

    Attributes
    ----------
    corners
        V x 2: the reflex corners.
    before, after
        V x 2: each corner's neighbours on its ring.
    edges
        E x 2 x 2: the outline segments of the free space (what blocks a straight line).
    links
        L x 2 corner indices joined by a free segment, and ``lengths`` theirs (L).
    """

    corners: np.ndarray
    before: np.ndarray
    after: np.ndarray
    edges: np.ndarray
    links: np.ndarray
    lengths: np.ndarray

    @functools.cached_property
    def _tree(self) -> shapely.STRtree:
        return shapely.STRtree(shapely.linestrings(self.edges))

    def shortest_paths(self, points) -> tuple[np.ndarray, list[list[np.ndarray | None]]]:
        """Shortest path lengths between every pair of ``points`` (K x 2), and the paths.

        Returns a K x K array (inf where no path joins two points) and ``paths[i][j]``, the
        polyline (N x 2) of each finite one. A point outside the free space joins the corners it
        sees all the same: its lengths are then lower bounds only.
        """
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        corners, size, count = self.corners, len(self.corners), len(points)
        pi, ci = np.meshgrid(np.arange(count), np.arange(size), indexing="ij")
        pi, ci = pi.ravel(), ci.ravel()
        # From a free point, a corner is worth joining only along a tangent of it.
        tangent = (_side(corners[ci], points[pi], self.before[ci])
                   * _side(corners[ci], points[pi], self.after[ci]) >= -1e-12)
        pi, ci = pi[tangent], ci[tangent]
        a, b = np.triu_indices(count, 1)
        segments = np.concatenate([np.stack([points[pi], corners[ci]], axis=1),
                                   np.stack([points[a], points[b]], axis=1)])
        visible = ~_blocked(segments, self.edges, self._tree)
        to_corner, direct = visible[:len(pi)], visible[len(pi):]
        lengths = np.linalg.norm(segments[:, 0] - segments[:, 1], axis=1)
        graph = nx.Graph()
        graph.add_nodes_from(range(size + count))
        graph.add_weighted_edges_from(zip(self.links[:, 0].tolist(), self.links[:, 1].tolist(),
                                          self.lengths.tolist()))
        graph.add_weighted_edges_from(zip((pi[to_corner] + size).tolist(),
                                          ci[to_corner].tolist(),
                                          lengths[:len(pi)][to_corner].tolist()))
        graph.add_weighted_edges_from(zip((a[direct] + size).tolist(),
                                          (b[direct] + size).tolist(),
                                          lengths[len(pi):][direct].tolist()))
        nodes = np.vstack([corners, points])
        table = np.full((count, count), np.inf)
        paths: list[list[np.ndarray | None]] = [[None] * count for _ in range(count)]
        for i in range(count):
            found, routes = nx.single_source_dijkstra(graph, size + i)
            for j in range(count):
                if size + j in found:
                    table[i, j] = found[size + j]
                    paths[i][j] = nodes[routes[size + j]]
        return table, paths


# Corners whose pairs are tested at once.
_BLOCK = 256


def visibility_graph(free) -> VisibilityGraph:
    """The visibility graph of a free space ((Multi)Polygon, free space inside its rings)."""
    corners, before, after, edges = [], [], [], []
    for part in polygons(free):
        part = shapely.geometry.polygon.orient(part, 1.0)   # free space on the left of each ring
        for ring in (part.exterior, *part.interiors):
            ring_xy = np.asarray(ring.coords)[:-1]
            previous, following = np.roll(ring_xy, 1, axis=0), np.roll(ring_xy, -1, axis=0)
            # A right turn with free space on the left is a corner that paths bend around.
            reflex = _side(previous, ring_xy, following) < -1e-12
            corners.append(ring_xy[reflex])
            before.append(previous[reflex])
            after.append(following[reflex])
            edges.append(np.stack([ring_xy, following], axis=1))
    corners_a = np.vstack(corners) if corners else np.zeros((0, 2))
    before_a = np.vstack(before) if before else np.zeros((0, 2))
    after_a = np.vstack(after) if after else np.zeros((0, 2))
    edges_a = np.vstack(edges) if edges else np.zeros((0, 2, 2))
    tree = shapely.STRtree(shapely.linestrings(edges_a))
    size = len(corners_a)
    found_i, found_j = [], []
    for first in range(0, size, _BLOCK):   # rows in blocks: memory stays linear in the corners
        i, j = np.nonzero(np.arange(first, min(first + _BLOCK, size))[:, None]
                          < np.arange(size)[None, :])
        i += first
        # A shortest path only leaves a corner along a line that keeps the corner's two outline
        # neighbours on one side (a bitangent); the rest cannot be on one and are not tested.
        keep = ((_side(corners_a[i], corners_a[j], before_a[i])
                 * _side(corners_a[i], corners_a[j], after_a[i]) >= -1e-12)
                & (_side(corners_a[j], corners_a[i], before_a[j])
                   * _side(corners_a[j], corners_a[i], after_a[j]) >= -1e-12))
        i, j = i[keep], j[keep]
        visible = ~_blocked(np.stack([corners_a[i], corners_a[j]], axis=1), edges_a, tree)
        found_i.append(i[visible])
        found_j.append(j[visible])
    i = np.concatenate(found_i) if found_i else np.zeros(0, dtype=int)
    j = np.concatenate(found_j) if found_j else np.zeros(0, dtype=int)
    graph = VisibilityGraph(corners_a, before_a, after_a, edges_a, np.stack([i, j], axis=1),
                            np.linalg.norm(corners_a[i] - corners_a[j], axis=1))
    graph.__dict__["_tree"] = tree
    return graph

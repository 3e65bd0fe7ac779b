"""Algorithm 3's space: where a vehicle's centre may be, and where it may stand at each target.

Owns the ConfigurationSpace of each vehicle (its obstacles dilated by its radius, the free space
inside the building, its connected parts, shortest free paths and their lower bounds) with its disk
cache, and each target's InterestRegion. Below engine.grounding.ground, which puts the tour and
its legs through it; it plans nothing and knows no mission.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import shapely
import shapely.ops
from shapely.geometry import MultiPolygon, Point, Polygon

from engine.cache import (DamagedEntry, library_versions, read_arrays, rebuilt_note,
                          unwritable_note, write_arrays)
from engine.motion.geometry import (VisibilityGraph, fill_narrow_holes, floor_height, interest_region,
                                    obstacle_polygons, obstacles_from_boxes, polygons,
                                    project_triangles, relevant_faces, simplify_outward,
                                    visibility_graph)
from engine.motion.vehicles import Vehicle, vehicles_to_data
from engine.scene.dsg import Layer, SceneGraph
from grammar.errors import GroundplanError

__all__ = ["ConfigurationSpace", "configuration_space", "VehicleFitsNowhereError", "InterestRegion",
           "target_box", "region_of"]

# How much of each circular arc of a dilation the exact free space keeps: 8 segments a quarter
# (the polygon lies within 2.2 mm of the exact disc buffer for a 0.45 m robot).
_QUAD_SEGMENTS = 8

# A vertical face projects to a segment; it stands for a strip this wide (m), and outlines are
# simplified to within _SIMPLIFY (m), never shrinking. Both keep the free space within 0.02 % of
# the one the mesh's exact projection leaves (737.46 of 737.56 m2 in the office for the shipped
# robot; a 2 cm strip and 1 cm simplification lost 14.5 m2, 2 %, so the cover's share of it was
# overstated): the free space is what a user measures from the mesh.
_WALL_STRIP = 0.001
_SIMPLIFY = 0.003


@dataclass(frozen=True)
class ConfigurationSpace:
    """Where one vehicle's centre may be: the building minus its obstacles dilated by its radius.

    Attributes
    ----------
    vehicle
        The vehicle it is for.
    obstacles
        The merged, undilated obstacle outlines (simplified outward, never smaller).
    dilated
        The obstacles grown by the vehicle's radius (a shapely buffer, arcs as 8 chords a
        quarter circle).
    free
        The building's footprint minus ``dilated``: a (Multi)Polygon; without a mesh, only the
        part of it the scene graph's places show free (see _shown_free).
    components
        The connected parts of ``free``, largest first.
    footprint
        The building's outline the free space is cut from.
    bounds
        ``footprint``'s (x_min, y_min, x_max, y_max).
    floor
        The floor's z, and ``floor_source`` where it came from.
    obstacle_source, mesh_faces, kept_faces, note
        Where the obstacles came from ("mesh" or "bounding boxes"), the mesh's faces and those
        the obstacle filter kept, and what the obstacles lack (a warning, or "").
    cache_note
        What the disk cache said while giving this space (an entry rebuilt, a folder that
        cannot be written), or "".

    relaxed_free
        A slightly larger free space: the footprint minus the obstacles dilated with one chord
        per quarter circle (that dilation lies inside the exact one).

    Shortest paths (``distances``) run through a visibility graph of the
    reflex corners of ``relaxed_free``: their lengths are therefore never longer than any path
    a vehicle of this radius can drive, so they are true lower bounds; a path may cut a corner
    by at most the chord's depth (0.29 of the radius), a few centimetres of length a corner.
    """

    vehicle: Vehicle
    obstacles: tuple[Polygon, ...]
    dilated: Polygon | MultiPolygon
    free: Polygon | MultiPolygon
    components: tuple[Polygon, ...]
    footprint: Polygon
    floor: float
    floor_source: str
    relaxed_free: Polygon | MultiPolygon = field(repr=False)
    obstacle_source: str = "mesh"
    mesh_faces: int = 0
    kept_faces: int = 0
    note: str = ""
    cache_note: str = field(default="", compare=False)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        return tuple(float(b) for b in self.footprint.bounds)

    @functools.cached_property
    def _graph(self) -> VisibilityGraph:
        return visibility_graph(self.relaxed_free)

    def component_of(self, point) -> int | None:
        """The index in ``components`` of the part holding ``point`` (x, y), or None."""
        where = Point(float(point[0]), float(point[1]))
        for index, part in enumerate(self.components):
            if part.covers(where):
                return index
        return None

    def nearest_free(self, point) -> tuple[float, float]:
        """The point of the free space nearest ``point``."""
        where = Point(float(point[0]), float(point[1]))
        if self.free.is_empty:
            return float(point[0]), float(point[1])
        nearest = shapely.ops.nearest_points(self.free, where)[0]
        return float(nearest.x), float(nearest.y)

    def distances(self, points) -> tuple[np.ndarray, list[list[np.ndarray | None]]]:
        """Shortest free-path lengths between every pair of ``points`` (K x 2), and the paths.

        Returns a K x K array of metres (inf where no path joins them) and ``paths[i][j]``, the
        polyline (N x 2) of each finite one. Points outside the free space join the corners they
        see all the same: the length is then a lower bound only.
        """
        return self._graph.shortest_paths(points)

    def narrowest_gap(self, a, b) -> float:
        """The widest vehicle (diameter, m) whose free space still joins ``a`` and ``b``.

        Found by bisection on the radius, to a centimetre; 0 when even a point cannot pass.
        """
        undilated = shapely.union_all(np.array(self.obstacles, dtype=object)) if self.obstacles \
            else Polygon()
        low, high = 0.0, self.vehicle.radius
        pa, pb = Point(*map(float, a[:2])), Point(*map(float, b[:2]))

        def joined(radius: float) -> bool:
            free = self.footprint.difference(undilated.buffer(radius, quad_segs=2)) if radius \
                else self.footprint.difference(undilated)
            return any(p.covers(pa) and p.covers(pb) for p in polygons(free))

        if not joined(low):
            return 0.0
        while high - low > 0.005:
            middle = (low + high) / 2
            low, high = (middle, high) if joined(middle) else (low, middle)
        return 2 * low

    def standing_area(self, region: Polygon, target: Polygon) -> Polygon | MultiPolygon:
        """The free part of ``region`` from which the vehicle faces ``target`` (its footprint).

        A free piece of the region counts when the straight line from its point nearest the
        target to the target crosses no obstacle beyond the target's box (grown by 2 cm): a
        piece behind a wall, in the next room or outside, does not.
        """
        pieces = polygons(region.intersection(self.free))
        nearby = [o for o in self.obstacles if o.distance(region) <= 1e-9]
        # The target's own outline is no wall; a wall it stands against still is.
        walls = (shapely.union_all(np.array(nearby, dtype=object)).difference(
            target.buffer(0.02, join_style="mitre")) if nearby else None)
        kept = []
        for piece in pieces:
            near_piece, near_target = shapely.ops.nearest_points(piece, target)
            reach = shapely.LineString([near_piece, near_target])
            if walls is None or not reach.crosses(walls) and not reach.within(walls):
                kept.append(piece)
        return shapely.union_all(np.array(kept, dtype=object)) if kept else Polygon()


def _footprint(scene: SceneGraph, obstacles: tuple[Polygon, ...]) -> Polygon:
    """The building's outline: its box, else the rooms' boxes, else around places and obstacles."""
    buildings = [n for n in scene.layer(Layer.BUILDINGS) if n.box is not None]
    if buildings:
        return shapely.union_all([shapely.box(n.box.min[0], n.box.min[1], n.box.max[0],
                                              n.box.max[1]) for n in buildings]).envelope
    points = [n.position[:2] for n in scene.layer(Layer.PLACES)]
    points += [xy for o in obstacles for xy in np.asarray(o.exterior.coords)]
    xy = np.asarray(points, dtype=float).reshape(-1, 2)
    xy = xy[np.isfinite(xy).all(axis=1)]   # a place at NaN is nowhere: it bounds nothing
    if not len(xy):
        return Polygon()
    margin = 1.0
    return shapely.box(*(xy.min(axis=0) - margin), *(xy.max(axis=0) + margin))


@functools.lru_cache(maxsize=4)
def _obstacles(scene: SceneGraph, height: float, radius: float
               ) -> tuple[tuple[Polygon, ...], str, int, int, str, float, str]:
    """A scene's obstacles for an agent of this size: kept, since every mission needs the same.

    Returns the polygons, their source, the mesh's face count, the faces kept, a warning, and
    the floor's height with where it came from.
    """
    mesh = scene.mesh
    boxed = [n for n in scene.layer(Layer.OBJECTS) if n.box is not None]
    bottoms = np.array([n.box.min[2] for n in boxed], dtype=float)
    if mesh is not None and len(mesh.faces):
        floor, floor_source = floor_height(mesh.vertices, bottoms)
        kept = relevant_faces(mesh.vertices, mesh.faces, height, floor=floor)
        obstacles = simplify_outward(fill_narrow_holes(obstacle_polygons(
            project_triangles(mesh.vertices, mesh.faces[kept]), thickness=_WALL_STRIP), radius),
            tolerance=_SIMPLIFY)
        return obstacles, "mesh", len(mesh.faces), len(kept), "", floor, floor_source
    floor, floor_source = floor_height(None, bottoms)
    low = np.array([n.box.min for n in boxed], dtype=float).reshape(-1, 3)
    high = np.array([n.box.max for n in boxed], dtype=float).reshape(-1, 3)
    return (obstacles_from_boxes(low, high, height, floor=floor), "bounding boxes", 0, 0,
            f"the scene graph has no mesh: obstacles are the bounding boxes of its {len(boxed)} "
            f"objects, so walls are missing", floor, floor_source)


PLACE_GRAPH_CLEARANCE = 0.25
"""How far (m) the centre of a vehicle may stray from the places graph of a scene graph whose
places carry no distance to the nearest obstacle (Hydra's 2D places): its edges join places
the mapper found a free way between, and nothing else in such a file says what is free."""


def _shown_free(scene: SceneGraph, radius: float) -> tuple[Polygon | MultiPolygon | None, str]:
    """Where the places of a scene graph without a mesh show a vehicle of ``radius`` free, and a
    sentence saying how; (None, "") for a scene with a mesh or without places.

    A place with a distance (Hydra's 3D places) shows free the disc of that radius around it,
    projected onto the floor: the vehicle's centre may be wherever its own disc lies inside the
    union of those discs (the union shrunk by its radius). When no place has a distance, the
    centre stays within PLACE_GRAPH_CLEARANCE of the places and of the edges between them.
    """
    if scene.mesh is not None and len(scene.mesh.faces):
        return None, ""
    places = [n for n in scene.layer(Layer.PLACES) if np.isfinite(n.position[:2]).all()]
    if not places:
        return None, ""
    xy = np.array([n.position[:2] for n in places], dtype=float)
    distance = np.array([n.distance if n.distance is not None else np.nan for n in places])
    measured = np.isfinite(distance)
    if measured.any():
        discs = shapely.union_all(shapely.buffer(shapely.points(xy[measured]), distance[measured],
                                                 quad_segs=_QUAD_SEGMENTS))
        shown = discs.buffer(-radius, quad_segs=_QUAD_SEGMENTS)
        return shown, (f"the free space is what its {int(measured.sum())} places show free: "
                       f"the discs of their distance to the nearest obstacle")
    index = {n.id: k for k, n in enumerate(places)}
    pairs = np.array([(index[a], index[b]) for a, b in scene.adjacency.edges
                      if a in index and b in index], dtype=int).reshape(-1, 2)
    graph = shapely.union_all(np.concatenate([
        shapely.points(xy), shapely.linestrings(np.stack([xy[pairs[:, 0]], xy[pairs[:, 1]]],
                                                         axis=1))]))
    shown = graph.buffer(PLACE_GRAPH_CLEARANCE, quad_segs=_QUAD_SEGMENTS)
    return shown, (f"its places carry no distance to the nearest obstacle: the free space is "
                   f"taken as the places graph ({len(places)} places, {len(pairs)} edges) "
                   f"widened by {PLACE_GRAPH_CLEARANCE:g} m")


class VehicleFitsNowhereError(GroundplanError, ValueError):
    """A vehicle too wide for every free spot of the building: it has no configuration space.

    ``widest`` is the largest radius (m) that still fits somewhere, 0 when none does.
    """

    def __init__(self, vehicle: Vehicle, widest: float) -> None:
        self.vehicle, self.widest = vehicle, widest
        super().__init__(
            f"vehicle {vehicle.name} (radius {vehicle.radius:g} m) fits nowhere in the building: "
            f"no point is {vehicle.radius:g} m from every obstacle and wall"
            + (f"; the widest spot takes a radius of at most {widest:.2f} m: give the vehicle "
               f"a smaller radius in the vehicles file" if widest > 0 else ""))


def _widest_radius(space: ConfigurationSpace, scene: SceneGraph) -> float:
    """The largest radius, to a centimetre below, whose free space (built as ``_space`` builds
    it) is not empty; found by bisection, 0 when even a point has nowhere to be."""
    undilated = shapely.union_all(np.array(space.obstacles, dtype=object)) if space.obstacles \
        else Polygon()

    def fits(radius: float) -> bool:
        grown = undilated.buffer(radius, quad_segs=_QUAD_SEGMENTS) if radius > 0 else undilated
        free = space.footprint.difference(grown)
        shown, _ = _shown_free(scene, radius)
        return (free if shown is None else free.intersection(shown)).area > 0

    low, high = 0.0, space.vehicle.radius
    if not fits(low):
        return 0.0
    while high - low > 0.005:
        middle = (low + high) / 2
        low, high = (middle, high) if fits(middle) else (low, middle)
    return float(np.floor(low * 100) / 100)


def configuration_space(scene: SceneGraph, vehicle: Vehicle) -> ConfigurationSpace:
    """The configuration space of ``vehicle`` in ``scene`` (kept: every mission needs it).

    Raises VehicleFitsNowhereError when the vehicle's centre has nowhere to be.
    """
    space = _space(scene, vehicle.radius, vehicle.height, _VehicleKey(vehicle))
    if space.free.is_empty or space.free.area <= 0:
        raise VehicleFitsNowhereError(vehicle, _widest_radius(space, scene))
    return space


@dataclass(frozen=True)
class _VehicleKey:
    """A vehicle as a cache key: its arrays compared by value."""

    vehicle: Vehicle = field(compare=False)

    def __hash__(self) -> int:
        return hash(self.vehicle.name)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _VehicleKey) and vehicles_to_data(
            (self.vehicle,)) == vehicles_to_data((other.vehicle,))


@functools.lru_cache(maxsize=8)
def _space(scene: SceneGraph, radius: float, height: float, key: _VehicleKey
           ) -> ConfigurationSpace:
    vehicle = key.vehicle
    entry = _cache_file(scene, radius, height)
    note = ""
    if entry is not None:
        path, digest = entry
        try:
            arrays = read_arrays(path, digest)
            if arrays is not None:
                return _space_from_arrays(vehicle, arrays)
        except DamagedEntry as damage:
            note = rebuilt_note(damage)
        except (KeyError, ValueError, TypeError, IndexError, shapely.errors.GEOSException):
            note = rebuilt_note(DamagedEntry(path, "its arrays are not a configuration space"))
    obstacles, source, faces, kept, obstacle_note, floor, floor_source = _obstacles(
        scene, height, radius)
    footprint = _footprint(scene, obstacles)
    array = np.array(obstacles, dtype=object)
    if len(array):
        dilated = shapely.union_all(shapely.buffer(array, radius, quad_segs=_QUAD_SEGMENTS))
        relaxed = shapely.union_all(shapely.buffer(array, radius, quad_segs=1))
    else:
        dilated = relaxed = Polygon()
    free, relaxed_free = footprint.difference(dilated), footprint.difference(relaxed)
    shown, shown_note = _shown_free(scene, radius)
    if shown is not None:
        # Without a mesh the boxes miss the walls: only what the places show free is free.
        free, relaxed_free = free.intersection(shown), relaxed_free.intersection(shown)
        obstacle_note = f"{obstacle_note}; {shown_note}"
    space = ConfigurationSpace(vehicle, obstacles, dilated, free, polygons(free), footprint,
                               floor, floor_source, relaxed_free, source, faces, kept,
                               obstacle_note)
    if entry is not None:
        path, digest = entry
        try:
            write_arrays(path, digest, _space_arrays(space))
            _prune(path.parent)
        except OSError as error:
            note = unwritable_note(path, error) or note
    if note:
        # Set in place: a replaced copy would lose the visibility graph the write computed.
        object.__setattr__(space, "cache_note", note)
    return space


def _space_arrays(space: ConfigurationSpace) -> dict[str, np.ndarray]:
    """A configuration space as plain arrays: geometries as WKB bytes end to end, with offsets."""
    geometries = (*space.obstacles, space.dilated, space.free, *space.components, space.footprint,
                  space.relaxed_free)
    wkb = [shapely.to_wkb(g, hex=False) for g in geometries]
    graph = space._graph
    return {"wkb": np.frombuffer(b"".join(wkb), dtype=np.uint8),
            "wkb_ends": np.cumsum([len(w) for w in wkb], dtype=np.int64),
            "counts": np.array([len(space.obstacles), len(space.components)], dtype=np.int64),
            "floor": np.array(space.floor, dtype=float),
            "faces": np.array([space.mesh_faces, space.kept_faces], dtype=np.int64),
            "texts": np.array([space.floor_source, space.obstacle_source, space.note], dtype=str),
            "corners": graph.corners, "before": graph.before, "after": graph.after,
            "edges": graph.edges, "links": graph.links, "lengths": graph.lengths}


def _space_from_arrays(vehicle: Vehicle, arrays: dict[str, np.ndarray]) -> ConfigurationSpace:
    data, ends = arrays["wkb"].tobytes(), arrays["wkb_ends"]
    starts = np.concatenate([[0], ends[:-1]])
    geometries = [shapely.from_wkb(data[int(a):int(b)]) for a, b in zip(starts, ends)]
    obstacles, components = (int(n) for n in arrays["counts"])
    if len(geometries) != obstacles + components + 4:
        raise ValueError("the geometries do not add up")
    floor_source, obstacle_source, note = (str(t) for t in arrays["texts"])
    mesh_faces, kept_faces = (int(n) for n in arrays["faces"])
    space = ConfigurationSpace(
        vehicle, tuple(geometries[:obstacles]), geometries[obstacles],
        geometries[obstacles + 1], tuple(geometries[obstacles + 2:obstacles + 2 + components]),
        geometries[-2], float(arrays["floor"]), floor_source, geometries[-1], obstacle_source,
        mesh_faces, kept_faces, note)
    space.__dict__["_graph"] = VisibilityGraph(*(arrays[name] for name in (
        "corners", "before", "after", "edges", "links", "lengths")))
    return space


# How many configuration spaces the disk cache keeps (the most recently written).
_KEPT_SPACES = 16


def _prune(folder: Path) -> None:
    entries = sorted(folder.glob("*.npz"), key=lambda p: p.stat().st_mtime, reverse=True)
    for stale in entries[_KEPT_SPACES:]:
        stale.unlink(missing_ok=True)


# The code a cached configuration space depends on: a change to it makes the entry stale.
_CODE = (Path(__file__), Path(__file__).parents[1] / "motion" / "geometry.py")


def _cache_file(scene: SceneGraph, radius: float, height: float) -> tuple[Path, str] | None:
    """Where the configuration space of a scene read from a file is kept between processes, and
    the entry's key.

    Keyed by the file (path, size, time), a fingerprint of the scene as it is in memory (so an
    edited copy of a loaded scene is not mistaken for it), the vehicle's size, this code and the
    versions of shapely (with GEOS) and numpy that computed it.
    """
    if scene.source is None or not Path(scene.source).is_file():
        return None
    from engine.scene import worlds

    stat = Path(scene.source).stat()
    digest = hashlib.sha256(f"{Path(scene.source).resolve()}|{stat.st_size}|{stat.st_mtime_ns}|"
                            f"{radius!r}|{height!r}|{len(scene.nodes)}".encode())
    digest.update(scene.mesh_fingerprint())
    digest.update(repr(sorted((n.id, n.box) for n in scene.layer(Layer.OBJECTS))).encode())
    digest.update(repr(sorted((n.id, n.position, n.distance)
                              for n in scene.layer(Layer.PLACES))).encode())
    digest.update(repr(sorted(tuple(sorted(e)) for e in scene.adjacency.edges)).encode())
    digest.update(library_versions("numpy", "shapely").encode())
    for path in _CODE:
        digest.update(path.read_bytes())
    key = digest.hexdigest()
    return worlds.cache_dir() / "spaces" / f"{key[:20]}.npz", key


@dataclass(frozen=True)
class InterestRegion:
    """Where the agent may stand to act on one target.

    ``box`` is the target's bounding box grown by delta, in 2D; ``polygon`` the part of it the
    vehicle's centre may occupy and reach from the start facing the target (empty when there is
    none); ``standing_area`` its area in square metres.
    """

    name: str
    object_id: int
    polygon: Polygon | MultiPolygon
    standing_area: float
    box: Polygon



def target_box(scene: SceneGraph, node_id: int) -> tuple[np.ndarray, np.ndarray, bool]:
    """A target's box corners, and whether it had a box (else its position stands for both)."""
    node = scene.nodes[node_id]
    if node.box is not None:
        return np.array(node.box.min, dtype=float), np.array(node.box.max, dtype=float), True
    position = np.array(node.position, dtype=float)
    return position, position, False


def region_of(space: ConfigurationSpace, scene: SceneGraph, name: str, node_id: int,
              delta: float, start_component: int | None) -> InterestRegion:
    """A target's interest region for the vehicle of ``space``, reachable from the start."""
    low, high, _ = target_box(scene, node_id)
    region_box = interest_region(low, high, delta)
    footprint = shapely.box(low[0], low[1], high[0], high[1])
    if footprint.area == 0:
        footprint = Point(float(low[0]), float(low[1])).buffer(1e-3)
    standing = space.standing_area(region_box, footprint)
    if start_component is not None and not standing.is_empty:
        standing = standing.intersection(space.components[start_component])
        standing = shapely.union_all(np.array(polygons(standing), dtype=object)) \
            if polygons(standing) else Polygon()
    return InterestRegion(name, node_id, standing, float(standing.area), region_box)



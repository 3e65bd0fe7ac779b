"""The world builder: a floor-plan description (YAML) -> a SceneGraph with a real triangle mesh.

Owns reading and checking floor plans, the mesh (trimesh), objects, the free-space grid of places,
rooms and the building. Deterministic: one plan gives one graph, ids included. No caching here.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from pathlib import Path

import networkx as nx
import numpy as np
import shapely
import trimesh
import yaml
from scipy import ndimage
from shapely.geometry import LineString, box as rectangle
from shapely.ops import linemerge, unary_union

from engine.scene.dsg import Box, Layer, Mesh, Node, SceneGraph, SceneGraphError
from engine.scene.ids import make_symbol, symbol

__all__ = ["WorldError", "RoomPlan", "DoorPlan", "ItemPlan", "FloorPlan", "read_floor_plan",
           "build", "wall_outline"]

OUTSIDE = "outside"
_COLORS = {"floor": (0.55, 0.55, 0.52), "ceiling": (0.9, 0.9, 0.9), "wall": (0.85, 0.83, 0.78),
           "frame": (0.45, 0.3, 0.2), "plant": (0.2, 0.55, 0.2)}
_DEFAULT_COLOR = (0.6, 0.45, 0.3)


class WorldError(SceneGraphError):
    """A floor plan that cannot be built, naming the file and the entry that is wrong."""


@dataclass(frozen=True, slots=True)
class RoomPlan:
    name: str
    type: str
    rect: tuple[float, float, float, float]


@dataclass(frozen=True, slots=True)
class DoorPlan:
    rooms: tuple[str, str]
    at: float
    width: float


@dataclass(frozen=True, slots=True)
class ItemPlan:
    """One piece of furniture: class, room, footprint centre (absolute), size, lift off floor."""

    cls: str
    room: str
    center: tuple[float, float]
    size: tuple[float, float, float]
    z: float


@dataclass(frozen=True, slots=True)
class FloorPlan:
    """A checked floor plan (see docs/formats.md, "World floor plans")."""

    name: str
    size: tuple[float, float]
    wall_height: float
    wall_thickness: float
    door_height: float
    frame: float
    floor_cell: float
    wall_cell: float
    place_spacing: float
    place_clearance: float
    place_height: float
    rooms: tuple[RoomPlan, ...]
    doors: tuple[DoorPlan, ...]
    items: tuple[ItemPlan, ...]

    def coarser(self, floor_cell: float, wall_cell: float) -> FloorPlan:
        """The same plan with a coarser mesh (for quick tests; the graph is otherwise the same)."""
        return dataclasses.replace(self, floor_cell=floor_cell, wall_cell=wall_cell)


def _numbers(value, count: int, where: str) -> tuple[float, ...]:
    if (not isinstance(value, (list, tuple)) or len(value) != count
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
        raise WorldError(f"{where}: expected a list of {count} numbers, not {value!r}")
    return tuple(float(v) for v in value)


def _get(mapping, key: str, where: str):
    if not isinstance(mapping, dict) or key not in mapping:
        raise WorldError(f"{where}: missing '{key}'")
    return mapping[key]


def _positive(mapping, key: str, where: str) -> float:
    value = _get(mapping, key, where)
    if not isinstance(value, (int, float)) or isinstance(value, bool) or value <= 0:
        raise WorldError(f"{where}: '{key}' must be a positive number, not {value!r}")
    return float(value)


def read_floor_plan(path: str | os.PathLike) -> FloorPlan:
    """Read and check a floor-plan YAML file.

    Raises
    ------
    WorldError
        For YAML that does not parse or an entry that is missing or wrong; the message names the
        file and the entry (``floorplan.yaml: rooms[3]: missing 'rect'``).
    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as error:
        raise WorldError(f"{path}: not valid YAML: {error}") from None
    where = str(path)
    building = _get(data, "building", where)
    walls = _get(data, "walls", where)
    mesh = _get(data, "mesh", where)
    places = _get(data, "places", where)
    size = _numbers(_get(building, "size", f"{where}: building"), 2, f"{where}: building.size")
    outline = rectangle(0, 0, *size)
    rooms: list[RoomPlan] = []
    for i, entry in enumerate(_get(data, "rooms", where) or []):
        at = f"{where}: rooms[{i}]"
        rect = _numbers(_get(entry, "rect", at), 4, f"{at}.rect")
        if rect[2] <= rect[0] or rect[3] <= rect[1]:
            raise WorldError(f"{at}: rect must be [x_min, y_min, x_max, y_max] with min < max")
        if not outline.buffer(1e-9).contains(rectangle(*rect)):
            raise WorldError(f"{at}: rect {list(rect)} is outside the building")
        rooms.append(RoomPlan(str(_get(entry, "name", at)), str(_get(entry, "type", at)), rect))
    names = {room.name: room for room in rooms}
    if len(names) != len(rooms):
        raise WorldError(f"{where}: two rooms have the same name")
    if not rooms:
        raise WorldError(f"{where}: a floor plan needs at least one room")
    sets = data.get("sets") or {}
    listed: list[tuple[str, str, dict]] = []
    for i, entry in enumerate(data.get("rooms") or []):
        if "furnish" in entry:
            if entry["furnish"] not in sets:
                raise WorldError(f"{where}: rooms[{i}]: no furniture set '{entry['furnish']}' "
                                 f"(known: {', '.join(sorted(sets))})")
            listed += [(rooms[i].name, f"sets.{entry['furnish']}[{j}]", item)
                       for j, item in enumerate(sets[entry["furnish"]])]
    for room_name, items in (data.get("furniture") or {}).items():
        if room_name not in names:
            raise WorldError(f"{where}: furniture: no room named '{room_name}'")
        listed += [(room_name, f"furniture.{room_name}[{j}]", item) for j, item in enumerate(items)]
    items = []
    for room_name, at, entry in listed:
        rect = names[room_name].rect
        rel = _numbers(_get(entry, "at", f"{where}: {at}"), 2, f"{where}: {at}.at")
        dims = _numbers(_get(entry, "size", f"{where}: {at}"), 3, f"{where}: {at}.size")
        center = (rect[0] + rel[0], rect[1] + rel[1])
        footprint = rectangle(center[0] - dims[0] / 2, center[1] - dims[1] / 2,
                              center[0] + dims[0] / 2, center[1] + dims[1] / 2)
        if not rectangle(*rect).buffer(1e-9).contains(footprint):
            raise WorldError(f"{where}: {at}: the {entry.get('class')} does not fit in {room_name}")
        items.append(ItemPlan(str(_get(entry, "class", f"{where}: {at}")), room_name, center, dims,
                              float(entry.get("z", 0.0))))
    doors = []
    for i, entry in enumerate(data.get("doors") or []):
        at = f"{where}: doors[{i}]"
        pair = _get(entry, "rooms", at)
        if not isinstance(pair, list) or len(pair) != 2:
            raise WorldError(f"{at}: rooms must name two rooms (or a room and '{OUTSIDE}')")
        for name in pair:
            if name not in names and name != OUTSIDE:
                raise WorldError(f"{at}: no room named '{name}'")
        door = DoorPlan((str(pair[0]), str(pair[1])), float(_get(entry, "at", at)),
                        _positive(entry, "width", at))
        doors.append(door)
    plan = FloorPlan(
        name=str(_get(data, "name", where)), size=size,
        wall_height=_positive(walls, "height", f"{where}: walls"),
        wall_thickness=_positive(walls, "thickness", f"{where}: walls"),
        door_height=_positive(walls, "door_height", f"{where}: walls"),
        frame=_positive(walls, "frame", f"{where}: walls"),
        floor_cell=_positive(mesh, "floor_cell", f"{where}: mesh"),
        wall_cell=_positive(mesh, "wall_cell", f"{where}: mesh"),
        place_spacing=_positive(places, "spacing", f"{where}: places"),
        place_clearance=_positive(places, "clearance", f"{where}: places"),
        place_height=_positive(places, "height", f"{where}: places"),
        rooms=tuple(rooms), doors=tuple(doors), items=tuple(items))
    for i, door in enumerate(plan.doors):
        _door_segment(plan, door, f"{where}: doors[{i}]")
    return plan


def _room_outline(plan: FloorPlan, name: str):
    if name == OUTSIDE:
        return rectangle(0, 0, *plan.size).exterior
    rect = next(r.rect for r in plan.rooms if r.name == name)
    return rectangle(*rect).exterior


def _door_segment(plan: FloorPlan, door: DoorPlan, where: str = "door") -> LineString:
    """The hole a door cuts in the wall the two rooms share, centred at ``at``.

    ``width`` is the door's clear opening: the hole is wider by a frame on each side.
    """
    shared = _room_outline(plan, door.rooms[0]).intersection(_room_outline(plan, door.rooms[1]))
    lines = [g for g in getattr(shared, "geoms", [shared]) if isinstance(g, LineString)
             and g.length > 0]
    merged = linemerge(lines) if len(lines) > 1 else (lines[0] if lines else LineString())
    pieces = [g for g in getattr(merged, "geoms", [merged]) if g.length > 0]
    for piece in pieces:
        (x0, y0), (x1, y1) = piece.coords[0], piece.coords[-1]
        horizontal = abs(y1 - y0) < 1e-9
        lo, hi = sorted((x0, x1) if horizontal else (y0, y1))
        half = door.width / 2 + plan.frame
        if lo <= door.at - half + 1e-9 and door.at + half <= hi + 1e-9:
            a, b = door.at - half, door.at + half
            return LineString([(a, y0), (b, y0)] if horizontal else [(x0, a), (x0, b)])
    raise WorldError(f"{where}: {door.rooms[0]} and {door.rooms[1]} share no wall where a door "
                     f"{door.width} m wide (and its frames) fits at {door.at}")


def _grid(origin, u, v, nu: int, nv: int) -> tuple[np.ndarray, np.ndarray]:
    """A planar grid of nu x nv squares, two triangles each, normals along u x v."""
    i, j = np.meshgrid(np.arange(nu + 1) / nu, np.arange(nv + 1) / nv, indexing="ij")
    vertices = (np.asarray(origin, float) + i.reshape(-1, 1) * np.asarray(u, float)
                + j.reshape(-1, 1) * np.asarray(v, float))
    a = (np.arange(nu)[:, None] * (nv + 1) + np.arange(nv)[None, :]).reshape(-1)
    b, c, d = a + nv + 1, a + nv + 2, a + 1
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return vertices, faces


def _cells(length: float, cell: float) -> int:
    return max(1, math.ceil(length / cell - 1e-9))


def _box_mesh(lo, hi, cell: float) -> trimesh.Trimesh:
    """A box with every side tessellated into squares of about ``cell`` metres."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    dx, dy, dz = x1 - x0, y1 - y0, z1 - z0
    nx_, ny_, nz_ = _cells(dx, cell), _cells(dy, cell), _cells(dz, cell)
    sides = [((x0, y0, z0), (0, dy, 0), (dx, 0, 0), ny_, nx_),
             ((x0, y0, z1), (dx, 0, 0), (0, dy, 0), nx_, ny_),
             ((x0, y0, z0), (dx, 0, 0), (0, 0, dz), nx_, nz_),
             ((x0, y1, z0), (0, 0, dz), (dx, 0, 0), nz_, nx_),
             ((x0, y0, z0), (0, 0, dz), (0, dy, 0), nz_, ny_),
             ((x1, y0, z0), (0, dy, 0), (0, 0, dz), ny_, nz_)]
    vertices, faces, offset = [], [], 0
    for side in sides:
        v, f = _grid(*side)
        vertices.append(v)
        faces.append(f + offset)
        offset += len(v)
    return trimesh.Trimesh(np.concatenate(vertices), np.concatenate(faces), process=False)


def _item_mesh(item: ItemPlan, cell: float) -> trimesh.Trimesh:
    (cx, cy), (w, d, h), z = item.center, item.size, item.z
    if item.cls == "plant":
        pot_h, crown = 0.35 * h, 0.65 * h
        pot = trimesh.creation.cylinder(radius=0.3 * min(w, d), height=pot_h, sections=24)
        pot.apply_translation((cx, cy, z + pot_h / 2))
        leaves = trimesh.creation.icosphere(subdivisions=2)
        leaves.apply_scale((w / 2, d / 2, crown / 2))
        leaves.apply_translation((cx, cy, z + h - crown / 2))
        return trimesh.util.concatenate([pot, leaves])
    if item.cls == "trashcan":
        can = trimesh.creation.cylinder(radius=min(w, d) / 2, height=h, sections=24)
        can.apply_translation((cx, cy, z + h / 2))
        return can
    return _box_mesh((cx - w / 2, cy - d / 2, z), (cx + w / 2, cy + d / 2, z + h), cell)


def _wall_segments(plan: FloorPlan) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    outlines = [rectangle(*r.rect).exterior for r in plan.rooms]
    outlines.append(rectangle(0, 0, *plan.size).exterior)
    walls = unary_union(outlines)
    openings = unary_union([_door_segment(plan, door) for door in plan.doors])
    walls = walls.difference(openings)
    segments = []
    for line in getattr(walls, "geoms", [walls]):
        coords = list(line.coords)
        segments += [(coords[k], coords[k + 1]) for k in range(len(coords) - 1)]
    return sorted(segments)


def _slab(p, q, half: float, z0: float, z1: float, extend: float) -> tuple:
    (x0, y0), (x1, y1) = p, q
    if abs(y1 - y0) < 1e-9:
        lo, hi = sorted((x0, x1))
        return (lo - extend, y0 - half, z0), (hi + extend, y0 + half, z1)
    lo, hi = sorted((y0, y1))
    return (x0 - half, lo - extend, z0), (x0 + half, hi + extend, z1)


def _colored(mesh: trimesh.Trimesh, color) -> tuple[trimesh.Trimesh, np.ndarray]:
    return mesh, np.tile(np.asarray(color, float), (len(mesh.vertices), 1))


def _building_mesh(plan: FloorPlan) -> Mesh:
    width, depth = plan.size
    height, half = plan.wall_height, plan.wall_thickness / 2
    parts = []
    floor_v, floor_f = _grid((0, 0, 0), (width, 0, 0), (0, depth, 0),
                             _cells(width, plan.floor_cell), _cells(depth, plan.floor_cell))
    parts.append(_colored(trimesh.Trimesh(floor_v, floor_f, process=False), _COLORS["floor"]))
    ceil_v, ceil_f = _grid((0, 0, height), (0, depth, 0), (width, 0, 0),
                           _cells(depth, plan.floor_cell), _cells(width, plan.floor_cell))
    parts.append(_colored(trimesh.Trimesh(ceil_v, ceil_f, process=False), _COLORS["ceiling"]))
    for p, q in _wall_segments(plan):
        parts.append(_colored(_box_mesh(*_slab(p, q, half, 0.0, height, half), plan.wall_cell),
                              _COLORS["wall"]))
    for door in plan.doors:
        opening = _door_segment(plan, door)
        p, q = opening.coords[0], opening.coords[-1]
        parts.append(_colored(_box_mesh(*_slab(p, q, half, plan.door_height, height, 0.0),
                                        plan.wall_cell), _COLORS["wall"]))
        for end in (p, q):
            direction = np.subtract(q, p) / opening.length
            inner = tuple(np.add(end, direction * plan.frame * (1 if end == p else -1)))
            parts.append(_colored(_box_mesh(*_slab(end, inner, half + 0.02, 0.0, plan.door_height,
                                                   0.0), plan.wall_cell), _COLORS["frame"]))
    for item in plan.items:
        parts.append(_colored(_item_mesh(item, plan.wall_cell),
                              _COLORS.get(item.cls, _DEFAULT_COLOR)))
    mesh = trimesh.util.concatenate([m for m, _ in parts])
    colors = np.concatenate([c for _, c in parts])
    return Mesh(np.ascontiguousarray(mesh.vertices, dtype=np.float64),
                np.ascontiguousarray(mesh.faces, dtype=np.int64), colors)


def _places(plan: FloorPlan, items_by_room: dict[str, list[ItemPlan]]):
    """Free-space grid points per room: (room name, x, y) rows, and their grid neighbours."""
    points: list[tuple[str, float, float]] = []
    edges: list[tuple[int, int]] = []
    for room in plan.rooms:
        x0, y0, x1, y1 = room.rect
        nx_, ny_ = _cells(x1 - x0, plan.place_spacing), _cells(y1 - y0, plan.place_spacing)
        xs = x0 + (np.arange(nx_) + 0.5) * (x1 - x0) / nx_
        ys = y0 + (np.arange(ny_) + 0.5) * (y1 - y0) / ny_
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        free = np.ones(gx.shape, dtype=bool)
        for item in items_by_room.get(room.name, []):
            (cx, cy), (w, d, _) = item.center, item.size
            reach = plan.place_clearance
            free &= ~((np.abs(gx - cx) <= w / 2 + reach) & (np.abs(gy - cy) <= d / 2 + reach))
        islands, count = ndimage.label(free)   # 4-connected pieces of free space
        if count > 1:   # keep the largest piece: a place the robot cannot reach is no place
            sizes = ndimage.sum(free, islands, index=np.arange(1, count + 1))
            free = islands == 1 + int(np.argmax(sizes))
        index = -np.ones(gx.shape, dtype=int)
        for i, j in zip(*np.nonzero(free)):
            index[i, j] = len(points)
            points.append((room.name, float(round(gx[i, j], 6)), float(round(gy[i, j], 6))))
        for di, dj in ((1, 0), (0, 1)):
            a, b = index[: nx_ - di, : ny_ - dj], index[di:, dj:]
            both = (a >= 0) & (b >= 0)
            edges += list(zip(a[both].tolist(), b[both].tolist()))
    return points, edges


def _standing_spot(plan: FloorPlan, item: ItemPlan, neighbours: list[ItemPlan]
                   ) -> np.ndarray | None:
    """Where a robot stands to reach ``item``: beside the side of its footprint with the most
    room, ``place_clearance`` + 0.25 m out, keeping ``place_clearance`` from the walls and
    the other furniture; None when no side has that room."""
    (cx, cy), (w, d, _) = item.center, item.size
    out = plan.place_clearance + 0.25
    x0, y0, x1, y1 = next(r.rect for r in plan.rooms if r.name == item.room)
    keep = plan.place_clearance + plan.wall_thickness / 2
    best, room = None, -1.0
    # A side's spot slides along it, within the footprint's extent, to keep off a near wall.
    along_x = float(np.clip(cx, max(x0 + keep, cx - w / 2), min(x1 - keep, cx + w / 2)))
    along_y = float(np.clip(cy, max(y0 + keep, cy - d / 2), min(y1 - keep, cy + d / 2)))
    for spot in ((along_x, cy - d / 2 - out), (along_x, cy + d / 2 + out),
                 (cx - w / 2 - out, along_y), (cx + w / 2 + out, along_y)):
        walls = min(spot[0] - x0, x1 - spot[0], spot[1] - y0, y1 - spot[1]) - keep
        others = min((rectangle(o.center[0] - o.size[0] / 2, o.center[1] - o.size[1] / 2,
                                o.center[0] + o.size[0] / 2, o.center[1] + o.size[1] / 2)
                      .distance(shapely.Point(spot)) - plan.place_clearance
                      for o in neighbours if o is not item and o.z < plan.wall_height),
                     default=math.inf)
        margin = min(walls, others)
        if margin >= 0 and margin > room:
            best, room = np.array(spot, dtype=float), margin
    return best


def build(plan: FloorPlan) -> SceneGraph:
    """Turn a floor plan into a SceneGraph, as a mapper would have produced it.

    Ids: objects ``O(0)...`` in plan order, places ``p(0)...`` room by room on a grid, then one
    in each doorway (it belongs to the door's first room), then one beside each piece of
    furniture that has room for a robot (the place the object hangs from), rooms
    ``R(0)...`` in plan order, the building ``B(0)``. Labelspaces name the object classes and the
    room types, numbered in alphabetical order.
    """
    classes = {c: i for i, c in enumerate(sorted({item.cls for item in plan.items}))}
    types = {t: i for i, t in enumerate(sorted({room.type for room in plan.rooms}))}
    nodes: dict[int, Node] = {}
    containment, adjacency = nx.DiGraph(), nx.Graph()
    building = make_symbol("B", 0)
    width, depth = plan.size
    nodes[building] = Node(building, Layer.BUILDINGS, 0, plan.name, None, None,
                           (width / 2, depth / 2, plan.wall_height / 2),
                           Box((0.0, 0.0, 0.0), (width, depth, plan.wall_height)))
    room_ids = {}
    for k, room in enumerate(plan.rooms):
        rid = room_ids[room.name] = make_symbol("R", k)
        x0, y0, x1, y1 = room.rect
        nodes[rid] = Node(rid, Layer.ROOMS, 0, room.name, types[room.type], room.type,
                          ((x0 + x1) / 2, (y0 + y1) / 2, plan.place_height),
                          Box((x0, y0, 0.0), (x1, y1, plan.wall_height)))
        containment.add_edge(building, rid)
    items_by_room: dict[str, list[ItemPlan]] = {}
    for item in plan.items:
        items_by_room.setdefault(item.room, []).append(item)
    points, grid_edges = _places(plan, items_by_room)
    grid_xy = np.array([(x, y) for _, x, y in points])
    grid_rooms = np.array([name for name, _, _ in points])
    for door in plan.doors:   # a place in each doorway, linked to the nearest place either side
        if OUTSIDE in door.rooms:
            continue
        middle = _door_segment(plan, door).interpolate(0.5, normalized=True).coords[0]
        for name in door.rooms:
            mine = np.nonzero(grid_rooms == name)[0]
            nearest = mine[np.argmin(np.linalg.norm(grid_xy[mine] - middle, axis=1))]
            grid_edges.append((int(nearest), len(points)))
        points.append((door.rooms[0], float(middle[0]), float(middle[1])))
        adjacency.add_edge(room_ids[door.rooms[0]], room_ids[door.rooms[1]], weight=1.0)
    item_places: dict[int, int] = {}
    for k, item in enumerate(plan.items):   # a place to stand at beside each piece of furniture
        spot = _standing_spot(plan, item, items_by_room[item.room])
        if spot is None:
            continue
        mine = np.nonzero(grid_rooms == item.room)[0]
        if len(mine):
            nearest = mine[np.argmin(np.linalg.norm(grid_xy[mine] - spot, axis=1))]
            grid_edges.append((int(nearest), len(points)))
        item_places[k] = len(points)
        points.append((item.room, float(round(spot[0], 6)), float(round(spot[1], 6))))
    place_ids = [make_symbol("p", k) for k in range(len(points))]
    xy = np.array([(x, y) for _, x, y in points])
    for pid, (room_name, x, y) in zip(place_ids, points):
        nodes[pid] = Node(pid, Layer.PLACES, 0, symbol(pid), None, None,
                          (x, y, plan.place_height), None)
        containment.add_edge(room_ids[room_name], pid)
    for a, b in grid_edges:
        adjacency.add_edge(place_ids[a], place_ids[b], weight=float(np.linalg.norm(xy[a] - xy[b])))
    counters: dict[str, int] = {}
    for k, item in enumerate(plan.items):
        oid = make_symbol("O", k)
        counters[item.cls] = counters.get(item.cls, 0) + 1
        (cx, cy), (w, d, h) = item.center, item.size
        box = Box((cx - w / 2, cy - d / 2, item.z), (cx + w / 2, cy + d / 2, item.z + h))
        nodes[oid] = Node(oid, Layer.OBJECTS, 0, f"{item.cls}-{counters[item.cls]}",
                          classes[item.cls], item.cls, box.center, box)
        if k in item_places:
            containment.add_edge(place_ids[item_places[k]], oid)
            continue
        mine = np.nonzero(grid_rooms == item.room)[0]
        if len(mine) == 0:
            raise WorldError(f"{plan.name}: {item.room} has no free space left for a place")
        nearest = mine[np.argmin(np.linalg.norm(xy[mine] - np.array(item.center), axis=1))]
        containment.add_edge(place_ids[nearest], oid)
    labelspaces = {(int(Layer.OBJECTS), 0): {i: c for c, i in classes.items()},
                   (int(Layer.ROOMS), 0): {i: t for t, i in types.items()}}
    containment.add_nodes_from(nodes)
    adjacency.add_nodes_from(nodes)
    return SceneGraph(nodes, containment, adjacency, _building_mesh(plan), labelspaces)


def wall_outline(plan: FloorPlan) -> shapely.Geometry:
    """The walls' footprint (door openings cut out) as one shapely geometry, for checks."""
    return unary_union([shapely.box(*_slab(p, q, plan.wall_thickness / 2, 0, 0, 0)[0][:2],
                                    *_slab(p, q, plan.wall_thickness / 2, 0, 0, 0)[1][:2])
                        for p, q in _wall_segments(plan)])

"""The SceneGraph: a Hydra 3D scene graph in memory, read from and written to spark-dsg files.

Owns node ids (NodeSymbols), the layers, containment and adjacency (networkx), the mesh (numpy) and
what a file lacks. spark-dsg is touched only here, once per load or save; nothing re-reads a file.
About 650 lines: the graph, its ids, and the one conversion each way with the explanations of a
file spark-dsg cannot read belong together (engine.scene.native_output captures what spark-dsg prints).
"""

from __future__ import annotations

import dataclasses
import enum
import os
import re
import threading
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import networkx as nx
import numpy as np
import spark_dsg

from grammar.errors import GroundplanError

from engine.cache import DamagedEntry, check_arrays, read_arrays, write_arrays
from engine.files import atomic_output
from engine.scene.native_output import native_output
from engine.scene.ids import make_symbol, symbol

__all__ = [
    "Layer", "Capability", "Limitation", "Box", "Node", "Mesh", "MeshFile", "SceneGraph",
    "SceneGraphError", "parse_symbol", "write_spark", "from_spark", "to_spark",
    "load_scene_graph", "save_scene_graph",
]

_SYMBOL = re.compile(r"([A-Za-z])\((\d+)\)")
_LAYERS_READ = {2: (0,), 3: None, 4: None, 5: None}   # layer -> partitions kept (None: all)


class SceneGraphError(GroundplanError, ValueError):
    """A scene-graph file that cannot be used, with what is wrong in it."""


class Layer(enum.IntEnum):
    """The Hydra layers a SceneGraph holds (the mesh is kept apart, as spark-dsg does)."""

    OBJECTS = 2
    PLACES = 3
    ROOMS = 4
    BUILDINGS = 5


class Capability(enum.Enum):
    """What the tool can do with a scene graph; a file that lacks something removes some."""

    OBSTACLES = "obstacles from the mesh"
    PLACE_LOCATIONS = "object locations as place ids"
    PATHS = "paths over the places graph"
    LABELLED_ROOM_TYPES = "room types from the file's labels (the classifier decides instead)"
    ROOM_QUERIES = "queries by room"
    CLASS_NAMES = "object classes by name (classes are label numbers)"
    BUILDINGS = "rooms grouped by building"


@dataclass(frozen=True, slots=True)
class Limitation:
    """Something a file lacks and the capabilities that removes."""

    missing: str
    removes: tuple[Capability, ...]

    def __str__(self) -> str:
        return f"no {self.missing}: no {'; no '.join(c.value for c in self.removes)}"


@dataclass(frozen=True, slots=True)
class Box:
    """An axis-aligned bounding box, corners in metres."""

    min: tuple[float, float, float]
    max: tuple[float, float, float]

    @property
    def center(self) -> tuple[float, float, float]:
        """The middle of the box."""
        return tuple((a + b) / 2 for a, b in zip(self.min, self.max))

    @property
    def dimensions(self) -> tuple[float, float, float]:
        """The extent along x, y and z."""
        return tuple(b - a for a, b in zip(self.min, self.max))


@dataclass(frozen=True, slots=True)
class Node:
    """One node of a layer.

    Parameters
    ----------
    id
        The spark-dsg NodeSymbol as an integer (the location id used in RMPL).
    layer, partition
        Where it lives (partition 1 of the places layer holds Hydra's 2D "mesh places").
    name
        Its display name: the file's, or for an unnamed object its class and a number (plant-3).
    label
        The semantic label number, or None when the file gives none.
    label_name
        The label's name from the file's labelspace (an object's class, a room's type), or None.
    position
        Metres, world frame.
    box
        The bounding box, or None when the file gives none.
    distance
        A place's distance (m) to the nearest obstacle, as Hydra's 3D places carry it (the ball
        of that radius around the place is free), or None when the file gives none (2D places,
        other layers, or a distance of 0: spark-dsg's default for "not measured").
    """

    id: int
    layer: Layer
    partition: int
    name: str
    label: int | None
    label_name: str | None
    position: tuple[float, float, float]
    box: Box | None = None
    distance: float | None = None

    @property
    def symbol(self) -> str:
        """The id as the console shows it (``O(12)``)."""
        return symbol(self.id)


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh: vertices N x 3 (metres), faces M x 3 (vertex indices), colours N x 3.

    Colours are in [0, 1]; they compare equal to within one 8-bit step.
    """

    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray

    def __post_init__(self) -> None:
        for name, array, dtype in (("vertices", self.vertices, np.floating),
                                   ("faces", self.faces, np.integer),
                                   ("colors", self.colors, np.floating)):
            if array.ndim != 2 or array.shape[1] != 3 or not np.issubdtype(array.dtype, dtype):
                raise SceneGraphError(f"mesh {name} must be an N x 3 {dtype.__name__} array, "
                                      f"not {array.dtype} {array.shape}")
        if len(self.colors) != len(self.vertices):
            raise SceneGraphError("mesh colors must have one row per vertex")
        if len(self.faces) and (self.faces.min() < 0 or self.faces.max() >= len(self.vertices)):
            raise SceneGraphError("mesh faces name vertices that do not exist")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Mesh):
            return NotImplemented
        return (np.array_equal(self.vertices, other.vertices)
                and np.array_equal(self.faces, other.faces)
                and np.allclose(self.colors, other.colors, atol=1 / 255))

    __hash__ = None


@dataclass(frozen=True)
class MeshFile:
    """A mesh kept in a checked cache entry (engine.cache, a numpy ``.npz``) beside a scene
    graph, read when first asked for.

    Questions about a building never need its mesh, and reading a large one is most of the time
    a load takes; the world cache keeps it apart for that reason (engine.scene.worlds). ``key``
    is the entry's: a mesh stored for another key is not this one.
    """

    path: Path
    key: str

    def check(self) -> bool:
        """Whether the entry is there and is this key's, without reading the mesh.

        Raises
        ------
        engine.cache.DamagedEntry
            When it is not an npz archive (truncated, random bytes, empty) or another key's.
        """
        return check_arrays(self.path, self.key)

    def read(self) -> Mesh:
        """The mesh in the file.

        Raises
        ------
        SceneGraphError
            When the file is missing, or damaged: then it is removed, so that the next load
            builds it again.
        """
        try:
            arrays = read_arrays(self.path, self.key)
        except DamagedEntry as damage:
            self.path.unlink(missing_ok=True)
            raise SceneGraphError(f"{self.path}: the mesh cannot be read ({damage.reason}); the "
                                  f"entry is removed and the next command builds it again"
                                  ) from None
        if arrays is None:
            raise SceneGraphError(f"{self.path}: the mesh cannot be read (no such file)")
        try:
            return Mesh(arrays["vertices"], arrays["faces"], arrays["colors"])
        except KeyError as error:
            raise SceneGraphError(f"{self.path}: the mesh cannot be read (no {error})") from None

    @staticmethod
    def write(mesh: Mesh, path: Path, key: str) -> MeshFile:
        """Store ``mesh`` in ``path`` as the entry for ``key``, atomically.

        Raises OSError when the folder cannot be written.
        """
        write_arrays(path, key, {"vertices": mesh.vertices, "faces": mesh.faces,
                                 "colors": mesh.colors})
        return MeshFile(path, key)


# Two workers asking for a stored mesh at once read it once.
_MESH_READ = threading.Lock()


@dataclass(frozen=True, eq=False)
class SceneGraph:
    """A scene graph: nodes by id, containment (parent -> child), adjacency within layers, a mesh.

    Build one with :func:`from_spark` or :func:`load_scene_graph`; it never changes afterwards
    (a mesh given as a :class:`MeshFile` is read on first use, which changes nothing one can see).
    ``agents`` maps the latest node of each agent trajectory (layer 2, a partition other than 0)
    to its position: where that robot is now. ``labelspaces`` maps (layer, partition) to
    {label: name}; ``notes`` are what spark-dsg said
    while reading (e.g. an outdated encoding); ``source`` is the file it came from, if any.
    """

    nodes: Mapping[int, Node]
    containment: nx.DiGraph
    adjacency: nx.Graph
    stored_mesh: Mesh | MeshFile | None
    labelspaces: Mapping[tuple[int, int], Mapping[int, str]]
    source: Path | None = None
    notes: tuple[str, ...] = ()
    agents: Mapping[int, tuple[float, float, float]] = field(default_factory=dict)
    _by_layer: dict[Layer, tuple[int, ...]] = field(init=False, repr=False)
    _room_of: dict[int, int] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        by_layer: dict[Layer, list[int]] = {layer: [] for layer in Layer}
        for node in self.nodes.values():
            by_layer[node.layer].append(node.id)
        object.__setattr__(self, "_by_layer", {k: tuple(sorted(v)) for k, v in by_layer.items()})
        room_of = {}
        for room in self._by_layer[Layer.ROOMS]:
            for below in nx.descendants(self.containment, room):
                room_of.setdefault(below, room)
        object.__setattr__(self, "_room_of", room_of)

    @property
    def mesh(self) -> Mesh | None:
        """The mesh (read from its file now if it was kept apart), or None."""
        if isinstance(self.stored_mesh, MeshFile):
            with _MESH_READ:
                if isinstance(self.stored_mesh, MeshFile):
                    object.__setattr__(self, "stored_mesh", self.stored_mesh.read())
        return self.stored_mesh

    @property
    def has_mesh(self) -> bool:
        """Whether the graph has a mesh with faces (without reading a mesh kept apart)."""
        if isinstance(self.stored_mesh, MeshFile):
            return True
        return self.stored_mesh is not None and len(self.stored_mesh.faces) > 0

    def mesh_fingerprint(self) -> bytes:
        """A short digest of the mesh for cache keys (a mesh kept apart: its file, unread)."""
        stored = self.stored_mesh
        if isinstance(stored, MeshFile):
            stat = stored.path.stat()
            return f"{stored.path.resolve()}|{stat.st_size}|{stat.st_mtime_ns}".encode()
        if stored is None:
            return b"no mesh"
        return (np.ascontiguousarray(stored.vertices.sum(axis=0)).tobytes()
                + str(stored.faces.shape).encode())

    def with_mesh(self, mesh: Mesh | None) -> SceneGraph:
        """The same graph with another mesh (or none)."""
        return dataclasses.replace(self, stored_mesh=mesh)

    def layer(self, layer: Layer) -> tuple[Node, ...]:
        """The nodes of a layer, in id order."""
        return tuple(self.nodes[i] for i in self._by_layer[layer])

    def count(self, layer: Layer) -> int:
        """How many nodes a layer has."""
        return len(self._by_layer[layer])

    def node(self, node_id: int) -> Node:
        """The node with this id.

        Raises
        ------
        SceneGraphError
            When the graph has no such node.
        """
        try:
            return self.nodes[node_id]
        except KeyError:
            raise SceneGraphError(f"no node {symbol(node_id)} in this scene graph") from None

    def parent(self, node_id: int) -> int | None:
        """The node that contains this one (an object's place, a place's room, ...), or None."""
        parents = list(self.containment.predecessors(node_id))
        return min(parents) if parents else None

    def children(self, node_id: int) -> tuple[int, ...]:
        """The nodes this one contains directly, in id order."""
        return tuple(sorted(self.containment.successors(node_id)))

    def room_of(self, node_id: int) -> int | None:
        """The room that contains a node, through any number of layers, or None.

        A node under several rooms (some Hydra objects hang from two places) is in the one
        with the lowest id.
        """
        return self._room_of.get(node_id)

    def place_of(self, node_id: int) -> int | None:
        """The place an object is attached to (its nearest place, for a mapper), or None."""
        parent = self.parent(node_id)
        if parent is not None and self.nodes[parent].layer is Layer.PLACES:
            return parent
        return None

    def contents(self, room_id: int) -> tuple[int, ...]:
        """The objects inside a room, in id order."""
        if room_id not in self.nodes:
            return ()
        return tuple(sorted(i for i in nx.descendants(self.containment, room_id)
                            if self.nodes[i].layer is Layer.OBJECTS))

    @property
    def has_room_labels(self) -> bool:
        """Whether every room has a type named by the file's room labelspace."""
        rooms = self.layer(Layer.ROOMS)
        return bool(rooms) and all(r.label_name is not None for r in rooms)

    @property
    def limitations(self) -> tuple[Limitation, ...]:
        """What this graph lacks, each with the capabilities it removes."""
        found = []
        if not self.has_mesh:
            found.append(Limitation("mesh", (Capability.OBSTACLES,)))
        if not self.count(Layer.PLACES):
            found.append(Limitation("places", (Capability.PLACE_LOCATIONS, Capability.PATHS)))
        elif not any(self.nodes[a].layer is Layer.PLACES for a, _ in self.adjacency.edges):
            found.append(Limitation("edges between places", (Capability.PATHS,)))
        if not self.count(Layer.ROOMS):
            found.append(Limitation("rooms", (Capability.ROOM_QUERIES,
                                              Capability.LABELLED_ROOM_TYPES)))
        elif not self.has_room_labels:
            found.append(Limitation("room labels", (Capability.LABELLED_ROOM_TYPES,)))
        objects = self.layer(Layer.OBJECTS)
        if any(o.label_name is None for o in objects):
            found.append(Limitation("object labelspace", (Capability.CLASS_NAMES,)))
        if not self.count(Layer.BUILDINGS):
            found.append(Limitation("buildings", (Capability.BUILDINGS,)))
        return tuple(found)

    @property
    def missing_capabilities(self) -> tuple[Capability, ...]:
        """Every capability some limitation removes, in the Capability order."""
        removed = {c for lim in self.limitations for c in lim.removes}
        return tuple(c for c in Capability if c in removed)

    def class_name(self, node_id: int) -> str:
        """An object's class: its labelspace name, or ``label-N`` when the file names none."""
        node = self.nodes[node_id]
        if node.label_name is not None:
            return node.label_name
        return f"label-{node.label}" if node.label is not None else "unknown"

    def same_as(self, other: SceneGraph) -> bool:
        """Whether two graphs hold the same nodes, edges, labelspaces and mesh."""
        return (dict(self.nodes) == dict(other.nodes)
                and set(self.containment.edges) == set(other.containment.edges)
                and {frozenset(e) for e in self.adjacency.edges}
                == {frozenset(e) for e in other.adjacency.edges}
                and {k: dict(v) for k, v in self.labelspaces.items()}
                == {k: dict(v) for k, v in other.labelspaces.items()}
                and self.mesh == other.mesh)


def parse_symbol(text: str) -> int:
    """The id of a NodeSymbol written as text, or of a plain integer.

    >>> parse_symbol("p(62856)")
    8070450532247991688
    >>> parse_symbol("8070450532247991688")
    8070450532247991688

    Raises
    ------
    SceneGraphError
        When the text is neither ``X(N)`` nor an integer.
    """
    match = _SYMBOL.fullmatch(text.strip())
    if match:
        return make_symbol(match.group(1), int(match.group(2)))
    if text.strip().isdigit():
        return int(text)
    raise SceneGraphError(f"{text!r} is not a node id (write it like O(12) or p(62856))")


def _clean_note(line: str) -> str:
    return re.sub(r"^\[SPARK-DSG\]\s*\[\w+\]\s*", "", line)


def _explain_load_failure(path: Path, message: str) -> str:
    key = re.search(r"key '([^']+)' not found", message)
    if key:
        return (f"{path}: not a usable spark-dsg file: it has no '{key.group(1)}' entry "
                f"(a scene graph file lists its layers, nodes and edges)")
    if "parse_error" in message:
        where = re.search(r"line (\d+), column (\d+)", message)
        at = f" at line {where.group(1)}, column {where.group(2)}" if where else ""
        ends = " (the file ends there: it looks truncated)" if "unexpected end" in message or (
            where and _at_end(path, int(where.group(1)), int(where.group(2)))) else ""
        return f"{path}: not valid JSON{at}{ends}"
    edge = re.search(r"failed to add (\S+)\s*\S+\s+(\S+)", message)
    if edge:
        ends = (edge.group(1), edge.group(2))
        missing = [name for name in ends if not _json_has_node(path, name)]
        if len(missing) == 1:
            present = next(name for name in ends if name not in missing)
            return (f"{path}: {present} is attached to {missing[0]}, but the file has no node "
                    f"{missing[0]} (an edge to a missing parent); spark-dsg cannot read it")
        return (f"{path}: spark-dsg cannot read this file: it failed to add the edge "
                f"{ends[0]} -> {ends[1]}, which its layers do not allow")
    return f"{path}: spark-dsg cannot read this file: {message}"


def _at_end(path: Path, line: int, column: int) -> bool:
    """Whether line:column is the end of a file; read only to explain a failed load."""
    try:
        lines = path.read_bytes().split(b"\n")
    except OSError:
        return False
    rest = b"\n".join(lines[line - 1:])[column:]
    return line >= len(lines) - 1 and not rest.strip()


def _json_has_node(path: Path, name: str) -> bool:
    """Whether a JSON scene graph lists a node; read only to explain a failed load."""
    import json

    try:
        node_id = parse_symbol(name)
        with open(path, encoding="utf-8") as handle:
            return any(int(n.get("id", -1)) == node_id for n in json.load(handle)["nodes"])
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return True


def _read_spark(path: Path) -> tuple[spark_dsg.DynamicSceneGraph, tuple[str, ...]]:
    if not path.is_file():
        raise FileNotFoundError(2, "no such scene graph file", str(path))
    with native_output() as lines:
        try:
            graph = spark_dsg.DynamicSceneGraph.load(str(path))
        except (RuntimeError, ValueError) as error:
            failure = str(error)
        else:
            failure = None
    if failure is not None:
        raise SceneGraphError(_explain_load_failure(path, failure))
    return graph, tuple(_clean_note(line) for line in lines)


def load_scene_graph(path: str | os.PathLike, *, mesh_file: MeshFile | None = None
                     ) -> SceneGraph:
    """Read a spark-dsg file (JSON or binary, any encoding spark-dsg reads) into a SceneGraph.

    ``mesh_file`` is the mesh of a file saved without one, read when first used.

    Raises
    ------
    SceneGraphError
        When the file is not a scene graph, is truncated, lacks required entries or the objects
        layer, or attaches a node to a parent it does not have.
    FileNotFoundError
        When there is no such file.
    """
    path = Path(path)
    graph, notes = _read_spark(path)
    return from_spark(graph, source=path, notes=notes, mesh_file=mesh_file)


def _position(attributes) -> tuple[float, float, float]:
    return tuple(float(v) for v in np.asarray(attributes.position, dtype=float).reshape(3))


def _box(attributes) -> Box | None:
    box = getattr(attributes, "bounding_box", None)
    if box is None or not box.is_valid():
        return None
    center = np.asarray(box.world_P_center, dtype=float).reshape(3)
    half = np.asarray(box.dimensions, dtype=float).reshape(3) / 2
    return Box(tuple(float(v) for v in center - half), tuple(float(v) for v in center + half))


def _distance(attributes) -> float | None:
    distance = getattr(attributes, "distance", None)
    if distance is None or not np.isfinite(distance) or distance <= 0:
        return None
    return float(distance)


def from_spark(graph: spark_dsg.DynamicSceneGraph, *, source: Path | None = None,
               notes: tuple[str, ...] = (), mesh_file: MeshFile | None = None) -> SceneGraph:
    """Convert a ``spark_dsg.DynamicSceneGraph`` into a SceneGraph (the only conversion).

    Objects are layer 2 partition 0 (agents are left out); places, rooms and buildings keep every
    partition. Object names the file leaves empty become the class and a number (``chair-2``).
    A graph without a mesh takes ``mesh_file``'s, when given.

    Raises
    ------
    SceneGraphError
        When the graph has no objects layer. Objects attached to nothing are kept (they are in no
        room) and listed in ``notes``.
    """
    labelspaces: dict[tuple[int, int], dict[int, str]] = {}
    nodes: dict[int, Node] = {}
    where = f"{source}: " if source else ""
    layers = [layer for layer in graph.layers] + [layer for layer in graph.layer_partitions]
    if not any(layer.id == Layer.OBJECTS and layer.partition == 0 and layer.num_nodes()
               for layer in graph.layers):
        raise SceneGraphError(f"{where}the objects layer (2) is missing or empty: "
                              f"a scene graph needs objects to answer anything")
    unnamed: dict[str, int] = {}
    agents: dict[int, tuple[float, float, float]] = {}
    for layer in layers:
        kept = _LAYERS_READ.get(layer.id, ())
        partition = int(layer.partition)
        # An agent's trajectory: its newest pose is where it is (other kinds of node in a
        # partition of the objects layer are no agent's).
        if layer.id == Layer.OBJECTS and partition != 0:
            poses = [n for n in layer.nodes
                     if isinstance(n.attributes, spark_dsg.AgentNodeAttributes)]
            if poses:
                latest = max(poses, key=lambda n: (n.attributes.timestamp, n.id.category_id))
                agents[int(latest.id.value)] = _position(latest.attributes)
        if kept is not None and partition not in kept:
            continue
        try:
            names = dict(graph.get_labelspace(layer.id, partition).labels_to_names)
        except (RuntimeError, TypeError, ValueError) as error:   # metadata is read only here
            raise SceneGraphError(f"{where}the labelspace of layer {int(layer.id)} partition "
                                  f"{partition} in its metadata cannot be read ({error})") from None
        if names:
            labelspaces[(int(layer.id), partition)] = names
        for spark_node in sorted(layer.nodes, key=lambda n: n.id.value):
            attributes = spark_node.attributes
            node_id = int(spark_node.id.value)
            label = getattr(attributes, "semantic_label", None)
            label = None if label is None or label == attributes.NO_SEMANTIC_LABEL else int(label)
            label_name = names.get(label) if label is not None else None
            name = attributes.name
            if not name or name == symbol(node_id):
                if layer.id == Layer.OBJECTS:
                    cls = label_name or (f"label-{label}" if label is not None else "object")
                    unnamed[cls] = unnamed.get(cls, 0) + 1
                    name = f"{cls}-{unnamed[cls]}"
                else:
                    name = symbol(node_id)
            nodes[node_id] = Node(node_id, Layer(layer.id), partition, name, label, label_name,
                                  _position(attributes), _box(attributes),
                                  _distance(attributes) if layer.id == Layer.PLACES else None)
    containment = nx.DiGraph()
    containment.add_nodes_from(nodes)
    for edge in graph.interlayer_edges:
        a, b = int(edge.source), int(edge.target)
        if a in nodes and b in nodes and nodes[a].layer != nodes[b].layer:
            parent, child = (a, b) if nodes[a].layer > nodes[b].layer else (b, a)
            containment.add_edge(parent, child)
    adjacency = nx.Graph()
    adjacency.add_nodes_from(nodes)
    for layer in layers:
        for edge in layer.edges:
            a, b = int(edge.source), int(edge.target)
            if a in nodes and b in nodes:
                adjacency.add_edge(a, b, weight=float(edge.info.weight))
    orphans = [n for n in sorted(nodes) if nodes[n].layer is Layer.OBJECTS
               and containment.in_degree(n) == 0]
    if orphans and any(node.layer > Layer.OBJECTS for node in nodes.values()):
        shown = ", ".join(symbol(n) for n in orphans[:5])
        more = f" and {len(orphans) - 5} more" if len(orphans) > 5 else ""
        notes = notes + (f"{len(orphans)} object{'s are' if len(orphans) > 1 else ' is'} "
                         f"attached to no place or room: {shown}{more}",)
    mesh: Mesh | MeshFile | None = mesh_file
    if graph.has_mesh() and graph.mesh.num_faces():
        raw = np.asarray(graph.mesh.get_vertices(), dtype=np.float64)
        mesh = Mesh(np.ascontiguousarray(raw[:3].T), np.ascontiguousarray(
            np.asarray(graph.mesh.get_faces()).T.astype(np.int64)),
            np.ascontiguousarray(raw[3:6].T) if raw.shape[0] >= 6
            else np.zeros((raw.shape[1], 3)))
    return SceneGraph(nodes, containment, adjacency, mesh, labelspaces, source, notes, agents)


def to_spark(scene: SceneGraph) -> spark_dsg.DynamicSceneGraph:
    """Convert a SceneGraph into a ``spark_dsg.DynamicSceneGraph`` (the inverse of from_spark)."""

    graph = spark_dsg.DynamicSceneGraph()
    for (layer, partition) in sorted({(int(n.layer), n.partition) for n in scene.nodes.values()}):
        if partition and not graph.has_layer(layer, partition):
            graph.add_layer(layer, partition, "MESH_PLACES" if layer == Layer.PLACES else "")
    kinds = {Layer.OBJECTS: spark_dsg.ObjectNodeAttributes, Layer.ROOMS:
             spark_dsg.RoomNodeAttributes, Layer.BUILDINGS: spark_dsg.SemanticNodeAttributes}
    for node in scene.nodes.values():
        if node.layer is Layer.PLACES:
            attributes = (spark_dsg.Place2dNodeAttributes() if node.partition
                          else spark_dsg.PlaceNodeAttributes())
        else:
            attributes = kinds[node.layer]()
        attributes.name = node.name
        attributes.position = np.array(node.position, dtype=float)
        if node.label is not None:
            attributes.semantic_label = node.label
        if node.distance is not None and hasattr(attributes, "distance"):
            attributes.distance = node.distance
        if node.box is not None:
            attributes.bounding_box = spark_dsg.BoundingBox(
                np.array(node.box.dimensions, dtype=np.float32),
                np.array(node.box.center, dtype=np.float32))
        graph.add_node(int(node.layer), spark_dsg.NodeSymbol(node.id), attributes,
                       node.partition)
    for a, b in scene.adjacency.edges:
        info = spark_dsg.EdgeAttributes()
        info.weight = float(scene.adjacency.edges[a, b].get("weight", 1.0))
        graph.insert_edge(spark_dsg.NodeSymbol(a), spark_dsg.NodeSymbol(b), info)
    for parent, child in scene.containment.edges:
        graph.insert_edge(spark_dsg.NodeSymbol(parent), spark_dsg.NodeSymbol(child))
    for (layer, partition), names in scene.labelspaces.items():
        graph.set_labelspace(spark_dsg.Labelspace(dict(names)), layer, partition)
    if scene.mesh is not None:
        mesh = spark_dsg.Mesh()
        mesh.set_vertices(np.vstack([scene.mesh.vertices.T, scene.mesh.colors.T]))
        mesh.set_faces(scene.mesh.faces.T.astype(np.int32))
        graph.mesh = mesh
    return graph


def save_scene_graph(scene: SceneGraph, path: str | os.PathLike, *,
                     include_mesh: bool = True) -> Path:
    """Write a SceneGraph as a spark-dsg file, atomically: JSON for ``.json``, else binary.

    With ``include_mesh=False`` the file has no mesh (a smaller file without obstacles).

    Raises
    ------
    SceneGraphError
        When ``path`` is the file the graph was read from (an input is never overwritten).
    """
    path = Path(path)
    if path.suffix not in (".json", ".sparkdsg"):
        raise SceneGraphError(f"{path}: a spark-dsg file ends in .json or .sparkdsg")
    if scene.source is not None and path.exists() and path.resolve() == scene.source.resolve():
        raise SceneGraphError(f"{path}: refusing to overwrite the file this scene graph was "
                              f"read from; choose another name")
    write_spark(to_spark(scene), path, include_mesh=include_mesh)
    return path


def write_spark(graph: spark_dsg.DynamicSceneGraph, path: Path, *,
                include_mesh: bool = True) -> None:
    """Save a spark-dsg graph to ``path`` atomically (engine.files)."""
    with atomic_output(path) as temporary, native_output():
        graph.save(str(temporary), include_mesh=include_mesh)

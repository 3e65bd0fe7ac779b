"""Semantic queries over a SceneGraph: objects of a class in rooms of a type, containment, where-is.

Owns resolving the words of a question against the scene (through the scene's Lexicon, the one
vocabulary missions use too: plurals, synonyms, did-you-mean) and the typed answers. It reads
the scene graph and the room classification; it never prints nor words an answer (that is
console.render's).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from engine.scene.dsg import Layer, Limitation, SceneGraph, SceneGraphError, parse_symbol
from engine.scene.ids import symbol
from engine.scene import worlds
from engine.scene.rooms import Classification, Classifier, classify_rooms
from grammar.words import Lexicon, plural, suggest
from grammar.command import (CommandError, ContainsQuery, ContentsQuery, CountQuery, NearQuery,
                             ObjectsQuery, Query, Ref, RoomsWithQuery, WhereQuery, Words,
                             keyword_slip, parse_query)

__all__ = ["UnknownWordError", "Found", "RoomRow", "Named", "RoomScope", "Answer", "SceneIndex",
           "answer", "ask", "Description", "describe"]

_KIND = {Layer.PLACES: "place", Layer.ROOMS: "room", Layer.BUILDINGS: "building"}
ANY_CLASS = frozenset({"object", "objects", "thing", "things", "item", "items", "anything",
                       "everything"})


# How much of a long question or word a message quotes.
_QUOTED = 80


def _quote(word: str) -> str:
    """A word for a message; a long one is not repeated (the source line below shows it)."""
    return f"'{word}'" if len(word) <= _QUOTED else f"named by the {len(word):,} characters below"


class UnknownWordError(CommandError):
    """A word of a question that names nothing in this scene, with a did-you-mean."""


@dataclass(frozen=True, slots=True)
class Found:
    """One object in an answer: what and where it is."""

    id: int
    name: str
    cls: str
    room: int | None
    room_type: str | None
    place: int | None
    position: tuple[float, float, float]
    distance: float | None = None

    @property
    def symbol(self) -> str:
        return symbol(self.id)


@dataclass(frozen=True, slots=True)
class RoomRow:
    """One room in an answer or a description."""

    id: int
    name: str
    type: str
    explanation: str

    @property
    def symbol(self) -> str:
        return symbol(self.id)


@dataclass(frozen=True, slots=True)
class Named:
    """A node an answer names: its id and name, and its type when it is a classified room."""

    id: int
    name: str
    room_type: str | None = None

    @property
    def symbol(self) -> str:
        return symbol(self.id)


@dataclass(frozen=True, slots=True)
class RoomScope:
    """The rooms a phrase of a question named: every room of a type (``noun``, as the scene's
    words say it), or one room by its name or id (``noun`` None)."""

    rooms: tuple[RoomRow, ...]
    noun: str | None = None


@dataclass(frozen=True, slots=True)
class Answer:
    """The answer to one question, typed: what was asked and what the scene holds for it.

    ``cls`` is the class asked about (None: any), ``scope`` the rooms asked about (None:
    anywhere), ``objects`` the objects found, ``rooms`` the rooms listed (those asked about for
    a room's contents, those found for "which rooms"), ``value`` the count or the yes/no;
    ``within`` is what holds the node a "where is" asks about (None: nothing), ``anchor`` the
    node a "near" question measures from. console.render words it.
    """

    query: Query
    objects: tuple[Found, ...]
    value: bool | int | None = None
    rooms: tuple[RoomRow, ...] = ()
    cls: str | None = None
    scope: RoomScope | None = None
    within: Named | None = None
    anchor: Named | None = None

    def to_json(self) -> dict:
        """The ``query --json`` document's value and objects (its sentence is the console's)."""
        return {"value": self.value, "objects": [
            {"id": f.symbol, "name": f.name, "class": f.cls,
             "room": None if f.room is None else symbol(f.room), "room_type": f.room_type,
             "position": [round(v, 6) for v in f.position]} for f in self.objects]}


class SceneIndex:
    """A scene graph prepared for questions: rooms classified, objects by class and by room.

    Build it once per scene (it classifies every room); each question then costs a few lookups.
    """

    def __init__(self, scene: SceneGraph, classifier: Classifier | None = None,
                 lexicon: Lexicon | None = None) -> None:
        self.scene = scene
        # One vocabulary for questions, missions and messages: the scene's labels.yaml.
        self.lexicon: Lexicon = lexicon if lexicon is not None else worlds.lexicon(scene)
        self.classification: dict[int, Classification] = classify_rooms(scene, classifier)
        objects = scene.layer(Layer.OBJECTS)
        self.object_ids = np.array([o.id for o in objects], dtype=np.uint64)
        self.by_class: dict[str, tuple[int, ...]] = {}
        self.by_name: dict[str, int] = {}
        self.room_of: dict[int, int | None] = {}
        for o in objects:
            self.by_class.setdefault(scene.class_name(o.id), ())
            self.by_class[scene.class_name(o.id)] += (o.id,)
            self.by_name.setdefault(o.name.lower(), o.id)
            self.room_of[o.id] = scene.room_of(o.id)
        self.rooms_by_type: dict[str, tuple[int, ...]] = {}
        self.room_by_name: dict[str, int] = {}
        for room, c in sorted(self.classification.items()):
            self.rooms_by_type[c.type] = self.rooms_by_type.get(c.type, ()) + (room,)
            self.room_by_name.setdefault(scene.nodes[room].name.lower(), room)

    # -- resolving the words of a question -------------------------------------------------

    def _unknown(self, query: Query, words: Words, what: str, choices) -> UnknownWordError:
        hint = suggest(words.text[:_QUOTED], choices, shown="{}", most=3) or keyword_slip(
            words.text[:_QUOTED])
        width = words.end_column - words.column
        source = query.source
        if len(source) > _QUOTED:   # quoted once, and only its start: the caret shows the rest
            source = source[:_QUOTED] + f"... ({len(query.source):,} characters)"
            width = max(1, min(width, _QUOTED - words.column + 1))
        return UnknownWordError(f"no {what} {_quote(words.text)} in this scene", source,
                                min(words.column, _QUOTED), width, hint=hint)

    def resolve_class(self, query: Query, words: Words | None) -> str | None:
        """The scene's class a word names (None: any class)."""
        if words is None or words.text in ANY_CLASS:
            return None
        name = self.lexicon.canonical(words.text, known=self.by_class)
        if name in self.by_class:
            return name
        vocabulary = list(self.by_class) + [plural(c) for c in self.by_class]
        raise self._unknown(query, words, "class", vocabulary)

    def _need_rooms(self, query: Query, where: Words | Ref) -> None:
        if not self.classification:
            raise UnknownWordError("this scene graph has no rooms: no queries by room",
                                   query.source, where.column, where.end_column - where.column)

    def resolve_rooms(self, query: Query, where: Words | Ref) -> RoomScope:
        """The rooms a phrase names: a type, a room's name or a room id."""
        self._need_rooms(query, where)
        if isinstance(where, Ref):
            node = self._ref(query, where)
            if node not in self.classification:
                raise UnknownWordError(f"{where.text} is not a room", query.source, where.column,
                                       where.end_column - where.column)
            return RoomScope((self.room_row(node),))
        name = self.lexicon.canonical(where.text, known=self.rooms_by_type)
        if name in self.rooms_by_type:
            return RoomScope(tuple(self.room_row(r) for r in self.rooms_by_type[name]),
                             self.lexicon.noun(name))
        if where.text in self.room_by_name:
            return RoomScope((self.room_row(self.room_by_name[where.text]),))
        vocabulary = (list(self.rooms_by_type) + [plural(t) for t in self.rooms_by_type]
                      + list(self.room_by_name))
        raise self._unknown(query, where, "room or room type", vocabulary)

    def _ref(self, query: Query, ref: Ref) -> int:
        try:
            node = parse_symbol(ref.text)
        except SceneGraphError as error:
            raise UnknownWordError(str(error), query.source, ref.column,
                                   ref.end_column - ref.column) from None
        if node not in self.scene.nodes:
            raise UnknownWordError(f"no node {ref.text} in this scene", query.source, ref.column,
                                   ref.end_column - ref.column)
        return node

    def resolve_target(self, query: Query, target: Words | Ref) -> int:
        """The object (by name, or a class with one object) or node (by id) a phrase names."""
        if isinstance(target, Ref):
            return self._ref(query, target)
        if target.text in self.by_name:
            return self.by_name[target.text]
        cls = self.lexicon.canonical(target.text, known=self.by_class)
        if cls in self.by_class:
            members = self.by_class[cls]
            if len(members) == 1:
                return members[0]
            names = ", ".join(self.scene.nodes[m].name for m in members[:4])
            raise UnknownWordError(f"there are {len(members)} {plural(cls)}; name one "
                                   f"({names}, ...)", query.source, target.column,
                                   target.end_column - target.column)
        raise self._unknown(query, target, "object", list(self.by_name))

    # -- answers ----------------------------------------------------------------------------

    def found(self, node: int, distance: float | None = None) -> Found:
        scene = self.scene
        room = self.room_of.get(node, scene.room_of(node))
        layer = scene.nodes[node].layer
        return Found(node, scene.nodes[node].name,
                     scene.class_name(node) if layer is Layer.OBJECTS else _KIND[layer], room,
                     self.classification[room].type if room in self.classification else None,
                     scene.place_of(node), scene.nodes[node].position, distance)

    def room_row(self, room: int) -> RoomRow:
        c = self.classification[room]
        return RoomRow(room, self.scene.nodes[room].name, c.type, c.explain())

    def objects(self, cls: str | None, rooms: tuple[int, ...] | None) -> tuple[int, ...]:
        """Objects of a class (None: any) in any of the rooms (None: anywhere), in id order."""
        pool = self.by_class.get(cls, ()) if cls is not None else tuple(
            int(i) for i in self.object_ids)
        if rooms is None:
            return tuple(sorted(pool))
        wanted = set(rooms)
        return tuple(sorted(o for o in pool if self.room_of.get(o) in wanted))


def answer(index: SceneIndex, query: Query) -> Answer:
    """Answer a parsed question on an indexed scene.

    Raises
    ------
    UnknownWordError
        When a word names no class, room type, room or object of the scene (with a did-you-mean).
    """
    for kind, step in _STEPS:
        if isinstance(query, kind):
            return step(index, query)
    raise TypeError(f"not a query: {query!r}")


def _scope(index: SceneIndex, query: Query, room: Words | Ref | None) -> RoomScope | None:
    return index.resolve_rooms(query, room) if room else None


def _in_scope(index: SceneIndex, cls: str | None, scope: RoomScope | None) -> tuple[Found, ...]:
    rooms = None if scope is None else tuple(r.id for r in scope.rooms)
    return tuple(index.found(o) for o in index.objects(cls, rooms))


def _objects(index: SceneIndex, query: ObjectsQuery | CountQuery) -> Answer:
    cls = index.resolve_class(query, query.cls)
    scope = _scope(index, query, query.room)
    found = _in_scope(index, cls, scope)
    value = len(found) if isinstance(query, CountQuery) else None
    return Answer(query, found, value, cls=cls, scope=scope)


def _contains(index: SceneIndex, query: ContainsQuery) -> Answer:
    cls = index.resolve_class(query, query.cls)
    scope = _scope(index, query, query.room)
    found = _in_scope(index, cls, scope)
    return Answer(query, found, bool(found), cls=cls, scope=scope)


def _where(index: SceneIndex, query: WhereQuery) -> Answer:
    node = index.resolve_target(query, query.target)
    found = index.found(node)
    scene = index.scene
    parent = scene.parent(node)
    if found.room is not None:
        within = Named(found.room, scene.nodes[found.room].name,
                       index.classification[found.room].type)
    elif parent is not None:   # a room is in its building, a place in its room
        within = Named(parent, scene.nodes[parent].name)
    else:
        within = None
    return Answer(query, (found,), within=within)


def _contents(index: SceneIndex, query: ContentsQuery) -> Answer:
    scope = index.resolve_rooms(query, query.room)
    return Answer(query, _in_scope(index, None, scope), rooms=scope.rooms, scope=scope)


def _rooms_with(index: SceneIndex, query: RoomsWithQuery) -> Answer:
    cls = index.resolve_class(query, query.cls)
    found = tuple(index.found(o) for o in index.objects(cls, None))
    rooms = tuple(index.room_row(r) for r in sorted({f.room for f in found
                                                      if f.room is not None}))
    return Answer(query, found, rooms=rooms, cls=cls)


def _near(index: SceneIndex, query: NearQuery) -> Answer:
    cls = index.resolve_class(query, query.cls)
    anchor = index.resolve_target(query, query.target)
    scene = index.scene
    pool = np.array(index.objects(cls, None), dtype=np.uint64)
    centre = np.array(scene.nodes[anchor].position[:2])
    xy = np.array([scene.nodes[int(o)].position[:2] for o in pool]).reshape(-1, 2)
    distance = np.linalg.norm(xy - centre, axis=1) if len(pool) else np.zeros(0)
    near = (distance <= query.distance) & (pool != np.uint64(anchor))
    order = np.lexsort((pool[near], distance[near]))
    found = tuple(index.found(int(o), float(d))
                  for o, d in zip(pool[near][order], distance[near][order]))
    return Answer(query, found, len(found), cls=cls,
                  anchor=Named(anchor, scene.nodes[anchor].name))


# Each kind of question and the step that answers it.
_STEPS: tuple[tuple[type | tuple[type, ...], Callable[[SceneIndex, Query], Answer]], ...] = (
    ((ObjectsQuery, CountQuery), _objects), (ContainsQuery, _contains), (WhereQuery, _where),
    (ContentsQuery, _contents), (RoomsWithQuery, _rooms_with), (NearQuery, _near))


def ask(index: SceneIndex, text: str) -> Answer:
    """Parse a question and answer it (see :func:`grammar.command.parse_query` and :func:`answer`).

    Raises
    ------
    grammar.command.CommandSyntaxError
        For a sentence the grammar does not accept.
    UnknownWordError
        For a word that names nothing in the scene.
    """
    return answer(index, parse_query(text))


@dataclass(frozen=True, slots=True)
class Description:
    """What a scene graph holds: layer counts, mesh faces, rooms with their types, classes."""

    mesh_faces: int
    layers: Mapping[str, int]
    rooms: tuple[RoomRow, ...]
    objects_by_class: Mapping[str, int]
    limitations: tuple[Limitation, ...]
    notes: tuple[str, ...]

    def to_json(self) -> dict:
        """The ``world --json`` document (docs/formats.md)."""
        return {"mesh_faces": self.mesh_faces, "layers": dict(self.layers),
                "rooms": [{"id": r.symbol, "name": r.name, "type": r.type} for r in self.rooms],
                "objects_by_class": dict(self.objects_by_class),
                "limitations": [{"missing": lim.missing,
                                 "removes": [c.name.lower() for c in lim.removes]}
                                for lim in self.limitations],
                "notes": list(self.notes)}


def describe(index: SceneIndex) -> Description:
    """Summarise an indexed scene (``groundplan world``)."""
    from engine.motion.geometry import floor_height   # shapely's stack: not for a question

    scene = index.scene
    bottoms = np.array([n.box.min[2] for n in scene.layer(Layer.OBJECTS) if n.box is not None],
                       dtype=float)
    floor, source = floor_height(None if scene.mesh is None else scene.mesh.vertices, bottoms)
    labels = worlds.labels_path(scene)
    notes = (*scene.notes,
             f"the floor is at z = {floor:.2f} m (from {source}); obstacles are what stands "
             f"between 0.05 m above it and a vehicle's height",
             f"words for classes and room types: {labels}" if labels is not None
             else "words for classes and room types: the defaults (no labels.yaml beside it)")
    return Description(
        mesh_faces=0 if scene.mesh is None else int(len(scene.mesh.faces)),
        layers={layer.name.lower(): scene.count(layer) for layer in Layer},
        rooms=tuple(index.room_row(r) for r in sorted(index.classification)),
        objects_by_class={c: len(ids) for c, ids in sorted(index.by_class.items())},
        limitations=scene.limitations,
        notes=notes)

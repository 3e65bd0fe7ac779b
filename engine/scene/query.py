"""Semantic queries over a SceneGraph: objects of a class in rooms of a type, containment, where-is.

Owns resolving the words of a question against the scene (through the scene's Lexicon, the one
vocabulary missions use too: plurals, synonyms, did-you-mean) and the typed answers. It reads
the scene graph and the room classification; it never prints.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from engine.scene.dsg import Layer, Limitation, SceneGraph, SceneGraphError, parse_symbol
from engine.scene.ids import symbol
from engine.scene import worlds
from engine.scene.rooms import Classification, Classifier, classify_rooms
from grammar.words import Lexicon, plural, singular, suggest
from grammar.command import (CommandError, ContainsQuery, ContentsQuery, CountQuery, NearQuery,
                             ObjectsQuery, Query, Ref, RoomsWithQuery, WhereQuery, Words,
                             keyword_slip, parse_query)

__all__ = ["UnknownWordError", "Found", "RoomRow", "Answer", "SceneIndex", "answer", "ask",
           "Description", "describe", "singular", "plural"]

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
class Answer:
    """The answer to one question: the sentence, the objects it is about, and a yes/no or count."""

    query: Query
    sentence: str
    objects: tuple[Found, ...]
    value: bool | int | None = None
    rooms: tuple[RoomRow, ...] = ()

    def to_json(self) -> dict:
        """The ``query --json`` document (docs/formats.md)."""
        return {"answer": self.sentence, "value": self.value, "objects": [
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

    def resolve_rooms(self, query: Query, where: Words | Ref) -> tuple[tuple[int, ...], str]:
        """The rooms a phrase names (a type, a room's name or a room id), and words for them."""
        self._need_rooms(query, where)
        if isinstance(where, Ref):
            node = self._ref(query, where)
            if node not in self.classification:
                raise UnknownWordError(f"{where.text} is not a room", query.source, where.column,
                                       where.end_column - where.column)
            return (node,), self.room_words(node)
        name = self.lexicon.canonical(where.text, known=self.rooms_by_type)
        if name in self.rooms_by_type:
            rooms = self.rooms_by_type[name]
            return rooms, f"the {plural(self.lexicon.noun(name), len(rooms))}"
        if where.text in self.room_by_name:
            room = self.room_by_name[where.text]
            return (room,), self.room_words(room)
        vocabulary = (list(self.rooms_by_type) + [plural(t) for t in self.rooms_by_type]
                      + list(self.room_by_name))
        raise self._unknown(query, where, "room or room type", vocabulary)

    def room_words(self, room: int) -> str:
        """A room as answers name it: ``R(8) (kitchen, a kitchen)``."""
        name = self.scene.nodes[room].name
        shown = "" if name == symbol(room) else f"{name}, "
        return f"{symbol(room)} ({shown}{_a(self.classification[room].type)})"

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


def _a(word: str) -> str:
    return f"{'an' if word[:1] in 'aeiou' else 'a'} {word}"


def _names(found: tuple[Found, ...], limit: int = 12) -> str:
    names = [f.name for f in found[:limit]]
    more = f" and {len(found) - limit} more" if len(found) > limit else ""
    return ", ".join(names) + more


def answer(index: SceneIndex, query: Query) -> Answer:
    """Answer a parsed question on an indexed scene.

    Raises
    ------
    UnknownWordError
        When a word names no class, room type, room or object of the scene (with a did-you-mean).
    """
    scene = index.scene
    if isinstance(query, (ObjectsQuery, CountQuery)):
        cls = index.resolve_class(query, query.cls)
        rooms, where = index.resolve_rooms(query, query.room) if query.room else (None, "")
        found = tuple(index.found(o) for o in index.objects(cls, rooms))
        what = cls or "object"
        place = f" in {where}" if where else ""
        if isinstance(query, CountQuery):
            verb = "is" if len(found) == 1 else "are"
            return Answer(query, f"There {verb} {len(found)} {plural(what, len(found))}{place}.",
                          found, len(found))
        if not found:
            return Answer(query, f"No {what}{place}.", found)
        return Answer(query, f"{len(found)} {plural(what, len(found))}{place}: "
                             f"{_names(found)}.", found)
    if isinstance(query, ContainsQuery):
        cls = index.resolve_class(query, query.cls)
        rooms, where = index.resolve_rooms(query, query.room) if query.room else (None, "")
        found = tuple(index.found(o) for o in index.objects(cls, rooms))
        what = _a(cls) if cls else "anything"
        place = f" in {where}" if where else " in this scene"
        if found:
            return Answer(query, f"Yes: {len(found)} {plural(cls or 'object', len(found))}"
                                 f"{place}: {_names(found)}.", found, True)
        return Answer(query, f"No: there is not {what}{place}.", found, False)
    if isinstance(query, WhereQuery):
        node = index.resolve_target(query, query.target)
        f = index.found(node)
        who = f.name if f.name == f.symbol else f"{f.name} ({f.symbol})"
        parent = scene.parent(node)
        if f.room is not None:
            where = f"in {index.room_words(f.room)}"
        elif parent is not None:   # a room is in its building, a place in its room
            where = f"in {scene.nodes[parent].name} ({symbol(parent)})" if \
                scene.nodes[parent].name != symbol(parent) else f"in {symbol(parent)}"
        else:
            where = "in no room"
        place = f", at place {symbol(f.place)}" if f.place is not None else ""
        x, y, z = f.position
        return Answer(query, f"{who} is {where}{place}, position ({x:.2f}, {y:.2f}, {z:.2f}).",
                      (f,))
    if isinstance(query, ContentsQuery):
        rooms, where = index.resolve_rooms(query, query.room)
        found = tuple(index.found(o) for o in index.objects(None, rooms))
        noun = plural("object", len(found))
        verb = "contains" if len(rooms) == 1 else "contain"
        rows = tuple(index.room_row(r) for r in rooms)
        if not found:
            return Answer(query, f"{where[0].upper()}{where[1:]} {verb} no objects.", found,
                          rooms=rows)
        return Answer(query, f"{where[0].upper()}{where[1:]} {verb} {len(found)} {noun}: "
                             f"{_names(found)}.", found, rooms=rows)
    if isinstance(query, RoomsWithQuery):
        cls = index.resolve_class(query, query.cls)
        found = tuple(index.found(o) for o in index.objects(cls, None))
        rooms = tuple(sorted({f.room for f in found if f.room is not None}))
        rows = tuple(index.room_row(r) for r in rooms)
        what = _a(cls) if cls else "anything"
        if not rows:
            return Answer(query, f"No room contains {what}.", found, rooms=rows)
        shown = ", ".join(f"{r.symbol} ({r.name})" if r.name != r.symbol else r.symbol
                          for r in rows)
        verb = "contains" if len(rows) == 1 else "contain"
        return Answer(query, f"{len(rows)} {plural('room', len(rows))} {verb} {what}: {shown}.",
                      found, rooms=rows)
    if isinstance(query, NearQuery):
        cls = index.resolve_class(query, query.cls)
        anchor = index.resolve_target(query, query.target)
        pool = np.array(index.objects(cls, None), dtype=np.uint64)
        centre = np.array(scene.nodes[anchor].position[:2])
        xy = np.array([scene.nodes[int(o)].position[:2] for o in pool]).reshape(-1, 2)
        distance = np.linalg.norm(xy - centre, axis=1) if len(pool) else np.zeros(0)
        near = (distance <= query.distance) & (pool != np.uint64(anchor))
        order = np.lexsort((pool[near], distance[near]))
        found = tuple(index.found(int(o), float(d))
                      for o, d in zip(pool[near][order], distance[near][order]))
        what = plural(cls or "object", len(found))
        anchor_name = scene.nodes[anchor].name
        if not found:
            return Answer(query, f"No {cls or 'object'} within {query.distance:g} m of "
                                 f"{anchor_name}.", found, 0)
        listed = ", ".join(f"{f.name} ({f.distance:.1f} m)" for f in found[:12])
        more = f" and {len(found) - 12} more" if len(found) > 12 else ""
        return Answer(query, f"{len(found)} {what} within {query.distance:g} m of "
                             f"{anchor_name}: {listed}{more}.", found, len(found))
    raise TypeError(f"not a query: {query!r}")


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

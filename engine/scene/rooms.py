"""Room classification: what type each room of a scene graph is, and why.

Owns the Classifier protocol, the default decision tree (its rules are data, beside a world) and
the features it reads (objects contained, shape). It must not change the scene graph or print.
"""

from __future__ import annotations

import enum
import os
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np
import shapely
import yaml

from engine.scene.dsg import Layer, SceneGraph, SceneGraphError
from engine.scene.ids import symbol

__all__ = ["Source", "Classification", "Classifier", "RoomFeatures", "room_features",
           "RoomTest", "Branch", "Leaf", "DecisionTree", "LabelClassifier", "RulesError",
           "read_rules", "default_classifier", "classify_rooms"]


class RulesError(SceneGraphError):
    """A room rules file that cannot be used, naming the file and the entry that is wrong."""


class Source(enum.Enum):
    """Where a room's type came from."""

    LABEL = "the file's room label"
    RULES = "the classification rules"


@dataclass(frozen=True, slots=True)
class Classification:
    """A room's type, where it came from and the evidence for it.

    >>> c = Classification(5908722711110090756, "kitchen", Source.RULES, ("fridge", "sink"))
    >>> c.explain()
    'R(4) is a kitchen: fridge, sink'
    """

    room: int
    type: str
    source: Source
    evidence: tuple[str, ...]

    def explain(self) -> str:
        article = "an" if self.type[:1] in "aeiou" else "a"
        return f"{symbol(self.room)} is {article} {self.type}: {', '.join(self.evidence)}"


@runtime_checkable
class Classifier(Protocol):
    """Anything that can type one room of a scene graph; callers only use this method."""

    def classify(self, scene: SceneGraph, room: int) -> Classification: ...


@dataclass(frozen=True, slots=True)
class RoomFeatures:
    """What a decision tree looks at: the objects a room holds and its shape (metres)."""

    counts: Mapping[str, int]
    length: float | None
    width: float | None

    @property
    def objects(self) -> int:
        return sum(self.counts.values())

    @property
    def area(self) -> float | None:
        return None if self.length is None else self.length * self.width

    @property
    def aspect(self) -> float | None:
        if self.length is None or self.width <= 0:
            return None
        return self.length / self.width


def room_features(scene: SceneGraph, room: int) -> RoomFeatures:
    """The class counts of a room's objects and its length and width.

    The shape is the smallest rotated rectangle around the room's places, widened by the median
    distance between neighbouring places; without three places, the room's bounding box.
    """
    counts = Counter(scene.class_name(o) for o in scene.contents(room))
    places = [c for c in scene.children(room) if scene.nodes[c].layer is Layer.PLACES]
    members = set(places)
    length = width = None
    if len(places) >= 3:
        points = np.array([scene.nodes[p].position[:2] for p in places])
        rect = shapely.minimum_rotated_rectangle(shapely.multipoints(points))
        if isinstance(rect, shapely.Polygon):
            corners = np.array(rect.exterior.coords)[:3]
            sides = sorted(np.linalg.norm(np.diff(corners, axis=0), axis=1))
            steps = [scene.adjacency.edges[a, b].get("weight", 0.0)
                     for a in places for b in scene.adjacency.neighbors(a) if b in members]
            pad = float(np.median(steps)) if steps else 0.0
            width, length = sides[0] + pad, sides[1] + pad
    if length is None and scene.nodes[room].box is not None:
        dx, dy, _ = scene.nodes[room].box.dimensions
        if dx > 0 and dy > 0:
            width, length = sorted((dx, dy))
    return RoomFeatures(dict(sorted(counts.items())), length, width)


@dataclass(frozen=True, slots=True)
class RoomTest:
    """The tests of one tree node; all given tests must hold (see the rules file's header)."""

    has_any: tuple[str, ...] = ()
    has_all: tuple[str, ...] = ()
    at_least: Mapping[str, int] = field(default_factory=dict)
    min_aspect: float | None = None
    max_density: float | None = None

    def test(self, features: RoomFeatures) -> tuple[bool, tuple[str, ...]]:
        """Whether the room passes, and the evidence (what it holds, its shape) when it does."""
        evidence: list[str] = []
        counts = features.counts
        if self.has_any:
            present = [c for c in self.has_any if counts.get(c)]
            if not present:
                return False, ()
            evidence += present
        if self.has_all:
            if not all(counts.get(c) for c in self.has_all):
                return False, ()
            evidence += [c for c in self.has_all if c not in evidence]
        for cls, n in self.at_least.items():
            if counts.get(cls, 0) < n:
                return False, ()
            evidence.append(f"{counts[cls]} {cls}s" if counts[cls] != 1 else f"1 {cls}")
        if self.min_aspect is not None:
            if features.aspect is None or features.aspect < self.min_aspect:
                return False, ()
            evidence.append(f"long and narrow ({features.length:.1f} m x {features.width:.1f} m)")
        if self.max_density is not None:
            if features.area is None or features.objects > self.max_density * features.area:
                return False, ()
            evidence.append(f"{features.objects} object{'s' if features.objects != 1 else ''}")
        return True, tuple(evidence)


@dataclass(frozen=True, slots=True)
class Leaf:
    type: str


@dataclass(frozen=True, slots=True)
class Branch:
    condition: RoomTest
    then: Branch | Leaf
    otherwise: Branch | Leaf


@dataclass(frozen=True, slots=True)
class DecisionTree:
    """The default classifier: a decision tree over a room's objects and shape.

    Examples
    --------
    >>> tree = DecisionTree(Branch(RoomTest(has_any=("toilet",)), Leaf("bathroom"), Leaf("room")))
    >>> tree.decide(RoomFeatures({"toilet": 2, "sink": 1}, 5.0, 3.0))
    ('bathroom', ('toilet',))
    """

    root: Branch | Leaf

    def decide(self, features: RoomFeatures) -> tuple[str, tuple[str, ...]]:
        """The type the tree gives these features, with the evidence of the tests it passed."""
        node, evidence = self.root, []
        while isinstance(node, Branch):
            passed, why = node.condition.test(features)
            evidence += why if passed else []
            node = node.then if passed else node.otherwise
        return node.type, tuple(evidence) or ("nothing else fits",)

    def classify(self, scene: SceneGraph, room: int) -> Classification:
        kind, evidence = self.decide(room_features(scene, room))
        return Classification(room, kind, Source.RULES, evidence)


@dataclass(frozen=True, slots=True)
class LabelClassifier:
    """Rooms keep the type their file's labelspace names; the fallback decides for the others."""

    fallback: Classifier

    def classify(self, scene: SceneGraph, room: int) -> Classification:
        node = scene.node(room)
        if node.label_name is not None:
            return Classification(room, node.label_name, Source.LABEL,
                                  (f"labelled {node.label_name} in the file",))
        return self.fallback.classify(scene, room)


_CONDITIONS = {"has_any", "has_all", "at_least", "min_aspect", "max_density"}


def _tree_node(data, where: str) -> Branch | Leaf:
    if not isinstance(data, dict):
        raise RulesError(f"{where}: expected a mapping with 'type' or 'if'/'then'/'else'")
    if "type" in data:
        return Leaf(str(data["type"]))
    for key in ("if", "then", "else"):
        if key not in data:
            raise RulesError(f"{where}: missing '{key}'")
    tests = data["if"]
    unknown = set(tests) - _CONDITIONS if isinstance(tests, dict) else {"(not a mapping)"}
    if unknown:
        raise RulesError(f"{where}.if: unknown condition {', '.join(sorted(unknown))} "
                         f"(known: {', '.join(sorted(_CONDITIONS))})")
    try:
        condition = RoomTest(
            has_any=tuple(str(c) for c in tests.get("has_any", ())),
            has_all=tuple(str(c) for c in tests.get("has_all", ())),
            at_least={str(k): int(v) for k, v in (tests.get("at_least") or {}).items()},
            min_aspect=None if tests.get("min_aspect") is None else float(tests["min_aspect"]),
            max_density=None if tests.get("max_density") is None
            else float(tests["max_density"]))
    except (TypeError, ValueError, AttributeError) as error:
        raise RulesError(f"{where}.if: {error}") from None
    return Branch(condition, _tree_node(data["then"], f"{where}.then"),
                  _tree_node(data["else"], f"{where}.else"))


def read_rules(path: str | os.PathLike) -> DecisionTree:
    """Read a room rules file (YAML, docs/formats.md "Room rules") into a DecisionTree.

    Raises
    ------
    RulesError
        For YAML that does not parse or a tree node that is malformed, naming where.
    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as error:
        raise RulesError(f"{path}: not valid YAML: {error}") from None
    if not isinstance(data, dict) or "tree" not in data:
        raise RulesError(f"{path}: missing 'tree'")
    return DecisionTree(_tree_node(data["tree"], f"{path}: tree"))


def default_classifier() -> Classifier:
    """File labels first, then the office world's decision tree."""
    from engine.scene.worlds import rules_path

    return LabelClassifier(read_rules(rules_path("office")))


def classify_rooms(scene: SceneGraph, classifier: Classifier | None = None
                   ) -> dict[int, Classification]:
    """Every room of the scene, classified (by :func:`default_classifier` unless given one)."""
    classifier = classifier or default_classifier()
    return {room.id: classifier.classify(scene, room.id) for room in scene.layer(Layer.ROOMS)}

"""engine.scene.query: answers on the office and on real graphs, against answers computed here."""

from __future__ import annotations

import numpy as np
import pytest
import spark_dsg
from hypothesis import given, settings, strategies as st

from engine.scene import worlds
from engine.scene.dsg import Layer, load_scene_graph
from engine.scene.ids import make_symbol
from engine.scene.query import SceneIndex, UnknownWordError, ask, describe
from engine.scene.rooms import Classification, Source
from engine.scene.worlds import builder
from console.render import answer_sentence
from grammar.command import CommandSyntaxError
from grammar.words import plural

B45 = "omniplanner_b45_clip_final_connected_rooms_and_labelspace.json"


@pytest.fixture(scope="module")
def office():
    plan = builder.read_floor_plan(worlds.floor_plan_path("office"))
    return builder.build(plan.coarser(floor_cell=1.0, wall_cell=1.0))


@pytest.fixture(scope="module")
def index(office) -> SceneIndex:
    return SceneIndex(office)


def _room(scene, node):
    """Climb the containment edges by hand (not through SceneGraph.room_of)."""
    while node is not None and scene.nodes[node].layer is not Layer.ROOMS:
        parents = list(scene.containment.predecessors(node))
        node = parents[0] if parents else None
    return node


def _scan(scene, cls=None, room_type=None):
    """Objects of a class in rooms of a labelled type, by a plain scan over every node."""
    found = set()
    for node in scene.nodes.values():
        if node.layer is not Layer.OBJECTS or (cls and node.label_name != cls):
            continue
        room = _room(scene, node.id)
        if room_type is None or (room is not None and scene.nodes[room].label_name == room_type):
            found.add(node.id)
    return found


CLASSES = ["plant", "chair", "trashcan", "painting", "desk", "sink", "toilet", "couch", "fridge"]
TYPES = ["hallway", "office", "kitchen", "bathroom", "lobby", "conference room"]


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(CLASSES), st.sampled_from(TYPES), st.booleans(), st.booleans(),
       st.sampled_from(["", "the ", "all "]))
def test_objects_in_rooms_of_a_type(index, cls, kind, many, rooms_plural, article):
    text = f"{plural(cls) if many else cls} in {article}{plural(kind) if rooms_plural else kind}?"
    expected = _scan(index.scene, cls, kind)
    result = ask(index, text)
    assert {f.id for f in result.objects} == expected
    assert all(f.room_type == kind and f.cls == cls for f in result.objects)
    count = ask(index, f"how many {plural(cls)} are in the {plural(kind)}?")
    assert count.value == len(expected)
    contains = ask(index, f"does the {kind} contain a {cls}?")
    assert contains.value is bool(expected)


def test_thesis_questions(index):
    plants = ask(index, "Where are the plants in the hallways?")
    assert len(plants.objects) == 6
    assert answer_sentence(plants).startswith("6 plants in the hallways: plant-1")
    assert all(f.place is not None for f in plants.objects)
    painting = ask(index, "does the conference room contain a painting?")
    assert painting.value is True
    assert ask(index, "does the kitchen contain a toilet?").value is False


def test_synonyms_and_plurals(index):
    assert {f.id for f in ask(index, "trash cans in corridors").objects} == _scan(
        index.scene, "trashcan", "hallway")
    assert len(ask(index, "sofas in the lobby").objects) == 2
    assert len(ask(index, "bookshelves in offices").objects) == 10


def test_where_is(index, office):
    result = ask(index, "where is plant-3?")
    (found,) = result.objects
    assert found.name == "plant-3"
    assert found.room == _room(office, found.id)
    assert found.place in set(office.containment.predecessors(found.id))
    assert found.position == office.nodes[found.id].position
    assert "hallway-south" in answer_sentence(result) and "place p(" in answer_sentence(result)
    assert ask(index, f"where is {found.symbol}").objects == result.objects
    assert ask(index, "where is the fridge").objects[0].cls == "fridge"


def test_what_is_in_a_room(index, office):
    kitchen = make_symbol("R", 8)
    result = ask(index, "what is in R(8)?")
    expected = {o for o in office.nodes if office.nodes[o].layer is Layer.OBJECTS
                and _room(office, o) == kitchen}
    assert {f.id for f in result.objects} == expected
    assert result.rooms[0].explanation.startswith("R(8) is a kitchen")
    assert {f.id for f in ask(index, "what does the kitchen contain").objects} == expected


def test_which_rooms(index, office):
    result = ask(index, "which rooms contain a plant?")
    expected = {_room(office, o) for o in _scan(office, "plant")}
    assert {r.id for r in result.rooms} == expected
    assert answer_sentence(result).startswith(f"{len(expected)} rooms contain a plant")


def test_within_a_distance(index, office):
    anchor = next(o.id for o in office.layer(Layer.OBJECTS) if o.name == "plant-3")
    for text, cls in (("objects within 4 m of plant-3", None), ("chairs within 9 m of plant-3",
                                                                  "chair")):
        result = ask(index, text)
        radius = float(text.split()[2])
        centre = np.array(office.nodes[anchor].position[:2])
        expected = {o for o in _scan(office, cls) if o != anchor and np.linalg.norm(
            np.array(office.nodes[o].position[:2]) - centre) <= radius}
        assert {f.id for f in result.objects} == expected
        distances = [f.distance for f in result.objects]
        assert distances == sorted(distances)
    place = office.place_of(anchor)
    near_place = ask(index, f"what is within 1.5 m of p({place & ((1 << 56) - 1)})?")
    assert anchor in {f.id for f in near_place.objects}


def test_counts_anywhere(index, office):
    assert ask(index, "how many chairs?").value == len(_scan(office, "chair"))
    assert ask(index, "how many objects are there?").value == office.count(Layer.OBJECTS)


@pytest.mark.parametrize("text, message, hint, column", [
    ("plnts in hallways", "no class 'plnts'", "did you mean plants", 1),
    ("whch", "no class 'whch'", "did you mean 'which' instead of 'whch'?", 1),
    ("plants in kitchn", "no room or room type 'kitchn'", "did you mean kitchen", 11),
    ("where is plant-99", "no object 'plant-99'", "did you mean plant-9", 10),
    ("where is the plant", "there are 12 plants; name one", "", 14),
    ("what is in O(3)", r"O\(3\) is not a room", "", 12),
    ("what is in R(99)", r"no node R\(99\)", "", 12),
])
def test_unknown_words(index, text, message, hint, column):
    with pytest.raises(UnknownWordError, match=message) as caught:
        ask(index, text)
    assert hint in caught.value.hint
    assert caught.value.column == column


def test_syntax_errors_pass_through(index):
    with pytest.raises(CommandSyntaxError):
        ask(index, "wher is plant-3")


def test_a_pluggable_classifier_changes_the_answers(office):
    class AllHallways:
        def classify(self, scene, room):
            return Classification(room, "hallway", Source.RULES, ("everything is a hallway",))

    result = ask(SceneIndex(office, AllHallways()), "plants in hallways")
    assert len(result.objects) == len(_scan(office, "plant"))


def test_describe(index, office):
    d = describe(index)
    assert d.layers == {"objects": office.count(Layer.OBJECTS), "places":
                        office.count(Layer.PLACES), "rooms": 18, "buildings": 1}
    assert d.objects_by_class["plant"] == 12
    assert d.mesh_faces == len(office.mesh.faces)
    assert {r.type for r in d.rooms} == set(TYPES)


def _b45_by_spark(path, cls, room_type):
    """The b45 answer from spark-dsg itself: labelspaces and parent links, nothing of ours.

    Some b45 objects hang from two places; such an object is in the lowest-numbered room above it.
    """
    graph = spark_dsg.DynamicSceneGraph.load(str(path))
    objects = graph.get_labelspace(2, 0).labels_to_names
    rooms = graph.get_labelspace(4, 0).labels_to_names
    found = set()
    for node in graph.get_layer(2).nodes:
        if objects.get(node.attributes.semantic_label) != cls:
            continue
        frontier, above = set(node.parents()), set()
        while frontier:
            above |= frontier
            frontier = {p for n in frontier for p in graph.get_node(n).parents()} - above
        in_rooms = sorted(n for n in above if graph.get_node(n).layer.layer == 4)
        if in_rooms and rooms.get(graph.get_node(in_rooms[0]).attributes.semantic_label) == (
                room_type):
            found.add(node.id.value)
    return found


@pytest.mark.parametrize("cls, room_type", [("seating", "hallway"), ("seating", "lounge"),
                                            ("trash", "hallway"), ("storage", "lounge")])
def test_b45_answers_match_spark_dsg(corpus, cls, room_type):
    path = corpus / "dsg" / B45
    index = SceneIndex(load_scene_graph(path))
    expected = _b45_by_spark(path, cls, room_type)
    assert expected
    assert {f.id for f in ask(index, f"{cls} in the {room_type}s").objects} == expected


def test_unlabelled_corpus_rooms_still_answer(corpus):
    path = corpus / "dsg" / "hydra_gnn_x8F5xyUWy9e_0_gt_partial_dsg_1447.json"
    index = SceneIndex(load_scene_graph(path))
    scene = index.scene
    expected = {o for o in scene.nodes if scene.nodes[o].layer is Layer.OBJECTS
                and _room(scene, o) == make_symbol("R", 1)}
    assert {f.id for f in ask(index, "what is in R(1)").objects} == expected
    assert ask(index, "how many label-3 are there").value == len(
        [o for o in scene.layer(Layer.OBJECTS) if o.label == 3])


def test_a_scene_without_rooms_says_so(corpus, tmp_path):
    import json

    data = json.loads((corpus / "dsg" / "spark_dsg_apartment_dsg.json").read_text())
    data["nodes"] = [n for n in data["nodes"] if n["layer"] in (2, 3)]
    keep = {n["id"] for n in data["nodes"]}
    data["edges"] = [e for e in data["edges"] if e["source"] in keep and e["target"] in keep]
    path = tmp_path / "no-rooms.json"
    path.write_text(json.dumps(data))
    index = SceneIndex(load_scene_graph(path))
    with pytest.raises(UnknownWordError, match="no rooms: no queries by room"):
        ask(index, "label-5 in kitchens")
    assert ask(index, "how many label-5").value == 3


def test_where_is_a_room_answers_with_its_building(index):
    assert answer_sentence(ask(index, "where is R(5)?")).startswith(
        "hallway-south (R(5)) is in office (B(0))")


def test_objects_near_an_object_are_those_within_the_default_distance(index):
    from grammar.command import NEAR_DISTANCE

    near = ask(index, "objects near plant-7?")
    explicit = ask(index, f"objects within {NEAR_DISTANCE} m of plant-7?")
    assert near.objects == explicit.objects


def test_a_long_unknown_word_is_quoted_once_and_cut(index):
    from engine.scene.query import _QUOTED

    with pytest.raises(UnknownWordError) as caught:
        ask(index, "x" * 10_000)
    text = str(caught.value)
    assert text.count("x" * _QUOTED) == 1 and "x" * (_QUOTED + 1) not in text
    assert len(text) < 400

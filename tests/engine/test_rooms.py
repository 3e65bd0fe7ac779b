"""engine.scene.rooms: labels first, the decision tree for the rest, explanations, pluggability."""

from __future__ import annotations

import pytest

from engine.scene import worlds
from engine.scene.dsg import Layer, load_scene_graph
from engine.scene.rooms import (Classification, Classifier, DecisionTree, LabelClassifier, Leaf,
                          RulesError, Source, classify_rooms, read_rules, room_features)
from engine.scene.worlds import builder

B45 = "omniplanner_b45_clip_final_connected_rooms_and_labelspace.json"


@pytest.fixture(scope="module")
def office():
    plan = builder.read_floor_plan(worlds.floor_plan_path("office"))
    return builder.build(plan.coarser(floor_cell=1.0, wall_cell=1.0))


@pytest.fixture(scope="module")
def tree() -> DecisionTree:
    return read_rules(worlds.rules_path("office"))


def test_the_tree_alone_recovers_every_office_label(office, tree):
    for room in office.layer(Layer.ROOMS):
        result = tree.classify(office, room.id)
        assert result.source is Source.RULES
        assert result.type == room.label_name, room.name


def test_explanations_name_the_evidence(office, tree):
    by_name = {r.name: r.id for r in office.layer(Layer.ROOMS)}
    assert tree.classify(office, by_name["kitchen"]).explain() == "R(8) is a kitchen: fridge, sink"
    assert tree.classify(office, by_name["conference-room"]).explain() == (
        "R(7) is a conference room: table, 8 chairs")
    hallway = tree.classify(office, by_name["hallway-east"]).explain()
    assert hallway.startswith("R(11) is a hallway: long and narrow (")
    assert hallway.endswith("1 object")


def test_shape_features_of_a_hallway(office):
    south = next(r.id for r in office.layer(Layer.ROOMS) if r.name == "hallway-south")
    features = room_features(office, south)
    assert features.length == pytest.approx(40.0, abs=0.5)
    assert features.aspect > 10
    assert features.counts["plant"] == 3


def test_labels_win_over_the_tree(office):
    everything_is_a_shed = DecisionTree(Leaf("shed"))
    result = classify_rooms(office, LabelClassifier(everything_is_a_shed))
    assert {c.source for c in result.values()} == {Source.LABEL}
    assert result[office.layer(Layer.ROOMS)[0].id].explain() == (
        "R(0) is an office: labelled office in the file")


def test_another_classifier_plugs_in(office):
    class Everything:
        def classify(self, scene, room):
            return Classification(room, "storage", Source.RULES, ("it is all storage",))

    assert isinstance(Everything(), Classifier)
    result = classify_rooms(office, Everything())
    assert {c.type for c in result.values()} == {"storage"}


def test_b45_keeps_its_labels(corpus):
    scene = load_scene_graph(corpus / "dsg" / B45)
    types = {scene.nodes[r].name: c.type for r, c in classify_rooms(scene).items()}
    assert types == {"R1": "lounge", "R2": "hallway", "R3": "hallway", "R4": "hallway",
                     "R5": "hallway"}


def test_unlabelled_rooms_fall_back_to_the_tree(corpus):
    scene = load_scene_graph(corpus / "dsg" / "spark_dsg_apartment_dsg.json")
    (result,) = classify_rooms(scene).values()
    assert result.source is Source.RULES
    assert result.explain() == "R(0) is a room: nothing else fits"


@pytest.mark.parametrize("text, message", [
    ("tree: {if: {has_any: [toilet]}, then: {type: bathroom}}", r"tree: missing 'else'"),
    ("tree: {if: {colour: red}, then: {type: a}, else: {type: b}}", r"unknown condition colour"),
    ("tree: {if: {min_aspect: long}, then: {type: a}, else: {type: b}}", r"tree\.if: "),
    ("rules: []", r"missing 'tree'"),
    ("tree: [", r"not valid YAML"),
])
def test_bad_rules_files(tmp_path, text, message):
    path = tmp_path / "rooms.yaml"
    path.write_text(text)
    with pytest.raises(RulesError, match=message):
        read_rules(path)


def test_the_tree_finds_the_b45_hallways_from_their_shape(corpus, tree):
    scene = load_scene_graph(corpus / "dsg" / B45)
    for room in scene.layer(Layer.ROOMS):
        result = tree.classify(scene, room.id)
        assert (result.type == "hallway") == (room.label_name == "hallway"), result.explain()

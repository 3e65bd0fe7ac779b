"""engine.scene.dsg: NodeSymbols, the corpus of real Hydra files, round trips, bad files."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import spark_dsg
from hypothesis import given, strategies as st

from engine.scene.dsg import (Capability, Layer, Mesh, SceneGraphError, load_scene_graph,
                              parse_symbol, save_scene_graph, to_spark)
from engine.scene.ids import make_symbol, symbol
from engine.scene.worlds import builder, floor_plan_path

LOADABLE = [
    "hydra_gnn_x8F5xyUWy9e_0_gt_partial_dsg_1447.json",
    "hydra_gnn_x8F5xyUWy9e_0_gt_partial_dsg_600.json",
    "omniplanner_b45_clip_final_connected_rooms_and_labelspace.json",
    "spark_dsg_apartment_dsg.json",
]
APARTMENT = "spark_dsg_apartment_dsg.json"


@pytest.fixture(scope="module")
def small_office():
    plan = builder.read_floor_plan(floor_plan_path("office"))
    return builder.build(plan.coarser(floor_cell=1.0, wall_cell=1.0))


def test_thesis_location_id():
    assert symbol(8070450532247991688) == "p(62856)"
    assert parse_symbol("p(62856)") == 8070450532247991688
    assert make_symbol("p", 62856) == spark_dsg.NodeSymbol("p", 62856).value


@given(st.sampled_from("OpRBPa"), st.integers(0, 2**56 - 1))
def test_symbols_agree_with_spark_dsg(category, index):
    value = make_symbol(category, index)
    assert value == spark_dsg.NodeSymbol(category, index).value
    assert symbol(value) == str(spark_dsg.NodeSymbol(value))
    assert parse_symbol(symbol(value)) == value


def test_parse_symbol_rejects_other_text():
    with pytest.raises(SceneGraphError, match="not a node id"):
        parse_symbol("plant-3")


def _spark_counts(path: Path) -> dict[str, int]:
    """What spark-dsg itself reports: objects are layer 2 partition 0; places every partition."""
    graph = spark_dsg.DynamicSceneGraph.load(str(path))
    counts = {"OBJECTS": 0, "PLACES": 0, "ROOMS": 0, "BUILDINGS": 0}
    names = {2: "OBJECTS", 3: "PLACES", 4: "ROOMS", 5: "BUILDINGS"}
    for layer in list(graph.layers) + list(graph.layer_partitions):
        if layer.id in names and not (layer.id == 2 and layer.partition != 0):
            counts[names[layer.id]] += layer.num_nodes()
    counts["faces"] = graph.mesh.num_faces() if graph.has_mesh() else 0
    return counts


@pytest.mark.parametrize("name", LOADABLE)
def test_corpus_loads_with_spark_dsg_counts(corpus, name, capfd):
    path = corpus / "dsg" / name
    expected = _spark_counts(path)
    capfd.readouterr()
    scene = load_scene_graph(path)
    assert capfd.readouterr().out == ""   # spark-dsg's warnings become notes, not output
    for layer in Layer:
        assert scene.count(layer) == expected[layer.name], layer
    assert (0 if scene.mesh is None else len(scene.mesh.faces)) == expected["faces"]
    assert Capability.OBSTACLES in scene.missing_capabilities   # no corpus file has a mesh


def test_legacy_encoding_is_noted(corpus):
    scene = load_scene_graph(corpus / "dsg" / APARTMENT)
    assert any("outdated encoding" in note for note in scene.notes)
    assert scene.limitations[0].missing == "mesh"
    assert {Capability.OBSTACLES, Capability.LABELLED_ROOM_TYPES, Capability.CLASS_NAMES} <= set(
        scene.missing_capabilities)


def test_b45_labels_and_missing_building(corpus):
    scene = load_scene_graph(corpus / "dsg" / LOADABLE[2])
    assert {r.label_name for r in scene.layer(Layer.ROOMS)} == {"lounge", "hallway"}
    assert scene.missing_capabilities == (Capability.OBSTACLES, Capability.BUILDINGS)
    assert any("attached to no place or room" in note for note in scene.notes)
    assert {p.partition for p in scene.layer(Layer.PLACES)} == {1}


def test_igx_apartment_gives_a_clear_error(corpus):
    with pytest.raises(SceneGraphError, match=r"O\(23\) is attached to p\(8928\), but the file "
                                              r"has no node p\(8928\)"):
        load_scene_graph(corpus / "dsg" / "spark_dsg_apartment_igx_dsg.json")


@pytest.mark.parametrize("name", LOADABLE)
@pytest.mark.parametrize("suffix", [".json", ".sparkdsg"])
def test_corpus_round_trip(corpus, tmp_path, name, suffix):
    scene = load_scene_graph(corpus / "dsg" / name)
    again = load_scene_graph(save_scene_graph(scene, tmp_path / f"copy{suffix}"))
    assert again.same_as(scene)


@pytest.mark.parametrize("suffix", [".json", ".sparkdsg"])
def test_office_round_trip(small_office, tmp_path, suffix):
    path = save_scene_graph(small_office, tmp_path / f"office{suffix}")
    first = load_scene_graph(path)
    second = load_scene_graph(save_scene_graph(first, tmp_path / f"again{suffix}"))
    assert second.same_as(first)
    # built -> file: the same graph, up to the float32 spark-dsg keeps for boxes and the mesh
    assert first.nodes.keys() == small_office.nodes.keys()
    for node_id, built in small_office.nodes.items():
        read = first.nodes[node_id]
        assert (read.layer, read.partition, read.name, read.label, read.label_name) == (
            built.layer, built.partition, built.name, built.label, built.label_name)
        assert np.allclose(read.position, built.position, atol=1e-5)
        assert (read.box is None) == (built.box is None)
        if read.box is not None:
            assert np.allclose(read.box.min + read.box.max, built.box.min + built.box.max,
                               atol=1e-5)
    assert set(first.containment.edges) == set(small_office.containment.edges)
    assert {frozenset(e) for e in first.adjacency.edges} == {
        frozenset(e) for e in small_office.adjacency.edges}
    assert np.array_equal(first.mesh.faces, small_office.mesh.faces)
    assert np.allclose(first.mesh.vertices, small_office.mesh.vertices, atol=1e-5)
    assert first.labelspaces == small_office.labelspaces


def test_save_without_mesh(small_office, tmp_path):
    scene = load_scene_graph(save_scene_graph(small_office, tmp_path / "bare.json",
                                              include_mesh=False))
    assert scene.mesh is None
    assert scene.missing_capabilities == (Capability.OBSTACLES,)
    assert scene.nodes.keys() == small_office.nodes.keys()


def test_save_refuses_to_overwrite_its_input(small_office, tmp_path):
    path = save_scene_graph(small_office, tmp_path / "office.sparkdsg")
    scene = load_scene_graph(path)
    with pytest.raises(SceneGraphError, match="refusing to overwrite"):
        save_scene_graph(scene, path)


def _apartment_json(corpus) -> dict:
    return json.loads((corpus / "dsg" / APARTMENT).read_text())


def test_truncated_json(corpus, tmp_path):
    path = tmp_path / "cut.json"
    path.write_text((corpus / "dsg" / APARTMENT).read_text()[:5000])
    with pytest.raises(SceneGraphError, match="not valid JSON.*truncated"):
        load_scene_graph(path)


def test_truncated_multiline_json(corpus, tmp_path):
    path = tmp_path / "cut.json"
    text = json.dumps(_apartment_json(corpus), indent=1)
    path.write_text(text[: len(text) // 2])
    with pytest.raises(SceneGraphError, match=r"not valid JSON at line \d+.*truncated"):
        load_scene_graph(path)


def test_broken_json_in_the_middle(corpus, tmp_path):
    path = tmp_path / "broken.json"
    text = (corpus / "dsg" / APARTMENT).read_text()
    path.write_text(text[:300] + "}}}" + text[300:])
    with pytest.raises(SceneGraphError, match="not valid JSON") as caught:
        load_scene_graph(path)
    assert "truncated" not in str(caught.value)


def test_missing_nodes_entry(corpus, tmp_path):
    data = _apartment_json(corpus)
    del data["nodes"]
    path = tmp_path / "no-nodes.json"
    path.write_text(json.dumps(data))
    with pytest.raises(SceneGraphError, match="no 'nodes' entry"):
        load_scene_graph(path)


def test_missing_objects_layer(corpus, tmp_path):
    data = _apartment_json(corpus)
    objects = {n["id"] for n in data["nodes"] if n["layer"] == 2}
    data["nodes"] = [n for n in data["nodes"] if n["id"] not in objects]
    data["edges"] = [e for e in data["edges"]
                     if e["source"] not in objects and e["target"] not in objects]
    path = tmp_path / "no-objects.json"
    path.write_text(json.dumps(data))
    with pytest.raises(SceneGraphError, match=r"objects layer \(2\) is missing or empty"):
        load_scene_graph(path)


def test_object_whose_parent_is_missing(corpus, tmp_path):
    data = _apartment_json(corpus)
    obj = next(n["id"] for n in data["nodes"] if n["layer"] == 2)
    parent = next(e["target"] if e["source"] == obj else e["source"] for e in data["edges"]
                  if obj in (e["source"], e["target"]))
    data["nodes"] = [n for n in data["nodes"] if n["id"] != parent]
    data["edges"] = [e for e in data["edges"]
                     if parent not in (e["source"], e["target"]) or obj in (e["source"],
                                                                            e["target"])]
    path = tmp_path / "orphan.json"
    path.write_text(json.dumps(data))
    with pytest.raises(SceneGraphError, match=rf"{re.escape(symbol(obj))} is attached to "
                                              rf"{re.escape(symbol(parent))}.*no node"):
        load_scene_graph(path)


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_scene_graph(tmp_path / "nothing.json")


def test_file_without_places_loads_and_says_so(corpus, tmp_path):
    data = _apartment_json(corpus)
    places = {n["id"] for n in data["nodes"] if n["layer"] == 3}
    data["nodes"] = [n for n in data["nodes"] if n["id"] not in places]
    data["edges"] = [e for e in data["edges"]
                     if e["source"] not in places and e["target"] not in places]
    path = tmp_path / "no-places.json"
    path.write_text(json.dumps(data))
    scene = load_scene_graph(path)
    assert Capability.PLACE_LOCATIONS in scene.missing_capabilities
    assert Capability.PATHS in scene.missing_capabilities
    assert scene.room_of(scene.layer(Layer.OBJECTS)[0].id) is None


def test_mesh_checks_its_arrays():
    with pytest.raises(SceneGraphError, match="N x 3"):
        Mesh(np.zeros((3, 2)), np.zeros((1, 3), dtype=int), np.zeros((3, 3)))
    with pytest.raises(SceneGraphError, match="vertices that do not exist"):
        Mesh(np.zeros((3, 3)), np.array([[0, 1, 3]]), np.zeros((3, 3)))



def test_a_spark_dsg_file_must_be_named_as_one(tmp_path):
    from engine.scene.dsg import SceneGraphError, save_scene_graph
    from engine.scene import worlds
    from engine.scene.worlds import builder

    scene = builder.build(builder.read_floor_plan(worlds.floor_plan_path("office")).coarser(
        floor_cell=2.0, wall_cell=2.0))
    with pytest.raises(SceneGraphError, match="ends in .json or .sparkdsg"):
        save_scene_graph(scene, tmp_path / "domain.rmpl")
    assert not (tmp_path / "domain.rmpl").exists()


def test_a_mesh_file_reads_back_its_mesh_and_only_its_keys(tmp_path):
    from engine.scene.dsg import MeshFile

    mesh = Mesh(np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0.5]]), np.array([[0, 1, 2]]),
                np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, 1]]))
    stored = MeshFile.write(mesh, tmp_path / "m.mesh.npz", "key 1")
    assert stored.check() and stored.read() == mesh
    with np.load(stored.path, allow_pickle=False) as plain:   # plain arrays, no object array
        assert np.array_equal(plain["faces"], mesh.faces)
        assert all(plain[n].dtype != object for n in plain.files)
    with pytest.raises(SceneGraphError, match="another key's entry"):
        MeshFile(stored.path, "key 2").read()
    assert not MeshFile(tmp_path / "none.mesh.npz", "key 1").check()


def test_an_object_node_among_the_agents_is_no_agent_and_no_crash(small_office, tmp_path):
    # Found by the fuzz test: a node of an object's kind in a partition of the objects layer
    # (where Hydra keeps the agents' poses) has no timestamp; reading it was an internal error.
    graph = to_spark(small_office)
    stray = spark_dsg.ObjectNodeAttributes()
    stray.position = np.array([1.0, 2.0, 0.0])
    graph.add_node(Layer.OBJECTS, spark_dsg.NodeSymbol("a", 7).value, stray, 1)
    path = tmp_path / "stray.json"
    graph.save(str(path), False)
    scene = load_scene_graph(path)
    assert scene.agents == {}
    assert len(scene.layer(Layer.OBJECTS)) == len(small_office.layer(Layer.OBJECTS))

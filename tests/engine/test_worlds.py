"""engine.scene.worlds: the office floor plan, its mesh, places and objects, determinism, the cache."""

from __future__ import annotations

import os
import shutil
import time
from collections import Counter

import networkx as nx
import numpy as np
import pytest
import shapely
import spark_dsg

from engine.scene import dsg, worlds
from engine.scene.dsg import (Capability, Layer, Mesh, MeshFile, SceneGraphError,
                              save_scene_graph)
from engine.scene.worlds import builder

ROBOT_HEIGHT = 1.0   # algorithm 3 of the thesis keeps faces with a vertex z in [0.05, H]


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    with pytest.MonkeyPatch.context() as patch:
        folder = tmp_path_factory.mktemp("cache")
        patch.setenv("GROUNDPLAN_CACHE", str(folder))
        yield folder


@pytest.fixture(scope="module")
def office(cache):
    """The full office (600k+ faces), built once for this module into a temporary cache."""
    return worlds.load_world("office")


@pytest.fixture(scope="module")
def plan():
    return builder.read_floor_plan(worlds.floor_plan_path("office"))


def _room_of_object(scene, obj):
    """Independent of SceneGraph.room_of: climb parent edges of the containment graph."""
    node = obj
    while scene.nodes[node].layer is not Layer.ROOMS:
        (node,) = scene.containment.predecessors(node)
    return node


@pytest.mark.slow
def test_mesh_size_and_obstacle_filter(office):
    faces = office.mesh.faces
    assert len(faces) >= 600_000
    z = office.mesh.vertices[:, 2][faces]
    kept = ((z >= 0.05) & (z <= ROBOT_HEIGHT)).any(axis=1).sum()
    assert 20_000 <= kept <= 40_000


def test_layers_and_building(office):
    assert office.count(Layer.BUILDINGS) == 1
    assert office.count(Layer.ROOMS) == 18
    assert office.count(Layer.PLACES) > 1000
    assert office.limitations == ()
    (building,) = office.layer(Layer.BUILDINGS)
    assert building.box.dimensions[:2] == (40.0, 30.0)
    assert all(office.parent(r.id) == building.id for r in office.layer(Layer.ROOMS))


def test_rooms_of_every_kind(office):
    types = Counter(r.label_name for r in office.layer(Layer.ROOMS))
    assert types["hallway"] >= 2 and types["office"] >= 5
    for kind in ("conference room", "kitchen", "bathroom", "lobby"):
        assert types[kind] >= 1


def test_six_plants_in_hallways_and_more_elsewhere(office):
    plants = [o.id for o in office.layer(Layer.OBJECTS) if o.label_name == "plant"]
    in_hallways = [p for p in plants
                   if office.nodes[_room_of_object(office, p)].label_name == "hallway"]
    assert len(in_hallways) == 6
    assert len(plants) > 6


def test_classes_and_realistic_sizes(office):
    classes = Counter(o.label_name for o in office.layer(Layer.OBJECTS))
    for cls in ("desk", "chair", "trashcan", "painting", "fridge", "sink", "toilet", "couch",
                "plant"):
        assert classes[cls] >= 1, cls
    for obj in office.layer(Layer.OBJECTS):
        w, d, h = obj.box.dimensions
        assert 0.03 <= min(w, d) and max(w, d) <= 4.5 and 0.3 <= h <= 2.0, obj.name
        assert np.allclose(obj.position, obj.box.center)
    assert office.labelspaces[(2, 0)][0] == sorted(classes)[0]


def test_places_form_one_connected_free_space(office, plan):
    places = [p.id for p in office.layer(Layer.PLACES)]
    graph = office.adjacency.subgraph(places)
    assert nx.is_connected(graph)
    walls = builder.wall_outline(plan)
    segments = shapely.linestrings([[office.nodes[a].position[:2], office.nodes[b].position[:2]]
                                    for a, b in graph.edges])
    assert not shapely.intersects(segments, walls).any()
    for item_room in office.layer(Layer.ROOMS):
        assert any(office.nodes[c].layer is Layer.PLACES for c in office.children(item_room.id))


def test_objects_hang_from_a_place_beside_them_or_the_nearest_of_their_room(office):
    clearance = builder.read_floor_plan(worlds.floor_plan_path("office")).place_clearance
    for obj in office.layer(Layer.OBJECTS):
        place = office.place_of(obj.id)
        assert place is not None
        room = office.parent(place)
        assert office.room_of(obj.id) == room
        here = np.asarray(office.nodes[place].position[:2])
        footprint = shapely.box(obj.box.min[0], obj.box.min[1], obj.box.max[0], obj.box.max[1])
        gap = footprint.distance(shapely.Point(here))
        if gap == pytest.approx(clearance + 0.25, abs=1e-4):
            continue   # its standing place
        mine = [c for c in office.children(room) if office.nodes[c].layer is Layer.PLACES]
        gaps = [np.hypot(*np.subtract(office.nodes[p].position[:2], obj.position[:2]))
                for p in mine]
        assert np.isclose(min(gaps), np.hypot(*np.subtract(here, obj.position[:2])))


def test_every_plant_and_trashcan_hangs_from_a_place_within_reach_clear_of_furniture(office):
    clearance = builder.read_floor_plan(worlds.floor_plan_path("office")).place_clearance
    for obj in office.layer(Layer.OBJECTS):
        if obj.label_name not in ("plant", "trashcan"):
            continue
        here = shapely.Point(office.nodes[office.place_of(obj.id)].position[:2])
        footprint = shapely.box(obj.box.min[0], obj.box.min[1], obj.box.max[0], obj.box.max[1])
        # Within the default interest-region delta of 1 m, clear of every piece of furniture.
        assert clearance - 1e-4 <= footprint.distance(here) <= 1.0
        for other in office.layer(Layer.OBJECTS):
            if other.box.min[2] < 1.0:
                box = shapely.box(other.box.min[0], other.box.min[1], other.box.max[0],
                                  other.box.max[1])
                assert box.distance(here) >= clearance - 1e-6


def test_build_is_deterministic(plan):
    coarse = plan.coarser(floor_cell=1.0, wall_cell=1.0)
    first, second = builder.build(coarse), builder.build(coarse)
    assert first.same_as(second)


def test_the_cached_world_reads_its_mesh_only_when_asked(office):
    again = worlds.load_world("office")
    assert isinstance(again.stored_mesh, MeshFile)
    assert again.has_mesh and Capability.OBSTACLES not in again.missing_capabilities
    assert again.limitations == office.limitations
    assert isinstance(again.stored_mesh, MeshFile)          # nothing above read it
    built = builder.build(builder.read_floor_plan(worlds.floor_plan_path("office")))
    assert again.mesh == built.mesh
    assert not isinstance(again.stored_mesh, MeshFile)


def test_a_damaged_mesh_file_names_itself(tmp_path):
    broken = tmp_path / "broken.mesh.npz"
    broken.write_bytes(b"not a zip")
    with pytest.raises(SceneGraphError, match="broken.mesh.npz: the mesh cannot be read"):
        MeshFile(broken, "key").read()


@pytest.fixture()
def coarse_world(tmp_path, monkeypatch):
    """The office on a coarse grid (built in a second), in a cache folder of its own; returns
    the world as a cold build gives it, apart from the cache."""
    plan = tmp_path / "floorplan.yaml"
    plan.write_text(worlds.floor_plan_path("office").read_text()
                    .replace("floor_cell: 0.09", "floor_cell: 1.0")
                    .replace("wall_cell: 0.33", "wall_cell: 1.0"))
    monkeypatch.setattr(worlds, "floor_plan_path", lambda name: plan)
    monkeypatch.setenv("GROUNDPLAN_CACHE", str(tmp_path / "cache"))
    built = builder.build(builder.read_floor_plan(plan))
    # As the cache keeps it: the graph through spark-dsg, the mesh apart.
    return dsg.from_spark(dsg.to_spark(built.with_mesh(None))).with_mesh(built.mesh)


def _cache_notes(scene) -> list[str]:
    return [n for n in scene.notes if n.startswith("cache:")]


class _Payload:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return os.mkdir, (str(self.marker),)


def _damaged(path, kind, marker):
    import pickle

    data = path.read_bytes()
    return {"truncated": data[:len(data) // 2],
            "random bytes": np.random.default_rng(19).bytes(len(data)),
            "empty": b"",
            "a pickle planted": pickle.dumps([_Payload(marker)])}[kind]


@pytest.mark.parametrize("which", ["mesh", "graph"])
@pytest.mark.parametrize("kind", ["truncated", "random bytes", "empty", "a pickle planted"])
def test_a_damaged_world_entry_is_rebuilt_with_one_line(coarse_world, tmp_path, kind, which):
    first = worlds.load_world("office")
    assert _cache_notes(first) == []
    graph = worlds.cache_path("office")
    entry = graph.with_suffix(".mesh.npz") if which == "mesh" else graph
    marker = tmp_path / "ran"
    entry.write_bytes(_damaged(entry, kind, marker))
    again = worlds.load_world("office")
    assert not marker.exists()
    (note,) = _cache_notes(again)
    assert note.startswith("cache: ") and note.endswith(": rebuilt")
    assert again.same_as(coarse_world) and again.mesh == coarse_world.mesh
    kept = worlds.load_world("office")   # the entry was replaced by a good one
    assert _cache_notes(kept) == [] and kept.mesh == coarse_world.mesh


def test_another_keys_mesh_beside_the_graph_is_rebuilt_with_one_line(coarse_world):
    worlds.load_world("office")
    mesh_path = worlds.cache_path("office").with_suffix(".mesh.npz")
    small = Mesh(np.zeros((3, 3)), np.array([[0, 1, 2]]), np.zeros((3, 3)))
    MeshFile.write(small, mesh_path, "another world's key")
    again = worlds.load_world("office")
    assert _cache_notes(again) == [f"cache: {mesh_path.name} was damaged (it holds another "
                                   f"key's entry): rebuilt"]
    assert again.mesh == coarse_world.mesh


def test_a_mesh_whose_arrays_were_changed_is_refused_and_built_again(coarse_world):
    worlds.load_world("office")
    mesh_path = worlds.cache_path("office").with_suffix(".mesh.npz")
    with np.load(mesh_path, allow_pickle=False) as stored:
        arrays = {n: stored[n] for n in stored.files}
    arrays["vertices"] = arrays["vertices"] + 0.5   # the header (and its digest) kept
    with open(mesh_path, "wb") as stream:
        np.savez(stream, **arrays)
    damaged = worlds.load_world("office")
    with pytest.raises(SceneGraphError, match="does not match its digest.*builds it again"):
        damaged.mesh
    assert not mesh_path.exists()
    assert worlds.load_world("office").mesh == coarse_world.mesh


def test_an_unwritable_cache_folder_builds_the_world_and_says_so(coarse_world, tmp_path,
                                                                  monkeypatch):
    blocker = tmp_path / "blocker"
    blocker.write_text("a file where the cache folder should be")
    monkeypatch.setenv("GROUNDPLAN_CACHE", str(blocker / "cache"))
    scene = worlds.load_world("office")
    (note,) = _cache_notes(scene)
    assert note.startswith(f"cache: cannot write in {blocker}") and note.endswith("not kept")
    assert scene.same_as(coarse_world) and scene.mesh == coarse_world.mesh
    assert worlds.labels_path(scene) == worlds.WORLDS / "office" / "labels.yaml"
    assert _cache_notes(worlds.load_world("office")) == [note]   # each load, on its scene


def test_cache_is_reused_and_rebuilt_when_the_plan_changes(office, cache, tmp_path, monkeypatch):
    entry = worlds.cache_path("office")
    assert entry.is_file() and entry.parent == cache
    stamp = entry.stat().st_mtime_ns
    again = worlds.load_world("office")
    assert entry.stat().st_mtime_ns == stamp
    assert again.same_as(office)
    changed = tmp_path / "floorplan.yaml"
    shutil.copy(worlds.floor_plan_path("office"), changed)
    changed.write_text(changed.read_text().replace("wall_cell: 0.33", "wall_cell: 0.9"))
    monkeypatch.setattr(worlds, "floor_plan_path", lambda name: changed)
    assert worlds.cache_path("office") != entry
    rebuilt = worlds.load_world("office")
    assert len(rebuilt.mesh.faces) < len(office.mesh.faces)
    assert entry.exists()   # another install may still use it: kept for a day
    old = time.time() - 2 * 24 * 3600
    os.utime(entry, (old, old))
    worlds.cache_path("office").unlink()
    worlds.load_world("office")
    assert not entry.exists()   # a day after its last build, the stale entry is removed


def test_default_cache_location(monkeypatch, tmp_path):
    monkeypatch.delenv("GROUNDPLAN_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert worlds.cache_dir() == tmp_path / "groundplan"


def test_export_is_read_back_by_spark_dsg(office, tmp_path):
    path = save_scene_graph(office, tmp_path / "office.sparkdsg")
    graph = spark_dsg.DynamicSceneGraph.load(str(path))
    assert graph.get_layer(2).num_nodes() == office.count(Layer.OBJECTS)
    assert graph.get_layer(3).num_nodes() == office.count(Layer.PLACES)
    assert graph.mesh.num_faces() == len(office.mesh.faces)
    assert graph.get_labelspace(4, 0).labels_to_names == dict(office.labelspaces[(4, 0)])


def test_unknown_world_suggests_a_name():
    with pytest.raises(SceneGraphError, match="did you mean office"):
        worlds.open_scene("ofice")


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace("rect: [0.0, 0.0, 8.0, 7.0]", "rect: [0.0, 0.0, 8.0]"),
     r"rooms\[0\]\.rect: expected a list of 4 numbers"),
    (lambda t: t.replace("at: 4.0, width: 1.2}", "at: 9.0, width: 1.2}", 1),
     r"doors\[0\]: office-1 and hallway-south share no wall"),
    (lambda t: t.replace("{rooms: [office-1, hallway-south]", "{rooms: [office-1, hallway]"),
     r"doors\[0\]: no room named 'hallway'"),
    (lambda t: t.replace("furnish: office}", "furnish: offices}", 1),
     r"no furniture set 'offices'"),
    (lambda t: t.replace("at: [1.5, 3.5], size: [0.8, 1.6, 0.75]", "at: [0.1, 3.5], size: "
                         "[0.8, 1.6, 0.75]"), r"the desk does not fit in office-1"),
    (lambda t: t + "\n  - {oops: [\n", r"not valid YAML"),
])
def test_floor_plan_errors_name_the_entry(tmp_path, edit, message):
    path = tmp_path / "floorplan.yaml"
    path.write_text(edit(worlds.floor_plan_path("office").read_text()))
    with pytest.raises(builder.WorldError, match=message):
        builder.read_floor_plan(path)


def test_the_cache_key_is_the_same_in_every_process():
    """A key that changed per process (it once held a function's address) never hits the cache."""
    import subprocess
    import sys

    code = "from engine.scene import worlds; print(worlds.world_key('office'))"
    keys = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           check=True).stdout for _ in range(2)}
    assert len(keys) == 1 and keys.pop().strip() == worlds.world_key("office")

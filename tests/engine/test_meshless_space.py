"""A scene graph without a mesh: the free space is what its places show free, and paths stay in it.

Hydra's 3D places carry their distance to the nearest obstacle: the disc of that radius around
each is free. The planned path of a synthetic L-shaped corridor (no mesh, no walls) must keep the
robot's disc inside the union of those discs, computed here with shapely from the places alone.
Building 45 (the corpus) has 2D places without a distance: its free space is the places graph
widened by PLACE_GRAPH_CLEARANCE, and its paths stay within that of the graph.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
import shapely

from engine.grounding.space import PLACE_GRAPH_CLEARANCE, configuration_space
from engine.mission import MissionSetup, run_mission
from engine.motion.vehicles import load_vehicles
from engine.scene import worlds
from engine.scene.dsg import Box, Layer, Node, SceneGraph
from engine.scene.query import SceneIndex
from engine.stage import Stage
from grammar.command import parse_mission
from grammar.parse import parse_file

DOMAIN = (parse_file(worlds.domain_path()),)
(ROBOT,) = load_vehicles(worlds.vehicles_path())
SESSIONS = Path(__file__).parents[2] / "sessions"

# An L-shaped corridor from the robot's start (2.5, 15) east to x = 10, then north to y = 20;
# each place sees 0.8 m free around it. A plant stands just past the corridor's end.
_ALONG = [(x, 15.0) for x in np.arange(2.5, 10.01, 0.5)] + \
         [(10.0, y) for y in np.arange(15.5, 20.01, 0.5)]
DISTANCE = 0.8


def _corridor() -> SceneGraph:
    room, plant = 4_000, 2_000
    nodes = {room: Node(room, Layer.ROOMS, 0, "hall", 1, "hallway", (6.0, 17.0, 0.0))}
    containment, adjacency = nx.DiGraph(), nx.Graph()
    places = []
    for k, (x, y) in enumerate(_ALONG):
        pid = 3_000 + k
        nodes[pid] = Node(pid, Layer.PLACES, 0, f"p{k}", None, None, (float(x), float(y), 0.8),
                          None, DISTANCE)
        containment.add_edge(room, pid)
        if places:
            adjacency.add_edge(places[-1], pid, weight=0.5)
        places.append(pid)
    nodes[plant] = Node(plant, Layer.OBJECTS, 0, "plant-1", 7, "plant", (10.0, 21.0, 0.3),
                        Box((9.85, 20.85, 0.0), (10.15, 21.15, 0.6)))
    containment.add_edge(places[-1], plant)
    containment.add_nodes_from(nodes)
    adjacency.add_nodes_from(nodes)
    return SceneGraph(nodes, containment, adjacency, None,
                      {(int(Layer.OBJECTS), 0): {7: "plant"}, (int(Layer.ROOMS), 0): {1: "hallway"}})


def _discs() -> shapely.Geometry:
    """The union of the places' free discs, drawn finely (64 chords a quarter circle)."""
    return shapely.union_all([shapely.Point(x, y).buffer(DISTANCE, quad_segs=64)
                              for x, y in _ALONG])


def test_the_free_space_of_a_meshless_scene_is_what_its_places_show_free():
    scene = _corridor()
    assert all(n.distance == DISTANCE for n in scene.layer(Layer.PLACES))
    space = configuration_space(scene, ROBOT)
    shown = _discs()
    # Every free point's robot disc lies inside the discs (to the 2.2 mm of an 8-chord arc).
    assert space.free.buffer(ROBOT.radius - 3e-3).difference(shown).area < 1e-6
    # And the free space is most of what the discs leave the robot's centre.
    assert space.free.area > 0.97 * shown.buffer(-ROBOT.radius).area
    assert "places show free" in space.note


def test_the_planned_path_of_a_meshless_scene_stays_inside_the_place_discs(tmp_path):
    scene = _corridor()
    command = parse_mission('["robot","move-and-water","plant","hallway",(0,3600)]')
    run = run_mission(MissionSetup(command, DOMAIN, SceneIndex(scene), (ROBOT,), tmp_path),
                      Stage.TRAJECTORY)
    assert run.trajectory is not None and run.trajectory.trajectory is not None, run.to_json()
    path = run.trajectory.trajectory.positions[:, :2]
    shown = _discs()
    bodies = shapely.buffer(shapely.points(path), ROBOT.radius - 3e-3)
    assert shapely.within(bodies, shown).all()
    # The straight way from the start to the plant cuts the corner, outside every disc.
    assert not shapely.LineString([ROBOT.start, (10.0, 20.0)]).within(shown)
    assert np.linalg.norm(path[-1] - [10.0, 20.0]) < 1.5


def test_a_spark_file_keeps_the_places_distances(tmp_path):
    from engine.scene.dsg import load_scene_graph, save_scene_graph

    path = save_scene_graph(_corridor(), tmp_path / "corridor.json")
    again = load_scene_graph(path)
    assert [n.distance for n in again.layer(Layer.PLACES)] == pytest.approx(
        [DISTANCE] * len(_ALONG))


@pytest.fixture(scope="module")
def building45() -> Path:
    if not os.environ.get("GROUNDPLAN_CORPUS"):
        pytest.skip("GROUNDPLAN_CORPUS is unset: the building 45 scene graph is not here")
    return (Path(os.environ["GROUNDPLAN_CORPUS"]) / "dsg"
            / "omniplanner_b45_clip_final_connected_rooms_and_labelspace.json")


def _place_graph_from_the_file(path: Path) -> shapely.Geometry:
    """Building 45's places and the edges between them, read with json (not spark-dsg)."""
    data = json.loads(path.read_text())
    places = {n["id"]: n["attributes"]["position"][:2] for n in data["nodes"] if n["layer"] == 3}
    lines = [shapely.LineString([places[e["source"]], places[e["target"]]])
             for e in data["edges"] if e["source"] in places and e["target"] in places]
    return shapely.union_all(lines + [shapely.Point(p) for p in places.values()])


def test_building45_paths_stay_on_its_places_graph(building45, tmp_path):
    from engine.scene.dsg import load_scene_graph

    scene = load_scene_graph(building45)
    assert all(n.distance is None for n in scene.layer(Layer.PLACES))   # 2D places: none
    (robot,) = load_vehicles(SESSIONS / "building45-vehicles.yaml")
    # trash-4 stands 2.3 m from the places graph: within 3 m, somewhere stands near it.
    command = parse_mission('["robot","move-and-empty","trashcan","hallway",(0,3600)]')
    run = run_mission(MissionSetup(command, DOMAIN, SceneIndex(scene), (robot,), tmp_path,
                                   delta=3.0), Stage.TRAJECTORY)
    assert run.trajectory is not None and run.trajectory.trajectory is not None, run.to_json()
    path = run.trajectory.trajectory.positions[:, :2]
    graph = _place_graph_from_the_file(building45)
    far = shapely.distance(graph, shapely.points(path))
    assert far.max() <= PLACE_GRAPH_CLEARANCE + 1e-6, far.max()


def test_a_vehicle_wider_than_every_place_disc_fits_nowhere():
    import dataclasses

    from engine.grounding.space import VehicleFitsNowhereError

    wide = dataclasses.replace(ROBOT, name="wide", radius=1.0)
    with pytest.raises(VehicleFitsNowhereError) as raised:
        configuration_space(_corridor(), wide)
    # The discs reach 0.8 m from the corridor's line (a little more where it turns): nothing
    # of 1 m fits, and the widest that does is found in the discs, not in the box-less room.
    assert 0.75 <= raised.value.widest < 1.0

"""The regions stage: safe regions on the model, in the YAML and on the map; unsafe targets."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import shapely
import yaml
from shapely.geometry import Polygon

from grammar.command import parse_mission
from grammar.parse import parse_file
from grammar.symbols import MISSION_EXAMPLE
from engine.scene import worlds
from engine.mission import MissionSetup, run_mission
from engine.stage import Stage
from engine.motion.vehicles import load_vehicles

DOMAIN = (parse_file(worlds.domain_path()),)
(ROBOT,) = load_vehicles(worlds.vehicles_path())
COMMAND = parse_mission(MISSION_EXAMPLE)


@pytest.fixture(scope="module")
def regions_run(coarse_office_index, tmp_path_factory):
    out = tmp_path_factory.mktemp("regions")
    return run_mission(MissionSetup(COMMAND, DOMAIN, coarse_office_index, (ROBOT,), out),
                       Stage.REGIONS)


def test_every_safe_region_is_free_of_the_undilated_obstacles(regions_run):
    model = regions_run.model
    assert regions_run.feasible and model.safe_regions
    obstacles = shapely.union_all(np.array(model.obstacles, dtype=object))
    for region in model.safe_regions:
        polygon = Polygon(region.vertices)
        assert polygon.is_valid and polygon.area > 0
        # Free of the obstacles grown by (almost) the robot's radius, so of the obstacles too.
        assert polygon.intersection(obstacles).area < 1e-6
        assert polygon.intersection(obstacles.buffer(ROBOT.radius * 0.99)).area < 1e-6
        # A and b are the same polygon as the vertices.
        assert (region.vertices @ region.A.T <= region.b + 1e-6).all()


def test_every_target_meets_a_safe_region_and_the_graph_joins_them(regions_run):
    model = regions_run.model
    union = shapely.union_all(np.array([r.polygon for r in model.safe_regions], dtype=object))
    for region in model.interest_regions:
        assert union.intersection(region.polygon).area > 0
    graph = model.region_graph
    assert graph.number_of_nodes() == len(model.safe_regions)
    for i, j in graph.edges:
        overlap = model.safe_regions[i].polygon.intersection(model.safe_regions[j].polygon)
        assert overlap.area > 0


def test_the_regions_are_written_into_the_model_file_and_drawn(regions_run):
    from matplotlib.image import imread

    data = yaml.safe_load(regions_run.files["executive-model.yaml"].read_text())
    written = data["safe_regions"]
    assert len(written) == len(regions_run.model.safe_regions)
    for entry, region in zip(written, regions_run.model.safe_regions):
        A, b = np.array(entry["A"]), np.array(entry["b"])
        assert A.shape == (len(b), 2)
        assert (np.array(entry["vertices"]) @ A.T <= b + 1e-3).all()
        # The file rounds each vertex to a millimetre: the area moves by at most the perimeter
        # times that (a strip through a centimetre-wide gap moves by more than 0.1 % of it).
        assert abs(Polygon(entry["vertices"]).area - region.area) <= \
            region.polygon.length * 1e-3
    assert len(data["region_edges"]) == regions_run.model.region_graph.number_of_edges()
    pixels = imread(regions_run.files["map.png"])[..., :3]
    # The regions' translucent blue over white: light blue pixels.
    light_blue = ((pixels[..., 2] > 0.8) & (pixels[..., 0] < 0.85) & (pixels[..., 0] > 0.6))
    assert light_blue.sum() > 5000
    assert regions_run.to_json()["safe_regions"] == len(written)


def test_a_target_no_safe_region_meets_makes_the_mission_infeasible(regions_run,
                                                                    coarse_office_index,
                                                                    tmp_path, monkeypatch):
    import engine.motion.iris

    # Only the regions around the start: the targets elsewhere have nowhere safe to stand.
    start = np.array(regions_run.model.start)
    near = tuple(r for r in regions_run.model.safe_regions
                 if r.polygon.distance(shapely.Point(start)) < 1e-9)
    assert near
    covered = engine.motion.iris.RegionCover(near, 0.1, 1.0, 0.0, regions_run.cover.bounds)
    monkeypatch.setattr(engine.motion.iris, "cached_cover", lambda *args, **kwargs: covered)
    run = run_mission(MissionSetup(COMMAND, DOMAIN, coarse_office_index, (ROBOT,), tmp_path),
                      Stage.EXECUTION)
    assert not run.feasible and run.execution is None
    union = shapely.union_all(np.array([r.polygon for r in near], dtype=object))
    expected = {r.name for r in run.model.interest_regions
                if union.intersection(r.polygon).area < 1e-4}
    assert expected and {t.name for t in run.unsafe_targets} == expected
    assert {t["name"] for t in run.to_json()["unsafe_targets"]} == expected


def test_a_mission_to_the_model_does_not_load_the_regions_stack(tmp_path):
    import subprocess

    code = ("import sys\n"
            "from grammar.command import parse_mission\n"
            "from grammar.parse import parse_file\n"
            "from grammar.symbols import MISSION_EXAMPLE\n"
            "from engine.scene import worlds\n"
            "from engine.scene.query import SceneIndex\n"
            "from engine.scene.worlds import builder\n"
            "from engine.mission import MissionSetup, run_mission\n"
            "from engine.stage import Stage\n"
            "from engine.motion.vehicles import load_vehicles\n"
            "plan = builder.read_floor_plan(worlds.floor_plan_path('office'))\n"
            "scene = builder.build(plan.coarser(floor_cell=1.0, wall_cell=1.0))\n"
            "command = parse_mission(MISSION_EXAMPLE)\n"
            f"run_mission(MissionSetup(command, (parse_file(worlds.domain_path()),), "
            f"SceneIndex(scene), tuple(load_vehicles(worlds.vehicles_path())), "
            f"__import__('pathlib').Path({str(tmp_path)!r})), Stage.MODEL)\n"
            "print('cvxpy' in sys.modules, 'engine.motion.iris' in sys.modules)\n")
    shown = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           check=True).stdout.split()
    assert shown == ["False", "False"]


def test_the_region_graph_reaches_every_room_the_robot_can_drive_into(regions_run,
                                                                       coarse_office):
    """Independently of the cover: shapely says which rooms the start's free space enters; the
    regions joined to the start's region must cover most of each (doorways included)."""
    import networkx as nx

    from engine.scene.dsg import Layer

    model = regions_run.model
    space = model.configuration_spaces[ROBOT.name]
    home = space.components[space.component_of(model.start)]
    (first,) = [r.id for r in model.safe_regions[:1]]
    assert model.safe_regions[0].contains(np.asarray(model.start)).all()
    joined = nx.node_connected_component(model.region_graph, first)
    union = shapely.union_all([model.safe_regions[i].polygon for i in joined])
    rooms = 0
    for room in coarse_office.layer(Layer.ROOMS):
        rect = shapely.box(room.box.min[0], room.box.min[1], room.box.max[0], room.box.max[1])
        drivable = home.intersection(rect).area
        if drivable < 1.0:
            continue
        rooms += 1
        assert union.intersection(rect).area > 0.6 * drivable, room.name
    assert rooms == 18   # the office's 18 rooms, every one with a door the robot fits through


@pytest.fixture(scope="module")
def office_regions():
    from engine.grounding.space import configuration_space
    from engine.mission import safe_regions

    scene = worlds.load_world("office")
    space = configuration_space(scene, ROBOT)
    return scene, space, safe_regions(scene, space, ROBOT.start)


def test_every_target_the_free_space_reaches_is_reached_through_the_region_graph(office_regions):
    """For every object of every class in the office: when the free space (shapely's connected
    part holding the start) meets its standing area, the region graph joins a region holding the
    start to a region meeting that area (issue 18: the lobby painting's pocket joined nothing)."""
    import networkx as nx

    from engine.grounding.space import region_of
    from engine.scene.dsg import Layer

    scene, space, found = office_regions
    start = shapely.Point(ROBOT.start)
    home = space.component_of(ROBOT.start)
    regions = found.cover.regions
    holding = [r.id for r in regions if r.polygon.covers(start)]
    assert holding
    joined = set().union(*(nx.node_connected_component(found.graph, i) for i in holding))
    checked = 0
    for node in scene.layer(Layer.OBJECTS):
        if node.box is None:
            continue
        standing = region_of(space, scene, node.name, node.id, 1.0, home).polygon
        if standing.is_empty or not space.components[home].intersects(standing):
            continue
        checked += 1
        meeting = {r.id for r in regions if r.polygon.intersection(standing).area >= 1e-4}
        assert meeting & joined, node.name
    assert checked > 50


def test_no_safe_region_lies_inside_another(office_regions):
    regions = office_regions[2].cover.regions
    assert [r.id for r in regions] == list(range(len(regions)))
    tree = shapely.STRtree([r.polygon for r in regions])
    # The first region, grown from the start, stays whatever holds it.
    for region in regions[1:]:
        inside = [j for j in tree.query(region.polygon.buffer(-1e-6), predicate="within").tolist()
                  if j != region.id]
        assert not inside, (region.id, inside)


def test_the_lobby_painting_mission_runs_to_execution(tmp_path):
    from engine.scene.query import SceneIndex

    command = parse_mission('["robot","move-and-inspect","painting","lobby",(0,3600)]')
    run = run_mission(MissionSetup(command, DOMAIN, SceneIndex(worlds.load_world("office")),
                                   (ROBOT,), tmp_path), Stage.EXECUTION)
    assert run.feasible, run.to_json()
    assert run.execution is not None
    assert run.to_json()["execution"]["status"] == "succeeded"


def _free_space_from_the_mesh(scene, vehicle) -> Polygon:
    """The part of the free space holding the vehicle's start, recomputed from the mesh as a user
    would, without the code under test: the faces with a vertex between 0.05 m above the floor
    (the lowest vertex: the built office's floor is flat) and the vehicle's height, each
    projected triangle's outline (a vertical face projects to a segment) grown by the radius,
    the building's box less that."""
    from engine.scene.dsg import Layer

    vertices, faces = scene.mesh.vertices, scene.mesh.faces
    floor = float(vertices[:, 2].min())
    heights = vertices[faces][:, :, 2]
    touching = ((heights >= floor + 0.05) & (heights <= floor + vehicle.height)).any(axis=1)
    triangles = vertices[faces[touching]][:, :, :2]
    segments = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    # A finely tessellated wall repeats its edges: each segment once (to a micrometre).
    keys = np.round(segments.reshape(-1, 4) * 1e6).astype(np.int64)
    backwards = (keys[:, 0] > keys[:, 2]) | ((keys[:, 0] == keys[:, 2]) & (keys[:, 1] > keys[:, 3]))
    keys[backwards] = keys[backwards][:, [2, 3, 0, 1]]
    _, first = np.unique(keys, axis=0, return_index=True)
    grown = shapely.union_all(shapely.buffer(shapely.linestrings(segments[first]), vehicle.radius,
                                             quad_segs=16))
    solid = shapely.polygons(np.concatenate([triangles, triangles[:, :1]], axis=1))
    grown = shapely.union_all(np.concatenate([[grown], solid[shapely.area(solid) > 0]]))
    (building,) = scene.layer(Layer.BUILDINGS)
    free = shapely.box(building.box.min[0], building.box.min[1], building.box.max[0],
                       building.box.max[1]).difference(grown)
    start = shapely.Point(vehicle.start)
    (home,) = [p for p in getattr(free, "geoms", [free]) if p.covers(start)]
    return home


def test_the_cover_fraction_is_the_share_of_the_free_space_a_user_measures(office_regions):
    """Issue 18: the cover said 95.45 % of a free space 14 m2 (2 %) smaller than the mesh's.
    The reported fraction and area are those of the free space recomputed from the mesh."""
    scene, _, found = office_regions
    home = _free_space_from_the_mesh(scene, ROBOT)
    union = shapely.union_all([r.polygon for r in found.cover.regions])
    measured = home.intersection(union).area / home.area
    assert abs(found.cover.reachable_area - home.area) <= 1e-3 * home.area
    assert abs(found.cover.covered_fraction - measured) <= 1e-3
    assert found.cover.covered_fraction >= 0.95

"""Algorithm 3: obstacles from the mesh or boxes, interest regions, the model's warnings."""

from __future__ import annotations

import pytest
import shapely

from engine.scene.query import SceneIndex
from engine.grounding.model import build_model
from engine.grounding.ground import ground_mission
from engine.grounding.verify import verify
from office_case import DOMAIN, ROBOT, mission


@pytest.fixture(scope="module")
def index(coarse_office_index) -> SceneIndex:
    return coarse_office_index


def test_interest_regions_contain_their_objects_and_obstacles_come_from_the_mesh(index):
    verified = verify(mission(), DOMAIN)
    problem = ground_mission(verified, index, DOMAIN, ROBOT)
    model = build_model(verified, index, (ROBOT,), problem, delta=1.0)
    assert model.obstacle_source == "mesh" and model.obstacles
    assert 0 < model.filtered_faces < model.mesh_faces == len(index.scene.mesh.faces)
    for region, target in zip(model.interest_regions, problem.targets):
        box = index.scene.nodes[target.id].box
        assert region.box.contains(shapely.box(box.min[0], box.min[1], box.max[0], box.max[1]))
        assert region.object_id == target.id and region.standing_area > 0
    x0, y0, x1, y1 = model.bounds
    assert x0 < 0 and y0 < 0 and x1 > 40 and y1 > 30
    walls = shapely.union_all(model.obstacles)
    assert walls.intersects(shapely.LineString([(4, 0.5), (4, 6.5)])) is False
    assert walls.intersects(shapely.LineString([(7.5, 3), (8.5, 3)]))  # office-1 | office-2


def test_without_a_mesh_obstacles_come_from_boxes_with_a_warning(index):
    import dataclasses

    from engine.scene.dsg import Layer

    # Its places say how far the nearest obstacle is (as Hydra's 3D places do): 1 m round each,
    # so that the free space is their discs' union (a places graph with none takes minutes to
    # ground here: see test_meshless_space for that rule).
    scene = index.scene.with_mesh(None)
    places = {n.id for n in scene.layer(Layer.PLACES)}
    bare = SceneIndex(dataclasses.replace(scene, nodes={
        i: dataclasses.replace(n, distance=1.0) if i in places else n
        for i, n in scene.nodes.items()}))
    verified = verify(mission(), DOMAIN)
    problem = ground_mission(verified, bare, DOMAIN, ROBOT)
    model = build_model(verified, bare, (ROBOT,), problem)
    assert model.obstacle_source == "bounding boxes" and model.obstacles
    assert model.mesh_faces == 0
    assert any("no mesh" in w and "walls are missing" in w for w in model.warnings)


def test_a_region_with_no_room_to_stand_makes_its_target_unreachable(index):
    verified = verify(mission(), DOMAIN)
    problem = ground_mission(verified, index, DOMAIN, ROBOT, delta=0.1)
    assert not problem.targets and len(problem.unreachable) == 6
    assert all("no free space within 0.1 m" in u.cause for u in problem.unreachable)
    model = build_model(verified, index, (ROBOT,), problem, delta=0.1)
    assert len(model.interest_regions) == 6
    assert all(r.standing_area == 0 for r in model.interest_regions)
    assert not any("no free space" in w for w in model.warnings)   # said once, as the cause


def test_a_model_made_by_hand_is_written_and_drawn(tmp_path):
    from engine.grounding.model import ExecutiveModel, model_to_data
    from engine.mapfigure import write_map

    wall = shapely.box(-1, -0.1, 1, 0.1)
    model = ExecutiveModel((ROBOT,), (wall,), "bounding boxes", (), (0.0, -2.0),
                           (-5.0, -5.0, 5.0, 5.0), 0, 0, 0.5)
    assert model_to_data(model)["obstacles"][0]["exterior"]
    assert write_map(model, tmp_path / "map.png").read_bytes()[:4] == b"\x89PNG"

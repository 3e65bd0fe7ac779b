"""The mission pipeline on the corpus' real scene graphs, as far as each allows."""

from __future__ import annotations

from pathlib import Path

import pytest
import shapely

import office_case
from engine.scene.dsg import SceneGraphError
from engine.session import Session
from engine.grounding.verify import NoTargetsError

B45 = "omniplanner_b45_clip_final_connected_rooms_and_labelspace.json"


def _b45_vehicles(corpus: Path, folder: Path) -> Path:
    """The office's robot, starting at b45's first place (the file has no agent layer)."""
    import yaml

    from engine.scene import worlds
    from engine.scene.dsg import Layer, load_scene_graph

    scene = load_scene_graph(corpus / "dsg" / B45)
    first = min(scene.layer(Layer.PLACES), key=lambda n: n.id)
    data = yaml.safe_load(worlds.vehicles_path().read_text())
    data["vehicles"]["robot1"]["start"] = [round(v, 3) for v in first.position[:2]]
    path = folder / "vehicles.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_b45_trash_in_hallways_runs_to_a_model_built_from_boxes(corpus: Path, tmp_path):
    vehicles = _b45_vehicles(corpus, tmp_path)
    run = Session().mission(office_case.mission("trashcan", action="move-and-empty"),
                            world=corpus / "dsg" / B45, vehicles=vehicles, out=tmp_path / "run")
    # The file says "trash"; the domain's class is trashcan: the synonym joins them. trash-4
    # stands below z = 0: the obstacle filter is measured from b45's floor, not from zero.
    names = sorted(t.scene_name for t in run.problem.targets) + sorted(
        index_name for index_name in (u.name for u in run.problem.unreachable))
    assert names == ["trash-1", "trash-2", "trash-3", "trash-4"]
    assert run.model.obstacle_source == "bounding boxes"
    assert any("no mesh" in w for w in run.model.warnings)
    space = run.model.configuration_spaces["robot1"]
    assert space.floor < -0.5 and "bounding boxes" in space.floor_source
    scene = run.model.problem and Session().scene(corpus / "dsg" / B45).scene
    from engine.scene.dsg import Layer

    objects = [n for n in scene.layer(Layer.OBJECTS) if n.box is not None]
    as_floor = [n.name for n in objects if n.box.max[2] - space.floor < 0.05]
    assert as_floor == []   # measured from z = 0, 16 were: a bicycle, a seat, trash-4 ...
    covered = shapely.union_all(space.obstacles)
    for name in ("bicycle-1", "trash-4"):
        node = next(n for n in objects if n.name == name)
        assert covered.contains(shapely.Point(node.position[:2])), name
    assert len(run.model.rooms) == 5   # outlines from the places: the file has no walls
    assert (tmp_path / "run" / "map.png").exists()


def test_b45_with_the_office_start_is_an_error_naming_the_nearest_free_point(corpus: Path,
                                                                             tmp_path):
    from engine.grounding.ground import GroundingError

    with pytest.raises(GroundingError, match=r"start \(2\.5, 15\).*off the map.*nearest free"):
        Session().mission(office_case.mission("trashcan", action="move-and-empty"),
                          world=corpus / "dsg" / B45, out=tmp_path)


@pytest.mark.parametrize("name", ["hydra_gnn_x8F5xyUWy9e_0_gt_partial_dsg_1447.json",
                                  "spark_dsg_apartment_dsg.json"])
def test_graphs_whose_classes_are_label_numbers_say_so(corpus: Path, tmp_path, name):
    with pytest.raises(NoTargetsError, match="no plant in this scene") as caught:
        Session().mission(office_case.mission(room="any"),
                          world=corpus / "dsg" / name, out=tmp_path)
    assert "its classes: label-" in caught.value.hint


def test_the_unreadable_graph_is_a_clear_error(corpus: Path, tmp_path):
    with pytest.raises(SceneGraphError, match="no node p\\(8928\\)"):
        Session().mission(office_case.mission(room="any"),
                          world=corpus / "dsg" / "spark_dsg_apartment_igx_dsg.json",
                          out=tmp_path)


def test_the_agent_layer_gives_the_start(corpus: Path):
    from engine.scene.dsg import load_scene_graph
    from engine.scene.ids import symbol

    scene = load_scene_graph(corpus / "dsg" / "spark_dsg_apartment_dsg.json")
    assert {symbol(n): tuple(round(v, 3) for v in p) for n, p in scene.agents.items()} == {
        "a(101)": (-11.143, -6.245, 2.461)}


def test_a_mission_starts_where_the_scene_graph_agent_is(corpus: Path, tmp_path):
    from engine.grounding.ground import ground_mission
    from engine.grounding.verify import verify
    from engine.planning.domain import build_domain
    from engine.scene.query import SceneIndex
    from engine.motion.vehicles import load_vehicles
    from engine.scene import worlds
    from engine.scene.dsg import load_scene_graph
    from grammar.command import parse_mission
    from grammar.parse import parse_file
    import dataclasses

    scene = load_scene_graph(corpus / "dsg" / "spark_dsg_apartment_dsg.json")
    # The apartment's objects are label numbers: call label-5 a plant to have targets.
    relabelled = dataclasses.replace(scene, nodes={
        i: dataclasses.replace(n, label_name="plant") if n.label_name is None
        and n.name.startswith("label-5") else n for i, n in scene.nodes.items()})
    index = SceneIndex(relabelled)
    domain = build_domain([parse_file(worlds.domain_path())])
    verified = verify(parse_mission('["robot", "move-and-water", "plant", "any", (0,3600)]'),
                      domain)
    (robot,) = load_vehicles(worlds.vehicles_path())
    problem = ground_mission(verified, index, domain, robot)
    assert problem.start_source == "the scene graph's agent a(101)"
    assert problem.start == pytest.approx((-11.14291, -6.244817))

"""The mission pipeline on the corpus' real scene graphs, as far as each allows."""

from __future__ import annotations

from pathlib import Path

import pytest

from engine.dsg import SceneGraphError
from engine.session import Session
from engine.verify import NoTargetsError

B45 = "omniplanner_b45_clip_final_connected_rooms_and_labelspace.json"


def test_b45_trash_in_hallways_runs_to_a_model_built_from_boxes(corpus: Path, tmp_path):
    run = Session().mission('["robot", "move-and-empty", "trashcan", "hallway", (0,3600)]',
                            world=corpus / "dsg" / B45, out=tmp_path)
    # The file says "trash"; the domain's class is trashcan: the synonym joins them.
    assert sorted(t.scene_name for t in run.problem.targets) == [
        "trash-1", "trash-2", "trash-3", "trash-4"]
    assert run.plan.qsp is not None
    assert run.model.obstacle_source == "bounding boxes"
    assert any("no mesh" in w for w in run.model.warnings)
    assert any("is it for this scene" in w for w in run.problem.warnings)
    assert (tmp_path / "map.png").exists()


@pytest.mark.parametrize("name", ["hydra_gnn_x8F5xyUWy9e_0_gt_partial_dsg_1447.json",
                                  "spark_dsg_apartment_dsg.json"])
def test_graphs_whose_classes_are_label_numbers_say_so(corpus: Path, tmp_path, name):
    with pytest.raises(NoTargetsError, match="no plant in this scene") as caught:
        Session().mission('["robot", "move-and-water", "plant", "any", (0,3600)]',
                          world=corpus / "dsg" / name, out=tmp_path)
    assert "its classes: label-" in caught.value.hint


def test_the_unreadable_graph_is_a_clear_error(corpus: Path, tmp_path):
    with pytest.raises(SceneGraphError, match="no node p\\(8928\\)"):
        Session().mission('["robot", "move-and-water", "plant", "any", (0,3600)]',
                          world=corpus / "dsg" / "spark_dsg_apartment_igx_dsg.json",
                          out=tmp_path)


def test_the_agent_layer_gives_the_start(corpus: Path):
    from engine.dsg import load_scene_graph, symbol

    scene = load_scene_graph(corpus / "dsg" / "spark_dsg_apartment_dsg.json")
    assert {symbol(n): tuple(round(v, 3) for v in p) for n, p in scene.agents.items()} == {
        "a(101)": (-11.143, -6.245, 2.461)}


def test_a_mission_starts_where_the_scene_graph_agent_is(corpus: Path, tmp_path):
    from engine.ground import ground_mission
    from engine.verify import verify
    from engine.domain import build_domain
    from engine.query import SceneIndex
    from engine.vehicles import load_vehicles
    from engine import worlds
    from engine.dsg import load_scene_graph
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

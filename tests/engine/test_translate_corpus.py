"""The mission pipeline on the corpus' real scene graphs, as far as each allows."""

from __future__ import annotations

from pathlib import Path

import pytest

from engine.dsg import SceneGraphError
from engine.session import Session
from engine.translate import NoTargetsError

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
    assert any("is the vehicles file for this scene" in w for w in run.problem.warnings)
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

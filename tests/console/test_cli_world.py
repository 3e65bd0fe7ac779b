"""The `groundplan world` and `groundplan query` commands: tables, JSON shapes, exit codes."""

from __future__ import annotations

import io
import json

import pytest
import spark_dsg

from console.cli import EXIT_BAD_INPUT, EXIT_OK, main
from engine.scene import worlds

B45 = "omniplanner_b45_clip_final_connected_rooms_and_labelspace.json"


def run(*argv: str) -> tuple[int, str]:
    out = io.StringIO()
    code = main(list(argv), out=out)
    return code, out.getvalue()


@pytest.fixture(autouse=True)
def coarse_office(tmp_path_factory, monkeypatch):
    """The built-in office with a coarse mesh, in a temporary cache: quick to build."""
    folder = tmp_path_factory.getbasetemp() / "cli-world"
    folder.mkdir(exist_ok=True)
    plan = folder / "floorplan.yaml"
    if not plan.exists():
        text = worlds.floor_plan_path("office").read_text()
        plan.write_text(text.replace("floor_cell: 0.09", "floor_cell: 1.0")
                        .replace("wall_cell: 0.33", "wall_cell: 1.0"))
    monkeypatch.setattr(worlds, "floor_plan_path", lambda name: plan)
    monkeypatch.setenv("GROUNDPLAN_CACHE", str(folder / "cache"))


def test_world_table():
    code, out = run("world")
    assert code == EXIT_OK
    lines = out.splitlines()
    assert lines[0].startswith("office: 112 objects, ")
    assert "18 rooms, 1 building; mesh " in lines[0]
    assert any(line.split()[:3] == ["R(8)", "kitchen", "kitchen"] for line in lines)
    assert any(line.split() == ["plant", "12"] for line in lines)


def test_world_json():
    code, out = run("world", "office", "--json")
    assert code == EXIT_OK
    document = json.loads(out)
    assert set(document) == {"mesh_faces", "layers", "rooms", "objects_by_class", "limitations",
                             "notes"}
    assert set(document["layers"]) == {"objects", "places", "rooms", "buildings"}
    assert document["layers"]["rooms"] == 18
    assert document["rooms"][7] == {"id": "R(7)", "name": "conference-room",
                                    "type": "conference room"}
    assert any("the floor is at z = 0.00 m (from the mesh)" in n for n in document["notes"])
    assert any(n.endswith("office/labels.yaml") for n in document["notes"])
    assert document["objects_by_class"]["plant"] == 12
    assert document["limitations"] == []


def test_world_on_a_corpus_file_lists_what_it_cannot_do(corpus):
    code, out = run("world", str(corpus / "dsg" / "spark_dsg_apartment_dsg.json"), "--json")
    assert code == EXIT_OK
    document = json.loads(out)   # spark-dsg's own warning does not pollute the JSON
    assert document["mesh_faces"] == 0
    assert {"missing": "mesh", "removes": ["obstacles"]} in document["limitations"]


def test_world_on_an_unreadable_file(corpus, capsys):
    code, _ = run("world", str(corpus / "dsg" / "spark_dsg_apartment_igx_dsg.json"))
    assert code == EXIT_BAD_INPUT
    assert "no node p(8928)" in capsys.readouterr().err


def test_unknown_world(capsys):
    code, _ = run("world", "offic")
    assert code == EXIT_BAD_INPUT
    assert "did you mean office?" in capsys.readouterr().err


def test_export_is_read_back_by_spark_dsg(tmp_path):
    target = tmp_path / "office.json"
    code, out = run("world", "export", "office", str(target))
    assert code == EXIT_OK and out == f"wrote {target}\n"
    graph = spark_dsg.DynamicSceneGraph.load(str(target))
    assert graph.get_layer(2).num_nodes() == 112
    assert graph.get_labelspace(2, 0).labels_to_names[0] == "bookshelf"


def test_export_never_overwrites_its_input(tmp_path, capsys):
    target = tmp_path / "office.sparkdsg"
    assert run("world", "export", "office", str(target))[0] == EXIT_OK
    before = target.read_bytes()
    code, _ = run("world", "export", str(target), str(target))
    assert code == EXIT_BAD_INPUT
    assert "refusing to overwrite" in capsys.readouterr().err
    assert target.read_bytes() == before


def test_export_usage(capsys):
    assert run("world", "export", "office")[0] == EXIT_BAD_INPUT
    assert "world export NAME FILE" in capsys.readouterr().err


def test_query_table():
    code, out = run("query", "plants in hallways?")
    assert code == EXIT_OK
    lines = out.splitlines()
    assert lines[0].startswith("6 plants in the hallways: ")
    assert lines[1].split() == ["id", "name", "class", "room", "room", "type", "place",
                                "position"]
    assert len(lines) == 8


def test_query_json_keys():
    code, out = run("query", "does the conference room contain a painting?", "--json")
    assert code == EXIT_OK
    document = json.loads(out)
    assert set(document) == {"answer", "objects", "value"}
    assert document["value"] is True
    (painting,) = document["objects"]
    assert set(painting) == {"id", "name", "class", "room", "room_type", "position"}
    assert painting["class"] == "painting" and painting["room_type"] == "conference room"


def test_query_count_value():
    document = json.loads(run("query", "how many chairs are there?", "--json")[1])
    assert document["value"] == 33 and len(document["objects"]) == 33


def test_query_on_a_corpus_file(corpus):
    code, out = run("query", "which rooms contain seating?", "--world",
                    str(corpus / "dsg" / B45), "--json")
    assert code == EXIT_OK
    assert json.loads(out)["answer"].startswith("3 rooms contain a seating")


@pytest.mark.parametrize("text, message", [
    ("plants in kitchn", "did you mean kitchen"),
    ("wher is plant-3", "did you mean 'where'"),
])
def test_query_bad_words(capsys, text, message):
    code, _ = run("query", text)
    assert code == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert message in err and "^" in err


def test_world_takes_world_like_query_and_mission():
    assert run("world", "--world", "office", "--json") == run("world", "office", "--json")

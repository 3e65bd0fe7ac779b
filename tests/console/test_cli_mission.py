"""`groundplan mission`: the files it writes, its JSON, and its exit codes."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest
import shapely
import yaml

from console.cli import EXIT_BAD_INPUT, EXIT_INFEASIBLE, EXIT_OK, main
from engine.scene import worlds
from grammar.parse import parse_file
from grammar.symbols import MISSION_EXAMPLE as THESIS


@pytest.fixture(scope="module")
def office_file(coarse_office_file) -> Path:
    return coarse_office_file


def run(*argv: str) -> tuple[int, str]:
    out = io.StringIO()
    return main(list(argv), out=out), out.getvalue()


def test_the_thesis_mission_writes_every_file(office_file, tmp_path):
    code, out = run("mission", THESIS, "--world", str(office_file), "--out", str(tmp_path),
                    "--until", "model")
    assert code == EXIT_OK
    assert out.splitlines()[0] == "verified: move-and-water (robot plant) for robot and plant"
    assert "targets: 6, in the shortest order" in out and "plan: ok" in out
    written = {"initial-state.rmpl", "main.rmpl", "qsp.json", "executive-model.yaml", "map.png"}
    assert {p.name for p in tmp_path.iterdir()} == {*written, ".groundplan-run.json"}
    assert set(json.loads((tmp_path / ".groundplan-run.json").read_text())["files"]) == written
    assert parse_file(tmp_path / "main.rmpl").control_programs[0].name == "main"
    assert len(parse_file(tmp_path / "initial-state.rmpl").initial_states[0].objects) == 7
    assert json.loads((tmp_path / "qsp.json").read_text())["status"] == "ok"
    model = yaml.safe_load((tmp_path / "executive-model.yaml").read_text())
    assert set(model["vehicles"]["robot1"]) >= {"accel_bounds", "velocity_bounds",
                                                 "bounding_box", "name", "rmpl_vars"}
    assert len(model["interest_regions"]) == 6 and model["obstacles"]
    for region in model["interest_regions"]:   # each leg ends where the robot can stand
        assert any(shapely.Polygon(ring).buffer(1e-3).covers(shapely.Point(region["stand"]))
                   for ring in region["standing"])
    assert model["start"] == {"robot1": [2.5, 15.0]}
    assert (tmp_path / "map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_mission_runs_in_simulation_by_default_printing_each_event(office_file, tmp_path):
    code, out = run("mission", THESIS, "--world", str(office_file), "--out", str(tmp_path),
                    "--seed", "3", "--disturbance", "push")
    assert code == EXIT_OK
    lines = out.splitlines()
    assert lines[0].split()[:3] == ["0.00", "s", "e0"]        # plain lines: not a terminal
    assert any("replan (trajectory)" in line for line in lines)
    assert "execution succeeded: every event happened inside its window" in out
    assert {"execution.json", "executed.csv"} <= {p.name for p in tmp_path.iterdir()}
    document = json.loads((tmp_path / "execution.json").read_text())
    assert document["seed"] == 3 and document["disturbances"] == ["push"]


def test_a_bad_disturbance_exits_2(office_file, tmp_path, capsys):
    code, _ = run("mission", THESIS, "--world", str(office_file), "--out", str(tmp_path),
                  "--disturbance", "wind:3")
    assert code == EXIT_BAD_INPUT
    assert "unknown disturbance 'wind:3'" in capsys.readouterr().err


def test_mission_json_has_the_documented_keys(office_file, tmp_path):
    code, out = run("mission", THESIS, "--world", str(office_file), "--out", str(tmp_path),
                    "--json")
    assert code == EXIT_OK
    document = json.loads(out)
    assert {"status", "targets", "files", "mesh_faces", "filtered_faces", "obstacles",
            "interest_regions"} <= set(document)
    assert document["status"] == "ok" and len(document["targets"]) == 6
    assert set(document["targets"][0]) >= {"id", "name", "place"}
    assert document["filtered_faces"] < document["mesh_faces"]


def test_until_plan_stops_before_the_model(office_file, tmp_path):
    code, _ = run("mission", THESIS, "--world", str(office_file), "--out", str(tmp_path),
                  "--until", "plan")
    assert code == EXIT_OK
    assert {p.name for p in tmp_path.iterdir()} == {"initial-state.rmpl", "main.rmpl", "qsp.json",
                                                    ".groundplan-run.json"}


def test_an_impossible_deadline_exits_1_with_the_conflict_in_metres_and_seconds(office_file,
                                                                              tmp_path):
    command = THESIS.replace("(0,3600)", "(0,20)")
    code, out = run("mission", command, "--world", str(office_file), "--out", str(tmp_path))
    assert code == EXIT_INFEASIBLE
    lines = out.splitlines()
    (headline,) = [line for line in lines if line.startswith("plan: infeasible")]
    least = float(headline.split("needs at least ")[1].split(" s")[0])
    assert headline == (f"plan: infeasible: the mission needs at least {least:.2f} s and allows "
                        f"20 s (short by {least - 20:.2f} s)")
    assert sum("needs at least" in line for line in lines) == 1   # the need, once
    assert "at 2.83 m/s takes at least" in out and "start -> " in out   # then the legs
    assert f"{tmp_path / 'main.rmpl'}:" in out
    code, out = run("mission", command, "--world", str(office_file), "--out", str(tmp_path),
                    "--json")
    document = json.loads(out)
    assert code == EXIT_INFEASIBLE and document["status"] == "infeasible" and document["conflict"]
    assert document["relaxation"]["text"] and document["least_duration_s"] == least
    # The legs name the lines of main.rmpl that bound each move: the conflict's own items.
    sources = {item["source"]: item["bound"] for item in document["conflict"]}
    assert len(document["legs"]) == 6
    for leg in document["legs"]:
        assert sources[leg["source"]] == f">= {leg['at_least_s']:g}"


def test_a_mission_the_domain_cannot_do_exits_2_with_the_reason(office_file, tmp_path, capsys):
    code, _ = run("mission", THESIS.replace('"plant"', '"trashcan"'), "--world",
                  str(office_file), "--out", str(tmp_path))
    assert code == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "a trashcan cannot be watered: move-and-water takes a plant" in err and "^" in err
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("delta", ["-1", "0", "nan", "inf"])
def test_a_delta_of_zero_or_less_is_bad_input(capsys, delta):
    assert run("mission", THESIS, f"--delta={delta}")[0] == EXIT_BAD_INPUT
    assert "must be a finite number of metres, more than 0" in capsys.readouterr().err


def test_a_malformed_command_exits_2(capsys):
    assert run("mission", '["robot", "move-and-water"]')[0] == EXIT_BAD_INPUT
    assert "a mission has 5 elements, not 2" in capsys.readouterr().err


def test_an_input_is_never_overwritten(office_file, tmp_path, capsys):
    domain = tmp_path / "main.rmpl"
    domain.write_text(worlds.domain_path().read_text())
    before = domain.read_text()
    code, _ = run("mission", THESIS, "--world", str(office_file), "--domain", str(domain),
                  "--out", str(tmp_path))
    assert code == EXIT_BAD_INPUT and domain.read_text() == before
    assert "refusing to overwrite an input" in capsys.readouterr().err


def test_missions_and_queries_share_one_vocabulary(office_file, tmp_path):
    code, out = run("query", "trash in the corridor?", "--world", str(office_file))
    assert code == EXIT_OK and out.startswith("2 trash")
    code, out = run("mission", '["robot", "move-and-empty", "trash", "corridor", (0,3600)]',
                    "--world", str(office_file), "--out", str(tmp_path), "--until", "plan")
    assert code == EXIT_OK and "targets: 2" in out and "plan: ok" in out


def test_a_move_mission_drives_to_each_target(office_file, tmp_path):
    code, out = run("mission", '["robot", "move", "plant", "hallway", (0,3600)]', "--world",
                    str(office_file), "--out", str(tmp_path), "--until", "plan")
    assert code == EXIT_OK and "verified: move (robot destination)" in out
    main = (tmp_path / "main.rmpl").read_text()
    assert main.count("(move robot1 (location plant-") == 6

"""Bad input is bad input: exit 2 with a message, and under --json one JSON error object."""

from __future__ import annotations

import io
import json
import os
from pathlib import Path

import pytest
import yaml

from console.cli import EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_OK, main
from engine.scene import worlds
from grammar.symbols import MISSION_EXAMPLE as THESIS

KEYS = {"kind", "message", "file", "line", "column", "hint"}


def run(*argv: str) -> tuple[int, str]:
    out = io.StringIO()
    return main(list(argv), out=out), out.getvalue()


def error_of(out: str) -> dict:
    document = json.loads(out)
    assert set(document) == {"error"} and set(document["error"]) == KEYS
    return document["error"]


def test_a_syntax_error_under_json_carries_its_place(tmp_path):
    bad = tmp_path / "bad.rmpl"
    bad.write_text("(defclas robot () ())\n")
    code, out = run("parse", str(bad), "--json")
    error = error_of(out)
    assert code == EXIT_BAD_INPUT
    assert (error["file"], error["line"], error["column"]) == (str(bad), 1, 2)
    assert error["kind"] == "RMPLSyntaxError" and "defclass" in error["hint"]


@pytest.mark.parametrize("argv, kind", [
    (("mission", THESIS.replace('"plant"', '"trashcan"')), "ActionNotApplicableError"),
    (("mission", THESIS, "--delta", "0"), "UsageError"),
    (("mission", THESIS, "--out", ""), "UsageError"),
    (("query", "plnts in hallways?"), "UnknownWordError"),
    (("world", "nowhere"), "SceneGraphError"),
    (("plan", "/no/such/file.rmpl"), "FileNotFoundError"),
    (("network", "/no/such/file.xml"), "FileNotFoundError"),
    (("bench", "no-such-bench"), "UsageError"),
    (("world", "a", "b"), "UsageError"),
])
def test_every_subcommand_prints_one_json_error_and_exits_2(argv, kind, capsys, coarse_office_file):
    argv = tuple(str(coarse_office_file) if a == "OFFICE" else a for a in argv)
    code, out = run(*argv, "--json")
    assert code == EXIT_BAD_INPUT and out.strip()
    error = error_of(out)
    assert error["kind"] == kind and error["message"]
    assert capsys.readouterr().err   # the message on stderr too


def test_a_command_error_points_at_its_column():
    code, out = run("mission", THESIS.replace('"plant"', '"trashcan"'), "--json")
    error = error_of(out)
    assert (error["file"], error["line"]) == ("<command>", 1)
    assert THESIS.replace('"plant"', '"trashcan"')[error["column"] - 1:].startswith("\"trashcan\"")


def test_an_internal_error_under_json_is_a_json_error_with_exit_3(monkeypatch, capsys):
    from engine import session

    monkeypatch.setattr(session.Session, "describe_world",
                        lambda self, world=None: 1 / 0)
    code, out = run("world", "--json")
    assert code == EXIT_INTERNAL and error_of(out)["kind"] == "internal"
    assert "traceback written to" in capsys.readouterr().err


def _vehicles(tmp_path: Path, **changes) -> Path:
    data = yaml.safe_load(worlds.vehicles_path().read_text())
    data["vehicles"]["robot1"].update(changes)
    path = tmp_path / "vehicles.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("changes, complaint", [
    ({"velocity_bounds": [[0, 0], [0, 0]]}, "velocity_bounds needs each lower bound below"),
    ({"velocity_bounds": [[2, -2], [2, -2]]}, "velocity_bounds needs each lower bound below"),
    ({"height": 0.01}, "below the obstacle filter's floor offset"),
    ({"bounding_box": -0.45}, "bounding_box must be a positive number"),
    ({"start": [8.0, 3.0]}, "inside an obstacle"),
    ({"start": [90.0, 3.0]}, "off the map"),
])
def test_a_bad_vehicles_file_is_bad_input_not_a_crash(tmp_path, coarse_office_file, changes,
                                                      complaint, capsys):
    path = _vehicles(tmp_path, **changes)
    code, out = run("mission", THESIS, "--world", str(coarse_office_file), "--vehicles",
                    str(path), "--out", str(tmp_path / "run"), "--json")
    assert code == EXIT_BAD_INPUT
    error = error_of(out)
    assert complaint in error["message"]
    if "start" not in changes:
        assert error["file"] == str(path)


def test_each_vehicle_keeps_its_own_start(tmp_path, coarse_office_file):
    data = yaml.safe_load(worlds.vehicles_path().read_text())
    data["vehicles"]["robot2"] = dict(data["vehicles"]["robot1"], name="robot2",
                                      start=[38.5, 15.0], rmpl_vars="robot2.location")
    path = tmp_path / "vehicles.yaml"
    path.write_text(yaml.safe_dump(data))
    code, _ = run("mission", THESIS, "--world", str(coarse_office_file), "--vehicles",
                  str(path), "--out", str(tmp_path / "run"))
    assert code == EXIT_OK
    model = yaml.safe_load((tmp_path / "run" / "executive-model.yaml").read_text())
    assert model["start"] == {"robot1": [2.5, 15.0], "robot2": [38.5, 15.0]}


def test_an_output_folder_inside_the_package_is_refused(tmp_path, coarse_office_file):
    inside = Path(worlds.__file__).parent / "run-here"
    code, out = run("mission", THESIS, "--world", str(coarse_office_file), "--out", str(inside),
                    "--json")
    assert code == EXIT_BAD_INPUT and not inside.exists()
    assert "inside the installed package" in error_of(out)["message"]


def test_a_reused_folder_holds_only_the_last_runs_files_with_the_users_umask(
        tmp_path, coarse_office_file):
    folder = tmp_path / "run"
    assert run("mission", THESIS, "--world", str(coarse_office_file), "--out", str(folder))[0] \
        == EXIT_OK
    assert (folder / "map.png").exists()
    before = os.umask(0o022)
    try:
        code, _ = run("mission", THESIS, "--world", str(coarse_office_file), "--out",
                      str(folder), "--until", "plan")
    finally:
        os.umask(before)
    assert code == EXIT_OK
    assert {p.name for p in folder.iterdir()} == {"initial-state.rmpl", "main.rmpl", "qsp.json",
                                                  ".groundplan-run.json"}
    assert all(p.stat().st_mode & 0o777 == 0o644 for p in folder.iterdir())


def test_a_map_the_robot_cannot_drive_is_infeasible_not_success(tmp_path, coarse_office_file):
    path = _vehicles(tmp_path, bounding_box=0.65)   # 1.3 m across, the doors are 1.2 m
    code, out = run("mission", '["robot", "move-and-inspect", "painting", "office", (0,3600)]',
                    "--world", str(coarse_office_file), "--vehicles", str(path), "--out",
                    str(tmp_path / "run"))
    assert code == 1
    assert "infeasible: 10 of 10 targets cannot be reached by robot1" in out
    assert "robot1 needs 1.30 m" in out and not (tmp_path / "run" / "qsp.json").exists()


def test_a_labels_file_beside_a_scene_file_adds_its_words(tmp_path, coarse_office_file):
    import shutil

    world = tmp_path / "office.sparkdsg"
    shutil.copy(coarse_office_file, world)
    assert run("query", "greenery in hallways?", "--world", str(world))[0] == EXIT_BAD_INPUT
    (tmp_path / "labels.yaml").write_text("synonyms:\n  greenery: plant\n")
    code, out = run("query", "greenery in hallways?", "--world", str(world))
    assert code == EXIT_OK and out.startswith("6 plants")
    code, out = run("mission", '["robot", "move-and-water", "greenery", "hallway", (0,3600)]',
                    "--world", str(world), "--out", str(tmp_path / "run"), "--until", "plan")
    assert code == EXIT_OK and "targets: 6" in out


def test_a_broken_labels_file_is_bad_input_naming_its_line(tmp_path, coarse_office_file):
    import shutil

    world = tmp_path / "office.sparkdsg"
    shutil.copy(coarse_office_file, world)
    (tmp_path / "labels.yaml").write_text("synonyms:\n  greenery: plant\nsynonym:\n  x: y\n")
    code, out = run("query", "plants?", "--world", str(world), "--json")
    assert code == EXIT_BAD_INPUT
    error = error_of(out)
    assert error["kind"] == "LexiconError" and "labels.yaml:3: unknown key 'synonym'" in \
        error["message"]


def test_a_program_that_parses_but_cannot_be_written_back_is_bad_input(tmp_path, capsys):
    # Found by the fuzz test: an accessor spelt like a form word parses, and --emit was an
    # internal error (a bare ValueError) where it is the input's limit.
    source = tmp_path / "simple.rmpl"
    source.write_text("(define-control-program p (r) (go r (simple r)))\n")
    assert main(["parse", "--emit", str(source)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert f"{source}: error: it parses, but RMPL text cannot hold it" in err
    assert "accessor 'simple' would read back as the form word simple" in err


def test_a_file_name_holding_a_nul_is_an_error_in_the_console_not_a_crash():
    # Found by the fuzz test: a session line `load vehicles a<NUL>b` reached open().
    from console.commands import Console, OutcomeKind

    console = Console(world="office")
    for line in ("load vehicles a\0b.yaml", "source a\0b", "export a\0b", "load domain a\0b"):
        outcome = console.run(line)
        assert outcome.kind is OutcomeKind.ERROR, (line, outcome)
        assert "cannot be a file name: it holds a NUL character" in outcome.text

"""The command line itself: no abbreviated options, faces that need a terminal or a world say
so at once, and a mission's disturbances are checked with the mission."""

from __future__ import annotations

import io
import json

import pytest

import console.tui
from console.cli import EXIT_BAD_INPUT, EXIT_OK, main
from grammar.symbols import MISSION_EXAMPLE as THESIS


def run(*argv: str) -> tuple[int, str]:
    out = io.StringIO()
    return main(list(argv), out=out), out.getvalue()


@pytest.mark.parametrize("argv, option", [
    (["query", "plants in hallway?", "--js"], "--js"),
    (["world", "office", "--js"], "--js"),
    (["query", "plants in hallway?", "--wor", "office"], "--wor"),
    (["bench", "--list", "--js"], "--js"),
])
def test_an_abbreviated_option_is_an_error_not_another_option(argv, option, capsys):
    code, out = run(*argv)
    assert code == EXIT_BAD_INPUT
    assert out == ""   # and no JSON document, which an abbreviation taken for --json printed
    assert f"unrecognized arguments: {option}" in capsys.readouterr().err


def test_bench_list_json_is_a_json_list_of_the_names_bench_runs():
    code, out = run("bench", "--list", "--json")
    names = json.loads(out)
    assert code == EXIT_OK and isinstance(names, list) and "parse-sequence" in names
    assert run("bench", "--list")[1].split() == names


@pytest.mark.parametrize("world, said", [
    ("missing", "no built-in world or file named 'missing'"),
    ("ofice", "did you mean office?"),
    ("no/such/file.json", "no such scene graph file"),
])
def test_repl_on_a_world_that_is_not_there_exits_2_at_once(world, said, monkeypatch, capsys):
    monkeypatch.setattr("sys.stdin", io.StringIO(""))
    code, _ = run("repl", "--world", world)
    assert code == EXIT_BAD_INPUT
    assert said in capsys.readouterr().err


def test_repl_on_a_world_file_reads_its_commands(monkeypatch, coarse_office_file):
    monkeypatch.setattr("sys.stdin", io.StringIO("plants in hallway?\n"))
    assert run("repl", "--world", str(coarse_office_file))[0] == EXIT_OK


def test_groundplan_alone_without_a_terminal_exits_2_and_says_what_to_use(monkeypatch, capsys):
    opened = []
    monkeypatch.setattr(console.tui, "main", lambda world="office": opened.append(world) or 0)
    monkeypatch.setattr("sys.stdin", io.StringIO(""))
    assert run()[0] == EXIT_BAD_INPUT
    assert not opened
    assert ("no terminal: use `groundplan repl` or a subcommand"
            in capsys.readouterr().err)


def test_a_door_of_rooms_the_scene_lacks_is_bad_input_before_any_stage_runs(
        coarse_office_file, tmp_path, capsys):
    folder = tmp_path / "run"
    code, _ = run("mission", THESIS, "--world", str(coarse_office_file), "--out", str(folder),
                  "--disturbance", "block:lobby/hallway-sout")
    assert code == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "no room 'hallway-sout'" in err and "did you mean 'hallway-south'?" in err
    assert not folder.exists()   # found with the mission's verification, not at execution


def test_a_door_the_rooms_do_not_share_is_bad_input_before_any_stage_runs(
        coarse_office_file, tmp_path, capsys):
    folder = tmp_path / "run"
    code, _ = run("mission", THESIS, "--world", str(coarse_office_file), "--out", str(folder),
                  "--disturbance", "block:lobby/kitchen", "--until", "plan")
    assert code == EXIT_BAD_INPUT
    assert "no door joins lobby and kitchen" in capsys.readouterr().err
    assert not folder.exists()


def test_a_door_the_scene_has_is_accepted(coarse_office_file, tmp_path):
    code, _ = run("mission", THESIS, "--world", str(coarse_office_file), "--out",
                  str(tmp_path / "run"), "--disturbance", "block:lobby/hallway-south",
                  "--until", "plan")
    assert code == EXIT_OK

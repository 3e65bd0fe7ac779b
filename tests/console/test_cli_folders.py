"""`groundplan mission --out` and `export`: groundplan removes or replaces only what it wrote.

Each test reads the folder back after the command: the user's files byte for byte, groundplan's
files parsed, the manifest listing exactly what is there.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest

import engine.mission
from console.cli import EXIT_BAD_INPUT, EXIT_OK, main
from grammar.parse import parse_file
from grammar.symbols import MISSION_EXAMPLE as THESIS

MANIFEST = ".groundplan-run.json"
LATER = '["robot", "move-and-water", "plant", "hallway", (0,3000)]'


def run(*argv: str) -> tuple[int, str]:
    out = io.StringIO()
    return main(list(argv), out=out), out.getvalue()


def contents(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def listed(folder: Path) -> set[str]:
    return set(json.loads((folder / MANIFEST).read_text())["files"])


@pytest.fixture
def users_folder(tmp_path) -> Path:
    """A folder of the user's own files, under the names a run writes and others."""
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "trajectory.csv").write_text("t,x,y\n0,1,2\n")
    (folder / "executed.csv").write_text("my measurements\n")
    (folder / "execution.json").write_text('{"mine": true}\n')
    (folder / "notes.txt").write_text("field notes\n")
    return folder


def test_a_folder_groundplan_did_not_write_is_refused_naming_force(users_folder,
                                                                   coarse_office_file, capsys):
    before = contents(users_folder)
    code, _ = run("mission", THESIS, "--world", str(coarse_office_file), "--out",
                  str(users_folder), "--until", "plan")
    assert code == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "not written by groundplan" in err and "--force" in err and str(users_folder) in err
    assert contents(users_folder) == before


def test_force_writes_the_run_beside_the_users_files_and_removes_none(users_folder,
                                                                      coarse_office_file):
    before = contents(users_folder)
    code, _ = run("mission", THESIS, "--world", str(coarse_office_file), "--out",
                  str(users_folder), "--until", "plan", "--force")
    assert code == EXIT_OK
    after = contents(users_folder)
    assert {name: after[name] for name in before} == before
    assert parse_file(users_folder / "main.rmpl").control_programs[0].name == "main"
    assert listed(users_folder) == {"initial-state.rmpl", "main.rmpl", "qsp.json"}


def test_a_rerun_removes_the_earlier_runs_files_and_nothing_else(tmp_path, coarse_office_file):
    folder = tmp_path / "run"
    assert run("mission", THESIS, "--world", str(coarse_office_file), "--out", str(folder),
               "--until", "model")[0] == EXIT_OK
    assert listed(folder) == {"initial-state.rmpl", "main.rmpl", "qsp.json",
                              "executive-model.yaml", "map.png"}
    (folder / "notes.txt").write_text("the user's, beside the run\n")
    assert run("mission", LATER, "--world", str(coarse_office_file), "--out", str(folder),
               "--until", "plan")[0] == EXIT_OK
    assert set(contents(folder)) == {"initial-state.rmpl", "main.rmpl", "qsp.json", MANIFEST,
                                     "notes.txt"}
    assert listed(folder) == {"initial-state.rmpl", "main.rmpl", "qsp.json"}
    assert (folder / "notes.txt").read_text() == "the user's, beside the run\n"


def test_a_rerun_that_fails_part_way_leaves_its_own_files_not_a_mixture(tmp_path,
                                                                        coarse_office_file,
                                                                        monkeypatch):
    folder = tmp_path / "run"
    assert run("mission", THESIS, "--world", str(coarse_office_file), "--out", str(folder),
               "--until", "model")[0] == EXIT_OK

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt   # Ctrl-C while the planner works

    monkeypatch.setattr(engine.mission, "plan", interrupted)
    assert run("mission", LATER, "--world", str(coarse_office_file), "--out", str(folder))[0] \
        == 130
    assert set(contents(folder)) == {"initial-state.rmpl", "main.rmpl", MANIFEST}
    main_rmpl = (folder / "main.rmpl").read_text()
    assert ":upper-bound 3000" in main_rmpl   # the new run's, not the old one's 3600
    monkeypatch.undo()
    # The folder is still the user's run folder: the next run goes in.
    assert run("mission", THESIS, "--world", str(coarse_office_file), "--out", str(folder),
               "--until", "plan")[0] == EXIT_OK
    assert set(contents(folder)) == {"initial-state.rmpl", "main.rmpl", "qsp.json", MANIFEST}


def _replay(tmp_path: Path, lines: list[str]) -> tuple[int, str]:
    session = tmp_path / "sessions" / "export.session"
    session.parent.mkdir(parents=True, exist_ok=True)
    session.write_text("".join(f"{line}\n" for line in lines))
    return run("replay", str(session))


def test_a_replayed_export_stays_inside_the_sessions_folder(tmp_path, coarse_office_file):
    tight = THESIS.replace("(0,3600)", "(0,30)")   # infeasible: plans and writes, fast
    code, out = _replay(tmp_path, [f"> load world {coarse_office_file}", f"> {tight}",
                                   "> export ../escaped", "> export copy", "> export copy"])
    assert code == EXIT_OK
    escaped = (tmp_path / "escaped").resolve()
    assert not escaped.exists()
    assert "escaped: outside the folders this replay may use" in out
    assert out.count("wrote <here>/copy: initial-state.rmpl, main.rmpl, qsp.json\n") == 2
    assert out.count("note: these replace the earlier export there") == 1
    copy = tmp_path / "sessions" / "copy"
    assert parse_file(copy / "main.rmpl").control_programs[0].name == "main"

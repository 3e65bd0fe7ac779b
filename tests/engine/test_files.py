"""engine.files: run and export folders that say they are groundplan's, and where a target lies.

The oracle is the folder itself, listed and read back byte for byte after each call.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from engine.files import (MANIFEST, FolderError, FolderKind, TargetError, check_target,
                          open_folder, read_manifest, record_folder)

NAMES = ("main.rmpl", "qsp.json", "trajectory.csv", "execution.json")


def contents(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def test_a_users_folder_is_refused_and_left_as_it_was(tmp_path):
    (tmp_path / "trajectory.csv").write_text("t,x\n0,1\n")
    (tmp_path / "notes.txt").write_text("mine")
    before = contents(tmp_path)
    with pytest.raises(FolderError, match="not written by groundplan.*--force"):
        open_folder(tmp_path, FolderKind.RUN, NAMES)
    assert contents(tmp_path) == before


def test_force_writes_the_manifest_and_removes_nothing(tmp_path):
    (tmp_path / "trajectory.csv").write_text("t,x\n0,1\n")
    before = contents(tmp_path)
    assert open_folder(tmp_path, FolderKind.RUN, NAMES, force=True) is None
    after = contents(tmp_path)
    assert after.pop(MANIFEST) and after == before


def test_a_new_or_empty_folder_is_claimed_for_every_name(tmp_path):
    (tmp_path / "empty").mkdir()
    for folder in (tmp_path / "new", tmp_path / "empty"):
        assert open_folder(folder, FolderKind.RUN, NAMES) is None
        document = json.loads((folder / MANIFEST).read_text())
        assert document == {"kind": "run", "files": sorted(NAMES)}


def test_an_earlier_run_loses_only_the_files_its_manifest_lists(tmp_path):
    (tmp_path / "main.rmpl").write_text("old run")
    (tmp_path / "qsp.json").write_text("old run")
    (tmp_path / "notes.txt").write_text("the user's, beside the run")
    record_folder(tmp_path, FolderKind.RUN, ["main.rmpl", "qsp.json"])
    earlier = open_folder(tmp_path, FolderKind.RUN, NAMES)
    assert earlier is not None and set(earlier.files) == {"main.rmpl", "qsp.json"}
    assert set(contents(tmp_path)) == {"notes.txt", MANIFEST}
    record_folder(tmp_path, FolderKind.RUN, ["main.rmpl"])
    assert read_manifest(tmp_path).files == ("main.rmpl",)


def test_a_run_folder_with_a_file_it_did_not_write_under_an_output_name_is_refused(tmp_path):
    (tmp_path / "main.rmpl").write_text("groundplan's")
    (tmp_path / "execution.json").write_text("the user's own")
    record_folder(tmp_path, FolderKind.RUN, ["main.rmpl"])
    before = contents(tmp_path)
    with pytest.raises(FolderError, match="execution.json, which groundplan did not write"):
        open_folder(tmp_path, FolderKind.RUN, NAMES)
    assert contents(tmp_path) == before


def test_a_manifest_reaches_no_file_outside_its_folder_nor_any_name_not_written(tmp_path):
    folder, outside = tmp_path / "run", tmp_path / "precious.txt"
    folder.mkdir()
    outside.write_text("keep")
    (folder / "keep.txt").write_text("keep")
    (folder / MANIFEST).write_text(json.dumps({"kind": "run",
                                               "files": ["../precious.txt", "keep.txt"]}))
    open_folder(folder, FolderKind.RUN, NAMES)
    assert outside.read_text() == "keep" and (folder / "keep.txt").read_text() == "keep"


@pytest.mark.parametrize("text", ["not json", '{"kind": "tarball", "files": []}',
                                  '{"kind": "run", "files": "main.rmpl"}'])
def test_a_manifest_groundplan_cannot_read_makes_the_folder_a_users(tmp_path, text):
    (tmp_path / MANIFEST).write_text(text)
    (tmp_path / "main.rmpl").write_text("mine")
    assert read_manifest(tmp_path) is None
    with pytest.raises(FolderError):
        open_folder(tmp_path, FolderKind.RUN, NAMES)
    assert (tmp_path / "main.rmpl").read_text() == "mine"


def test_a_run_folder_is_not_an_export_folder_nor_the_other_way(tmp_path):
    (tmp_path / "main.rmpl").write_text("run")
    record_folder(tmp_path, FolderKind.RUN, ["main.rmpl"])
    with pytest.raises(FolderError, match="into a groundplan run folder"):
        open_folder(tmp_path, FolderKind.EXPORT, NAMES)
    assert (tmp_path / "main.rmpl").read_text() == "run"


def test_a_file_is_not_a_folder(tmp_path):
    (tmp_path / "out").write_text("a file")
    with pytest.raises(FolderError, match="is a file"):
        open_folder(tmp_path / "out", FolderKind.RUN, NAMES, force=True)


def test_a_target_is_absolute_and_says_whether_it_is_outside_the_working_folder(tmp_path):
    working = tmp_path / "a" / "b"
    working.mkdir(parents=True)
    inside = check_target("copy", working=working)
    assert inside.path == working.resolve() / "copy" and not inside.outside
    escaped = check_target("../../etc", working=working)
    assert escaped.path == (tmp_path / "etc").resolve() and escaped.outside
    assert escaped.path.is_absolute()


def test_a_target_outside_the_allowed_folders_is_refused(tmp_path):
    session = tmp_path / "sessions"
    session.mkdir()
    assert check_target("copy", working=session, within=[session]).path == session / "copy"
    for escape in ("../copy", str(tmp_path / "elsewhere"), "sub/../../copy"):
        with pytest.raises(TargetError, match="refusing to reach outside"):
            check_target(escape, working=session, within=[session])
    link = session / "link"
    link.symlink_to(tmp_path)
    with pytest.raises(TargetError):   # a link inside that points out is out
        check_target("link/copy", working=session, within=[session])

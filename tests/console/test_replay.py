"""Session transcripts: the format, the normalisation rules, --check and --update, and every
session in sessions/ replayed against the real office (built once into the user cache).
"""

from __future__ import annotations

import io
from pathlib import Path

import pytest

from console import cli, replay
from console.replay import normalise, parse_transcript, read_transcript

SESSIONS = Path(__file__).resolve().parents[2] / "sessions"


@pytest.mark.parametrize("path", sorted(SESSIONS.glob("*.session")), ids=lambda p: p.stem)
def test_every_session_replays_as_written(path):
    transcript = read_transcript(path)
    missing = transcript.missing()
    if missing:
        pytest.skip(f"{path.name} needs {', '.join(missing)} (the corpus of real files)")
    run = replay.replay(transcript, stop_at_mismatch=True)
    assert run.mismatch is None, run.diff()
    assert len(run.results) == len(transcript.steps)


def test_the_sessions_cover_what_the_issue_asks():
    texts = {p.stem: p.read_text() for p in SESSIONS.glob("*.session")}
    assert any('"plant", "hallway", (0,3600)]' in t for t in texts.values())
    assert any('"trashcan"' in t and "cannot be watered" in t for t in texts.values())
    assert any("> explain" in t and "smallest single relaxation" in t for t in texts.values())
    assert any("> (define-control-program" in t and "> mission" in t for t in texts.values())
    assert any("# requires: GROUNDPLAN_CORPUS" in t for t in texts.values())


def test_format_prompts_continuations_comments_and_preamble():
    text = ("A preamble line.\n# requires: GROUNDPLAN_CORPUS\n\n> help quit\nout 1\n\n"
            "# between\n> (defclass a ()\n...   ())\nout 2\n> quit\n")
    t = parse_transcript(text)
    assert t.requires == ("GROUNDPLAN_CORPUS",)
    assert [s.command for s in t.steps] == ["help quit", "(defclass a ()\n  ())", "quit"]
    assert [s.expected for s in t.steps] == ["out 1\n", "out 2\n", ""]
    assert [s.line for s in t.steps] == [4, 8, 11]
    assert "A preamble line." in t.preamble


@pytest.mark.parametrize("raw, clean", [
    ("\x1b[31merror\x1b[0m  \n\n\n", "error\n"),
    ("wrote /tmp/R/x: a\n", "wrote <runs>/x: a\n"),
    ("took 12.5 ms, then 3 ms\n", "took <ms>, then <ms>\n"),
    ("solved in 1.25 s\n", "solved in <s>\n"),
    ("traceback written to /tmp/groundplan-crash-1-abc.txt)\n",
     "traceback written to <crash-file>)\n"),
])
def test_normalisation_rules(raw, clean):
    assert normalise(raw, {"/tmp/R": "<runs>"}) == clean


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "t.session"
    path.write_text(text)
    return path


def test_check_passes_a_matching_transcript_and_prints_as_it_runs(tmp_path):
    path = _write(tmp_path, "> help quit\nquit — leave the console (Ctrl-D too)\n")
    out = io.StringIO()
    assert cli.main(["replay", str(path), "--check"], out=out) == 0
    assert out.getvalue() == ("> help quit\nquit — leave the console (Ctrl-D too)\n"
                              f"{path}: 1 commands, all as expected\n")


def test_check_fails_with_a_unified_diff_at_the_first_mismatch(tmp_path):
    path = _write(tmp_path, "> help quit\nsomething else\n> help step\nnever compared\n")
    out = io.StringIO()
    assert cli.main(["replay", str(path), "--check"], out=out) == 1
    text = out.getvalue()
    assert f"{path}:1: > help quit" in text
    assert "-something else\n" in text and "+quit — leave the console (Ctrl-D too)\n" in text
    assert "> help step" not in text   # it stopped at the first mismatch
    assert text.splitlines()[-1] == f"{path}: 2 commands, first difference at {path}:1"


def test_a_regex_line_matches_output_that_varies(tmp_path):
    path = _write(tmp_path, "> help quit\n/quit — .* \\(Ctrl-D too\\)/\n")
    assert cli.main(["replay", str(path), "--check"], out=io.StringIO()) == 0


def test_update_rewrites_the_expected_output_and_keeps_comments(tmp_path):
    path = _write(tmp_path, "Preamble.\n> help quit\nstale\n# keep me\n> help step\nstale\n")
    assert cli.main(["replay", str(path), "--update"], out=io.StringIO()) == 0
    text = path.read_text()
    assert text == ("Preamble.\n> help quit\nquit — leave the console (Ctrl-D too)\n"
                    "# keep me\n> help step\n"
                    "step [N] — dispatch the next N events of the execution (default 1)\n")
    assert cli.main(["replay", str(path), "--check"], out=io.StringIO()) == 0


def test_a_transcript_that_needs_an_unset_variable_is_skipped_with_its_reason(tmp_path,
                                                                              monkeypatch):
    monkeypatch.delenv("GROUNDPLAN_NOWHERE", raising=False)
    path = _write(tmp_path, "# requires: GROUNDPLAN_NOWHERE\n> help\nx\n")
    out = io.StringIO()
    assert cli.main(["replay", str(path), "--check"], out=out) == 0
    assert "skipped: GROUNDPLAN_NOWHERE is unset" in out.getvalue()


def test_relative_paths_are_read_from_the_transcript_folder(tmp_path):
    (tmp_path / "script.txt").write_text("help quit\n")
    path = _write(tmp_path, "> source script.txt\n> help quit\n"
                            "quit — leave the console (Ctrl-D too)\n")
    run = replay.replay(read_transcript(path))
    assert run.results[0].actual == "> help quit\nquit — leave the console (Ctrl-D too)\n"


def test_a_missing_file_is_bad_input(tmp_path, capsys):
    assert cli.main(["replay", str(tmp_path / "none.session")]) == cli.EXIT_BAD_INPUT


# ---------------------------------------------------------------- the sandbox (issue 19, §3)


def test_source_outside_the_session_folder_is_refused_and_prints_nothing_of_it(tmp_path):
    secret = tmp_path / "outside" / "secret.txt"
    secret.parent.mkdir()
    secret.write_text("help quit\n")     # a file of commands: source would run and echo it
    inside = tmp_path / "inside"
    inside.mkdir()
    path = _write(inside, f"> source {secret}\n> source ../outside/secret.txt\n")
    out = io.StringIO()
    assert cli.main(["replay", str(path)], out=out) == 0
    assert "help quit" not in out.getvalue() and "leave the console" not in out.getvalue()
    assert out.getvalue().count("outside the folders this replay may use") == 2
    # the folder named on the command line is allowed: the same file now runs
    out = io.StringIO()
    assert cli.main(["replay", str(path), "--allow", str(secret.parent)], out=out) == 0
    assert out.getvalue().count("quit — leave the console") == 2


def test_export_outside_the_session_folder_is_refused_and_writes_nothing(tmp_path):
    inside = tmp_path / "inside"
    inside.mkdir()
    path = _write(inside, "> export ../escaped\n")
    out = io.StringIO()
    assert cli.main(["replay", str(path)], out=out) == 0
    assert "outside the folders this replay may use" in out.getvalue()
    assert not (tmp_path / "escaped").exists()


def test_only_declared_variables_are_expanded(tmp_path, monkeypatch):
    monkeypatch.setenv("GP_SECRET_TOKEN", "hunter2-value")
    monkeypatch.setenv("GP_DECLARED", str(tmp_path))
    (tmp_path / "s.txt").write_text("help quit\n")
    path = _write(tmp_path, "# requires: GP_DECLARED\n> plants in $GP_SECRET_TOKEN?\n"
                            "> query \"${GP_SECRET_TOKEN}\"\n> source $GP_DECLARED/s.txt\n")
    out = io.StringIO()
    assert cli.main(["replay", str(path), "--update"], out=out) == 0
    for text in (out.getvalue(), path.read_text()):
        assert "hunter2-value" not in text
    assert "quit — leave the console" in path.read_text()   # the declared one was expanded


def test_a_source_cycle_is_named_at_once_with_its_chain(tmp_path):
    loop = tmp_path / "loop.txt"
    loop.write_text("source loop.txt\nsource loop.txt\n" * 3)    # 2^depth without the check
    path = _write(tmp_path, "> source loop.txt\n")
    run = replay.replay(read_transcript(path))
    text = run.results[0].actual
    assert text.count("error: source cycle") == 6      # one per line of loop.txt, no deeper
    assert ("source cycle: <here>/t.session:1 -> <here>/loop.txt:1 -> <here>/loop.txt"
            in text)


def test_update_of_a_session_that_sources_keeps_its_own_commands(tmp_path):
    (tmp_path / "script.txt").write_text("help quit\n# a comment\nhelp step\n")
    path = _write(tmp_path, "> source script.txt\n> help quit\nstale\n")
    assert cli.main(["replay", str(path), "--update"], out=io.StringIO()) == 0
    assert [s.command for s in read_transcript(path).steps] == ["source script.txt", "help quit"]
    assert cli.main(["replay", str(path), "--check"], out=io.StringIO()) == 0
    # a second update changes nothing
    before = path.read_text()
    assert cli.main(["replay", str(path), "--update"], out=io.StringIO()) == 0
    assert path.read_text() == before


@pytest.mark.parametrize("text, where, words", [
    ("> help quit\n/quit [/\n", ":2:", "invalid /regex/"),
    ("Only a preamble.\n# a comment\n", ":", "no commands"),
    ("# requires: lowercase\n> help quit\n", ":1:", "upper case"),
    ("# requires:\n> help quit\n", ":1:", "upper case"),
])
def test_a_malformed_session_is_bad_input_naming_its_line(tmp_path, capsys, text, where, words):
    path = _write(tmp_path, text)
    assert cli.main(["replay", str(path), "--check"], out=io.StringIO()) == cli.EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert f"{path}{where}" in err and words in err


def test_sessions_and_vehicles_not_in_utf8_are_bad_input_naming_the_byte(tmp_path, capsys):
    path = tmp_path / "t.session"
    path.write_bytes(b"> help quit\nok\n> help \xff\n")
    assert cli.main(["replay", str(path)], out=io.StringIO()) == cli.EXIT_BAD_INPUT
    assert f"{path}:3:8: error: byte 0xff is not UTF-8" in capsys.readouterr().err
    (tmp_path / "v.yaml").write_bytes(b"vehicles:\n  r\x80: {}\n")
    path.write_text("> load vehicles v.yaml\n")
    out = io.StringIO()
    assert cli.main(["replay", str(path)], out=out) == 0
    assert "v.yaml:2:4: byte 0x80 is not UTF-8" in out.getvalue()
    assert "internal error" not in out.getvalue()


@pytest.mark.parametrize("change, words", [
    ("    start: [2.5, 15.0]", "    start: [a, b]"),
    ("    rmpl_vars: \"robot1.location\"", "    rmpl_vars: 12"),
    ("    height: 1.0", "    height: 1e400"),
    ("    height: 1.0", "    height: " + "9" * 400),
])
def test_a_vehicles_file_with_values_of_the_wrong_kind_is_bad_input(tmp_path, change, words):
    seed = (SESSIONS.parent / "engine/scene/worlds/office/vehicles.yaml").read_text()
    assert change in seed
    (tmp_path / "v.yaml").write_text(seed.replace(change, words))
    path = _write(tmp_path, "> load vehicles v.yaml\n")
    out = io.StringIO()
    assert cli.main(["replay", str(path)], out=out) == 0
    assert out.getvalue().startswith("> load vehicles v.yaml\nerror: "), out.getvalue()
    assert "vehicle robot1" in out.getvalue()

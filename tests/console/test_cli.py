"""The `groundplan parse` and `groundplan bench` commands: output, JSON shapes and exit codes."""

from __future__ import annotations

import io
import json
import subprocess
import sys
from pathlib import Path

import pytest

from console.cli import EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_OK, main
from grammar.parse import parse

ROOT = Path(__file__).parents[2]
DOMAIN = ROOT / "engine/scene/worlds/office/domain.rmpl"
THESIS = ROOT / "tests/fixtures/thesis"


def run(*argv: str) -> tuple[int, str]:
    out = io.StringIO()
    code = main(list(argv), out=out)
    return code, out.getvalue()


def test_parse_prints_one_summary_line_per_file():
    code, out = run("parse", str(DOMAIN), str(THESIS / "corrected/listing-3.4.rmpl"),
                    str(THESIS / "corrected/listing-3.5.rmpl"))
    assert code == EXIT_OK
    assert out.splitlines() == [
        "domain.rmpl: 5 classes, 9 control programs (5 primitive), 0 initial states",
        "listing-3.4.rmpl: 0 classes, 0 control programs (0 primitive), 1 initial state",
        "listing-3.5.rmpl: 0 classes, 1 control program (0 primitive), 0 initial states, main",
    ]


def test_parse_json_is_one_document_with_the_ast_of_each_file():
    code, out = run("parse", "--json", str(DOMAIN), str(THESIS / "corrected/listing-3.4.rmpl"))
    assert code == EXIT_OK
    document = json.loads(out)
    assert [Path(d["file"]).name for d in document] == ["domain.rmpl", "listing-3.4.rmpl"]
    forms = document[0]["ast"]["forms"]
    assert [f["form"] for f in forms[:3]] == ["DefPackage", "InPackage", "DefClass"]
    objects = document[1]["ast"]["forms"][0]["objects"]
    assert objects[0]["initargs"][0]["value"] == {
        "form": "Integer", "value": 8070450532247991688,
        "span": {"file": str(THESIS / "corrected/listing-3.4.rmpl"), "line": 3, "column": 46,
                 "end_line": 3, "end_column": 65}}


def test_parse_emit_prints_canonical_text_that_parses_to_the_same_program():
    code, out = run("parse", "--emit", str(DOMAIN))
    assert code == EXIT_OK
    assert parse(out) == parse(DOMAIN.read_text())


def test_a_syntax_error_exits_2_with_the_full_message_on_stderr(capsys):
    path = THESIS / "printed/listing-3.5.rmpl"
    code, out = run("parse", str(path))
    assert code == EXIT_BAD_INPUT and out == ""
    err = capsys.readouterr().err
    assert err.startswith(f"{path}:3:15: error: (slack ...) reads as a call")
    assert "^^^^^^^^^^" in err and "hint: the slack option is written (:slack t)" in err


def test_a_missing_file_exits_2_and_names_it(capsys, tmp_path):
    missing = tmp_path / "nowhere.rmpl"
    assert run("parse", str(missing))[0] == EXIT_BAD_INPUT
    assert str(missing) in capsys.readouterr().err


def test_usage_errors_exit_2(capsys):
    assert run("parse")[0] == EXIT_BAD_INPUT
    assert run("frobnicate")[0] == EXIT_BAD_INPUT
    assert run("parse", "--json", "--emit", str(DOMAIN))[0] == EXIT_BAD_INPUT
    assert "try 'groundplan" in capsys.readouterr().err


def test_an_internal_error_exits_3_and_writes_the_traceback(monkeypatch, capsys):
    import grammar.parse

    def broken(path):
        raise RuntimeError("boom")

    monkeypatch.setattr(grammar.parse, "parse_file", broken)   # `parse` imports it when it runs
    assert run("parse", str(DOMAIN))[0] == EXIT_INTERNAL
    err = capsys.readouterr().err
    assert "internal error: RuntimeError: boom" in err
    written = Path(err.split("traceback written to ")[1].rstrip(")\n"))
    assert "RuntimeError: boom" in written.read_text()
    written.unlink()


def test_bench_json_has_the_documented_keys():
    code, out = run("bench", "parse-sequence", "--repeat", "1", "--json")
    assert code == EXIT_OK
    (row,) = [json.loads(line) for line in out.splitlines()]   # JSON Lines: one row a line
    assert set(row) == {"name", "size", "median_s", "baseline", "baseline_median_s", "ratio",
                        "exponent", "exponent_over"}
    assert row["name"] == "parse-sequence" and row["baseline"] == "regex tokenizer"
    assert row["median_s"] > 0 and row["ratio"] == pytest.approx(
        row["median_s"] / row["baseline_median_s"])


def test_bench_table_and_list_and_unknown_names(capsys):
    code, out = run("bench", "parse-sequence", "--repeat", "1")
    assert code == EXIT_OK
    header, row = out.splitlines()
    assert header.split()[:2] == ["name", "size"] and row.startswith("parse-sequence")
    assert "parse-initial-state" in run("bench", "--list")[1].split()
    assert run("bench", "no-such-bench")[0] == EXIT_BAD_INPUT
    assert "unknown benchmark no-such-bench" in capsys.readouterr().err


def test_the_console_script_is_installed_and_runs():
    script = Path(sys.executable).with_name("groundplan")
    if not script.exists():
        pytest.skip(f"no console script beside {sys.executable}: groundplan is not installed here")
    result = subprocess.run([str(script), "parse", str(DOMAIN)], capture_output=True, text=True)
    assert result.returncode == 0 and result.stdout.startswith("domain.rmpl: 5 classes")


@pytest.mark.slow
def test_bench_removes_the_run_folders_it_makes(tmp_path):
    import os

    env = dict(os.environ, TMPDIR=str(tmp_path))
    command = [sys.executable, "-m", "console.cli", "bench", "mission-office-to-model",
               "--repeat", "1", "--json"]
    result = subprocess.run(command, capture_output=True, text=True, env=env, cwd=ROOT,
                            timeout=600)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout.splitlines()[0])["name"] == "mission-office-to-model"
    assert not list(tmp_path.glob("groundplan-bench-mission-*"))

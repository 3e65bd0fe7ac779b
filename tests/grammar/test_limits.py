"""Inputs at the edges of what RMPL text can say: deep nesting, huge numbers, floats beyond range.

Each is read back through the command line, the way a user meets it: exit 0 with the value
intact, or exit 2 naming the place; never an internal error.
"""

from __future__ import annotations

import io
import json
import sys

import pytest

from console.cli import EXIT_BAD_INPUT, EXIT_OK, main
from grammar import ast
from grammar.errors import RMPLSyntaxError
from grammar import parse as parse_module
from grammar.parse import MAX_FILE_BYTES, parse

DELAY = "(delay (simple :lower-bound 1 :upper-bound 2))"


def _cli(*argv: str) -> tuple[int, str]:
    out = io.StringIO()
    return main(list(argv), out=out), out.getvalue()


def _nested(depth: int) -> str:
    return "(define-control-program main ()\n" + "(sequence " * depth + DELAY + ")" * depth + ")\n"


def _depth(document) -> int:
    """How many Sequence forms the JSON view nests, walked by hand."""
    count, node = 0, document[0]["ast"]["forms"][0]["body"]
    while node["form"] == "Sequence":
        count, node = count + 1, node["steps"][0]
    return count


def test_json_of_a_program_nested_within_the_limit_holds_every_level(tmp_path):
    path = tmp_path / "deep.rmpl"
    path.write_text(_nested(150))
    code, out = _cli("parse", str(path), "--json")
    assert code == EXIT_OK
    assert _depth(json.loads(out)) == 150


@pytest.mark.parametrize("depth", [500, 2000])
def test_json_of_a_program_nested_beyond_the_limit_is_bad_input_at_its_place(tmp_path, capsys,
                                                                           depth):
    path = tmp_path / "deep.rmpl"
    path.write_text(_nested(depth))
    code, out = _cli("parse", str(path), "--json")
    assert code == EXIT_BAD_INPUT
    error = json.loads(out)["error"]
    assert error["kind"] != "internal"
    # the form at the limit is the (limit)th sequence opened on line 2
    column = len("(sequence ") * (ast.JSON_NESTING_LIMIT - 2) + 1
    assert f"{path}:2:{column}: error: the program nests more than" in error["message"]
    assert _nested(depth).splitlines()[1][column - 1:].startswith("(sequence")
    # emit has no limit: the text it writes reads back and writes again the same
    code, text = _cli("parse", str(path), "--emit")
    assert code == EXIT_OK and text.count("(sequence") == depth
    assert _cli("parse", str(path), "--emit") == (EXIT_OK, text)


@pytest.mark.parametrize("literal", ["1e400", "-1.5e309", "1" * 400 + ".0"])
def test_a_float_beyond_range_is_a_syntax_error_at_its_column(literal):
    assert abs(float(literal)) == float("inf")    # what Python would silently make of it
    text = ("(define-control-program main ()\n  (with-temporal-constraint (simple-temporal "
            f":upper-bound {literal}) {DELAY}))")
    with pytest.raises(RMPLSyntaxError) as caught:
        parse(text, "f.rmpl")
    assert (caught.value.line, caught.value.column) == (2, text.splitlines()[1].index(literal) + 1)
    assert "beyond the largest float" in caught.value.message


def test_a_5000_digit_deadline_reads_back_exactly_from_json_and_emit(tmp_path):
    digits = "9" * 5000
    path = tmp_path / "long.rmpl"
    path.write_text("(define-control-program main ()\n  (with-temporal-constraint "
                    f"(simple-temporal :upper-bound {digits}) {DELAY}))\n")
    code, out = _cli("parse", str(path), "--json")
    assert code == EXIT_OK
    bound = json.loads(out)[0]["ast"]["forms"][0]["body"]["upper"]
    assert bound == digits
    code, text = _cli("parse", str(path), "--emit")
    assert code == EXIT_OK and digits in text and parse(text) == parse(path.read_text())
    assert sys.get_int_max_str_digits() < 5000   # the guard these paths must go around


def test_an_rmpl_file_over_the_size_limit_is_refused_up_front(tmp_path, capsys):
    path = tmp_path / "huge.rmpl"
    with open(path, "w") as handle:   # a comment: what it holds does not matter, only its size
        handle.write(";" * (MAX_FILE_BYTES + 1))
    code, _ = _cli("parse", str(path))
    assert code == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert f"{path}: error: the file is 8.0 MB" in err and "up to 8 MB" in err


def test_the_size_limit_admits_a_file_of_exactly_the_limit(tmp_path, monkeypatch):
    path = tmp_path / "small.rmpl"
    path.write_text(f"(define-control-program main () {DELAY})\n")
    size = path.stat().st_size
    monkeypatch.setattr(parse_module, "MAX_FILE_BYTES", size)
    assert parse_module.parse_file(path) == parse(path.read_text())
    monkeypatch.setattr(parse_module, "MAX_FILE_BYTES", size - 1)
    with pytest.raises(parse_module.RMPLTooLargeError):
        parse_module.parse_file(path)

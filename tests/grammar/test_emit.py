"""The emitter: canonical text, golden layouts, and refusal of ASTs that would not read back."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

import pytest

from grammar import ast
from grammar.emit import emit, emit_condition, emit_expression, emit_form
from grammar.parse import parse, parse_file

ROOT = Path(__file__).parents[2]
OFFICE_DOMAIN = Path(str(files("engine.scene.worlds") / "office/domain.rmpl"))  # as installed
GOLDEN = Path(__file__).parent / "golden" / "emit"
SOURCES = {
    "office-domain": OFFICE_DOMAIN,
    "mixed-forms": ROOT / "tests/fixtures/mixed-forms.rmpl",
    **{p.stem: p for p in (ROOT / "tests/fixtures/thesis/corrected").glob("*.rmpl")},
}


@pytest.mark.parametrize("name", sorted(SOURCES))
def test_emitted_text_is_the_golden_text(name: str):
    program = parse_file(SOURCES[name])
    text = emit(program)
    assert text == (GOLDEN / f"{name}.rmpl").read_text()
    assert parse(text) == program


def test_the_shipped_domain_is_written_in_canonical_layout():
    source = SOURCES["office-domain"].read_text()
    without_comments = "".join(line + "\n" for line in source.splitlines()
                               if not line.startswith(";;;")).lstrip("\n")
    assert emit(parse(source)) == without_comments


def test_short_forms_stay_on_one_line_and_long_ones_break():
    short = ast.Call("move", (ast.Variable("robot"), ast.Integer(5)))
    program = ast.ControlProgram("p", (), ast.Sequence((short,) * 2, True))
    assert emit_form(program) == ("(define-control-program p ()\n  (sequence (:slack t)\n"
                                  "    (move robot 5)\n    (move robot 5)))\n")
    long = ast.Conjunction(tuple(ast.Equality(ast.Application("location", (ast.Variable(f"robot-{i}"),)),
                                              ast.Integer(8070450532247991688)) for i in range(3)))
    lines = emit_condition(long).splitlines()
    assert lines[0] == "(and" and all(len(line) <= 100 for line in lines)


def test_atoms_are_written_so_that_they_read_back():
    assert emit_expression(ast.String('say "hi" \\ bye')) == '"say \\"hi\\" \\\\ bye"'
    assert emit_expression(ast.Float(1e16)) == "1e+16"
    assert emit_expression(ast.Float(2.0)) == "2.0"
    assert emit_expression(ast.Integer(-8070450532247991688)) == "-8070450532247991688"


@pytest.mark.parametrize("node, complaint", [
    (ast.Variable("two words"), "cannot be written as an RMPL name"),
    (ast.Variable("t"), "cannot be written"),
    (ast.Variable("12"), "cannot be written"),
    (ast.Keyword("a b"), "cannot be written after ':'"),
    (ast.Application("sequence", ()), "would read back as the form word"),
    (ast.Float(float("inf")), "no spelling"),
])
def test_an_ast_that_would_not_read_back_is_refused(node, complaint):
    with pytest.raises(ValueError, match=complaint):
        emit_expression(node)


def test_a_call_named_like_a_form_word_is_refused():
    program = ast.Program((ast.ControlProgram("p", (), ast.Call("parallel", ())),))
    with pytest.raises(ValueError, match="form word"):
        emit(program)

"""Properties of the grammar: emitted text reads back as the same AST, and bad text only ever
raises RMPLSyntaxError."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from grammar import ast
from grammar.emit import emit
from grammar.errors import RMPLSyntaxError
from grammar.parse import parse

from rmpl_strategies import programs

ROOT = Path(__file__).parents[2]
OFFICE_DOMAIN = Path(str(files("engine.scene.worlds") / "office/domain.rmpl"))  # as installed
VALID_FILES = [OFFICE_DOMAIN,
               *sorted((ROOT / "tests/fixtures/thesis/corrected").glob("*.rmpl"))]
SETTINGS = settings(max_examples=300, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


@SETTINGS
@given(programs)
def test_parse_of_emit_is_the_program(program: ast.Program):
    text = emit(program)
    assert parse(text) == program


@SETTINGS
@given(programs)
def test_emitted_text_is_stable(program: ast.Program):
    text = emit(program)
    assert emit(parse(text)) == text


def _tokens(text: str) -> list[str]:
    import re
    return re.findall(r'"(?:[^"\\]|\\.)*"|[()]|[^\s()"]+|\s+', text)


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(VALID_FILES), st.data())
def test_mutated_files_raise_only_syntax_errors(path: Path, data):
    tokens = _tokens(path.read_text())
    mutation = data.draw(st.sampled_from(["delete", "insert", "truncate", "swap"]))
    index = data.draw(st.integers(0, len(tokens) - 1))
    if mutation == "delete":
        count = data.draw(st.integers(1, 4))
        del tokens[index:index + count]
    elif mutation == "insert":
        tokens.insert(index, data.draw(st.sampled_from(
            ["(", ")", '"', "#|", ":", "'", ",", "`", ";", "#", "|", "(:slack t)", "sequence",
             ":objects", "42", "t", "\x00", "é"]) | st.text(max_size=3)))
    elif mutation == "truncate":
        tokens = tokens[:index]
    else:
        other = data.draw(st.integers(0, len(tokens) - 1))
        tokens[index], tokens[other] = tokens[other], tokens[index]
    text = "".join(tokens)
    try:
        parse(text, path.name)
    except RMPLSyntaxError as error:
        assert error.line >= 1 and error.column >= 1
        assert str(error).startswith(f"{path.name}:{error.line}:{error.column}: error: ")


@pytest.mark.parametrize("path", VALID_FILES, ids=lambda p: p.name)
def test_every_prefix_of_a_valid_file_parses_or_says_where(path: Path):
    text = path.read_text()
    for cut in range(0, len(text), 7):
        try:
            parse(text[:cut], path.name)
        except RMPLSyntaxError as error:
            assert 1 <= error.line <= text[:cut].count("\n") + 1

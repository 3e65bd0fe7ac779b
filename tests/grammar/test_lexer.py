"""grammar/lexer.py reads every text as Lark's contextual lexer does, or refuses where Lark does.

Each text is lexed both ways inside the same LALR parser (every token kept): both read it, to the
same tokens with the same places, or both fail (then parse() lets Lark's lexer say why).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given, settings
from lark import Lark, Token
from lark.exceptions import UnexpectedInput

from grammar.emit import emit
from grammar.lexer import RMPLLexer, Unlexable
from grammar.parse import GRAMMAR, FormWordsAsNames
from rmpl_strategies import programs

ROOT = Path(__file__).parents[2]
_TEXT = GRAMMAR.read_text(encoding="utf-8")
_OURS = Lark(_TEXT, parser="lalr", lexer=RMPLLexer, keep_all_tokens=True)
_LARKS = Lark(_TEXT, parser="lalr", lexer="contextual", postlex=FormWordsAsNames(),
              keep_all_tokens=True)
FILES = sorted(p for p in ROOT.glob("**/*.rmpl") if ".venv" not in p.parts)

TRICKY = [
    "(define-control-program p (duration sequence)\n  (move duration sequence))",
    "(defclass thing () ((simple :initform 5) defclass))",
    '(define-control-program p () (f "two\nlines" 12abc 1e5 -.5 +3 1. t nil :all))',
    "#| a block\n comment |# (defclass a () ()) ; the end",
    "(define-control-program p () (f 'x #:y :z = over at))\n\n\n",
    "(defclassx thing () ())",
    "(defclass a () ()) #| open",
    "(f `x)",
    '(define-control-program p () (f "open))',
    "",
    "   ; only a comment",
]


def _tokens(parser: Lark, text: str) -> list[tuple] | None:
    try:
        tree = parser.parse(text)
    except (UnexpectedInput, Unlexable):
        return None
    return [(t.type, str(t), t.start_pos, t.end_pos, t.line, t.column, t.end_line, t.end_column)
            for t in tree.scan_values(lambda v: isinstance(v, Token))]


def _same(text: str) -> None:
    assert _tokens(_OURS, text) == _tokens(_LARKS, text)


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_file_here_lexes_the_same(path: Path):
    _same(path.read_text(encoding="utf-8"))


@pytest.mark.parametrize("text", TRICKY)
def test_tricky_texts_lex_the_same(text: str):
    _same(text)


def test_the_corpus_lexes_the_same(corpus):
    paths = sorted((corpus / "rmpl").glob("**/*.rmpl"))
    assert paths
    for path in paths:
        _same(path.read_text(encoding="utf-8", errors="replace"))


@settings(max_examples=60, deadline=None)
@given(programs)
def test_emitted_programs_lex_the_same(program):
    _same(emit(program))

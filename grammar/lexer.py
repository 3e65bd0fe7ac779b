"""RMPL's tokens for the LALR parser: one regular expression over the text, form words by the state.

It yields the tokens Lark's contextual lexer would (grammar/parse.py's FormWordsAsNames settings)
for any text it can read: the token patterns come from rmpl.lark in Lark's own order, white space
and comments are skipped inside the same match, and a NAME or KEYWORD whose whole text is a form
word the parser can take in its present state becomes that word. Where it cannot read the text it
raises Unlexable and reports nothing itself: the parser then reads the text again with Lark's own
lexer, whose error grammar/diagnose.py explains, so that every diagnostic stays Lark's.
"""

from __future__ import annotations

import re
from collections.abc import Iterator

from lark import Token
from lark.common import LexerConf
from lark.lexer import Lexer, PatternStr

__all__ = ["RMPLLexer", "Unlexable"]

_TOKENS = ("LPAR", "RPAR", "INT", "FLOAT", "STRING", "UNINTERNED", "KEYWORD", "QUOTED", "NAME")
_SKIPPED = ("WS", "LINE_COMMENT", "BLOCK_COMMENT")
# The terminals whose text may also spell a form word (the ones Lark gives an "unless" check).
_WORD_SHAPED = frozenset({"NAME", "KEYWORD"})


class Unlexable(Exception):
    """The text holds something this lexer does not read; Lark's lexer will say what."""


class RMPLLexer(Lexer):
    """A Lark custom lexer (``lexer=RMPLLexer``) that reads the parser's state for form words."""

    __future_interface__ = 1

    def __init__(self, conf: LexerConf) -> None:
        terminals = {t.name: t for t in conf.terminals}
        # Lark tries the higher priority first; among equals the order does not matter, for no two
        # of the other patterns can start on the same character.
        ordered = sorted(_TOKENS, key=lambda name: -terminals[name].priority)
        skip = "|".join(terminals[name].pattern.to_regexp() for name in _SKIPPED)
        # Atomic and possessive: a comment once skipped is never given back to become a token.
        skipping = f"(?>{skip})*+"
        self._skip = re.compile(skipping)
        self._master = re.compile(skipping + "(?:" + "|".join(
            f"(?P<{name}>{terminals[name].pattern.to_regexp()})" for name in ordered) + ")")
        self._words = {t.pattern.value: t.name for t in conf.terminals
                       if isinstance(t.pattern, PatternStr) and t.name not in _TOKENS}
        self._accepts: dict[int, frozenset[str]] = {}

    def _accepted(self, parser_state) -> frozenset[str]:
        position = parser_state.position
        accepted = self._accepts.get(position)
        if accepted is None:
            accepted = frozenset(parser_state.parse_conf.parse_table.states[position])
            self._accepts[position] = accepted
        return accepted

    def lex(self, lexer_state, parser_state) -> Iterator[Token]:
        # Lark 1.3 hands over a TextSlice of the whole text (interface 1 ensures it), older a str.
        text = lexer_state.text if isinstance(lexer_state.text, str) else lexer_state.text.text
        match, words, new = self._master.match, self._words, Token._future_new
        end, line, line_start, pos = len(text), 1, 0, 0
        while pos < end:
            found = match(text, pos)
            if found is None:
                if self._skip.match(text, pos).end() == end:
                    return
                raise Unlexable(pos)
            kind = found.lastgroup
            start, pos = found.span(kind)
            skipped = text.count("\n", found.start(), start)
            if skipped:
                line += skipped
                line_start = text.rfind("\n", 0, start) + 1
            value = found.group(kind)
            if kind in _WORD_SHAPED:
                word = words.get(value)
                if word is not None and word in self._accepted(parser_state):
                    kind = word
            column = start - line_start + 1
            inside = value.count("\n") if kind == "STRING" else 0
            if inside:
                token = new(kind, value, start, line, column, line + inside,
                            len(value) - value.rfind("\n"), pos)
                line += inside
                line_start = text.rfind("\n", 0, pos) + 1
            else:
                token = new(kind, value, start, line, column, line, column + len(value), pos)
            yield token

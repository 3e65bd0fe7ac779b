"""Why RMPL text failed to parse, in words: the diagnostics behind every RMPLSyntaxError from Lark.

Turns Lark's UnexpectedInput into an RMPLSyntaxError with file:line:col, what would have been valid
and a hint for the slips people make (an unclosed form, a colon alone, a misspelt form word). It
reads the parser's stack and the text; it builds no AST (grammar/parse.py does).
"""

from __future__ import annotations

import re
from typing import Callable

from lark import Token
from lark.exceptions import UnexpectedCharacters, UnexpectedInput, UnexpectedToken

from grammar.errors import RMPLSyntaxError
from grammar.symbols import TERMINALS, TOKEN_TEXT, Word, terminal_name
from grammar.words import one_of, suggest

__all__ = ["explain", "BODY_WORDS"]

_TERMINAL_WORDS: dict[str, str] = {terminal_name(w): w.value for w in Word} | {
    "LPAR": "(", "RPAR": ")"}
_DESCRIBED = {
    "$END": "the end of the file",
    "NAME": "a name",
    "KEYWORD": "a keyword such as :location",
    "INT": "an integer",
    "FLOAT": "a number",
    "STRING": "a string",
    "QUOTED": "a quoted class name such as 'plant",
    "UNINTERNED": "a name such as #:scenario",
}
_TOP_LEVEL = (Word.DEFCLASS, Word.DEFINE_CONTROL_PROGRAM, Word.DEFINE_INITIAL_STATE,
              Word.DEFPACKAGE, Word.IN_PACKAGE)
_FORM_WORDS = frozenset(w.value for w in Word if not w.value.startswith(":")) - {"t", "nil"}
_BODY_HEADS = (Word.SEQUENCE, Word.PARALLEL, Word.CHOOSE, Word.WITH_TEMPORAL_CONSTRAINT, Word.DELAY)
_CONDITION_HEADS = (Word.AND, Word.OR, Word.NOT, Word.EQUALS, Word.OVER, Word.AT)
BODY_WORDS = ("a body form: a call such as (move robot place), or (sequence ...), (parallel ...), "
               "(choose ...), (with-temporal-constraint ...) or (delay ...)")
_CONDITION_WORDS = ("a condition such as (= (watered plant) t), (and ...), (or ...), (not ...), "
                    "(over :all ...), (at :start ...) or (at :end ...)")
_VALUE_TERMINALS = {"NAME", "INT", "FLOAT", "STRING", "KEYWORD", "QUOTED", "UNINTERNED", "TRUE",
                    "FALSE"}
_DURATION_EXAMPLE = "a duration such as (simple :lower-bound 2 :upper-bound 5)"
_TEMPORAL_EXAMPLE = "bounds such as (simple-temporal :lower-bound 0 :upper-bound 100)"

# What to expect when the parser wants exactly one form word.
_EXPECTED_WORD = {
    Word.SIMPLE: _DURATION_EXAMPLE,
    Word.SIMPLE_TEMPORAL: _TEMPORAL_EXAMPLE,
    Word.PRIMITIVE: "(primitive), as in (declare (primitive) (duration ...))",
    Word.OBJECTS: "(:objects ...) listing the objects",
    Word.MAKE_INSTANCE: "(make-instance 'class :initarg value ...)",
}

# What to expect right after a form word, when the parser only wants a "(" there.
_AFTER_WORD = {
    Word.DURATION: _DURATION_EXAMPLE,
    Word.DELAY: _DURATION_EXAMPLE,
    Word.WITH_TEMPORAL_CONSTRAINT: _TEMPORAL_EXAMPLE,
    Word.DECLARE: "(primitive)",
    Word.DEFINE_INITIAL_STATE: "(:objects ...) listing the objects",
    Word.REQUIRES: _CONDITION_WORDS,
    Word.EFFECT: _CONDITION_WORDS,
}


# explain's ``at``: the error at a line and column of the text being explained.
_At = Callable[..., RMPLSyntaxError]


def explain(error: UnexpectedInput, text: str, file: str) -> RMPLSyntaxError:
    """The RMPLSyntaxError for a failure Lark reported while parsing ``text`` (named ``file``).

    Parameters
    ----------
    error
        What Lark raised: UnexpectedCharacters from the lexer, UnexpectedToken from the parser
        (with its interactive parser, whose stack tells which forms are open).
    text, file
        The whole text parsed and the name errors report.
    """
    lines = text.splitlines() or [""]

    def at(line: int, column: int, message: str, *, width: int = 1, expected: str = "",
           hint: str = "") -> RMPLSyntaxError:
        source = lines[line - 1] if 0 < line <= len(lines) else ""
        return RMPLSyntaxError(message, file, line, column, source, width=width,
                               expected=expected, hint=hint)

    if isinstance(error, UnexpectedCharacters):
        return _explain_character(error, text, at)
    assert isinstance(error, UnexpectedToken)
    return _explain_token(error, text, at)


def _explain_character(error: UnexpectedCharacters, text: str, at: _At) -> RMPLSyntaxError:
    position, line, column = error.pos_in_stream, error.line, error.column
    char = text[position]
    following = text[position + 1 : position + 40]
    if char == '"':
        return _unterminated_string(text, position, line, column, at)
    if text.startswith("#|", position):
        return at(line, column, "unterminated #| comment", width=2,
                  hint="close the comment with |#")
    if char == ":" and following[:1].isspace():
        word = re.match(rf"\s*({TOKEN_TEXT}*)", following).group(1)
        return at(line, column, "a colon stands alone: keywords are written without a space",
                  hint=f"did you mean :{word}?" if word else "write the keyword as :name")
    if char == "'":
        return at(line, column, "a quote must be followed by a symbol",
                  hint="write a quoted class name such as 'plant")
    if char == "#":
        return at(line, column, f"unsupported reader syntax #{following[:1]}",
                  hint="RMPL knows #:name for package names and #| ... |# for comments")
    if char == ",":
        return at(line, column, "unexpected comma", hint="RMPL separates items with spaces, not commas")
    if char == "`":
        return at(line, column, "unexpected backquote", hint="RMPL has no backquote templates")
    if char == "|":
        return at(line, column, "stray |", hint="comments are written #| ... |#, or ; to the end "
                                                "of the line")
    return at(line, column, f"unexpected character {char!r}")


def _unterminated_string(text: str, position: int, line: int, column: int,
                         at: _At) -> RMPLSyntaxError:
    rest_of_line = text[position:].split("\n", 1)[0]
    closers = re.search(r"\)+\s*$", rest_of_line)
    began = f"the string that begins at line {line}, column {column} has no closing quote"
    if closers and closers.start() > 1:
        insert_at = column + closers.start()
        return at(line, insert_at, "unterminated string", width=len(closers.group().rstrip()),
                  hint=f"{began}; add \" before {closers.group().strip()}")
    return at(line, column, "unterminated string", hint=f"{began}; add the closing \"")


def _open_forms(error: UnexpectedToken) -> list[tuple[Token, Token | None]]:
    """The forms still open at the failure: each "(" on the parser's stack and the word after it."""
    stack = error.interactive_parser.parser_state.value_stack if error.interactive_parser else []
    opened: list[tuple[Token, Token | None]] = []
    for index, value in enumerate(stack):
        if not isinstance(value, Token):
            continue
        if value.type == "LPAR":
            following = stack[index + 1] if index + 1 < len(stack) else None
            opened.append((value, following if isinstance(following, Token) else None))
        elif value.type == "RPAR" and opened:
            # Shifted but not yet reduced: LALR waits for the next token before it reduces.
            opened.pop()
    return opened


def _describe_expected(expected: set[str]) -> str:
    if _VALUE_TERMINALS <= expected:
        expected = (expected - _VALUE_TERMINALS) | {"a value (a name, number, string, :keyword, "
                                                    "'symbol, t or nil)"}
    parts = []
    for name in sorted(expected, key=lambda n: (n in ("RPAR", "$END"), n)):
        if name in _DESCRIBED:
            parts.append(_DESCRIBED[name])
        elif name in _TERMINAL_WORDS:
            parts.append(_TERMINAL_WORDS[name])
        else:
            parts.append(name)
    return one_of(parts)


def _explain_token(error: UnexpectedToken, text: str, at: _At) -> RMPLSyntaxError:
    token = error.token
    expected = set(error.expected)
    opened = _open_forms(error)
    words = {_TERMINAL_WORDS.get(name) for name in expected} - {None}
    found = str(token) if token.type != "$END" else ""
    width = len(found) or 1

    if token.type == "$END":
        return _unclosed(text, at)

    inner_word = next((word for _, word in reversed(opened) if word is not None), None)
    inner = _TERMINAL_WORDS.get(inner_word.type, str(inner_word)) if inner_word else None
    line, column = token.line, token.column

    unclosed = _unclosed_before_next_form(text, token.start_pos, at)
    if unclosed is not None:
        return unclosed

    if not opened:
        if token.type == "RPAR":
            return at(line, column, "unmatched ): no form is open here", hint=_closed_before(
                text, token))
        return at(line, column, f"text outside any form: {found}", width=width,
                  expected="a top-level form such as (define-control-program ...) or "
                           "(defclass ...)", hint=_stray_text_hint(text, token))

    if token.type == "RPAR" and stack_top_is_lpar(error):
        lpar = opened[-1][0]
        width = column - lpar.column + 1 if lpar.line == line else 1
        return at(lpar.line, lpar.column, "empty form ()", width=width,
                  expected=_expectation(expected, words, inner, inner_word))

    if words & set(_TOP_LEVEL) and len(opened) == 1 and token.type != "LPAR":
        return at(line, column, f"unknown top-level form {found}", width=width,
                  expected=one_of(_TOP_LEVEL), hint=suggest(found, _TOP_LEVEL, shown="{}"))

    if token.type == "KEYWORD" and words & {Word.ALL, Word.START, Word.END, Word.OBJECTS}:
        choices = sorted(words & {Word.ALL, Word.START, Word.END, Word.OBJECTS})
        hint = suggest(found, choices, shown="{}") or (
            "(at :start C) and (at :end C) speak of an episode's ends, (over :all C) of all of it"
            if inner in (Word.AT, Word.OVER) else "")
        return at(line, column, f"unexpected {found} in ({inner} ...)", width=width,
                  expected=one_of(choices), hint=hint)

    if token.type == "KEYWORD" and stack_top_is_lpar(error):
        return at(line, column, f"misplaced option list ({found} ...)", width=width,
                  expected=_expectation(expected, words, inner, inner_word),
                  hint="an option list such as (:slack t) may only be the first thing inside a "
                       "sequence or parallel")

    if token.type == "RPAR" and stack_top_is(error, "KEYWORD"):
        keyword = error.interactive_parser.parser_state.value_stack[-1]
        return at(keyword.line, keyword.column, f"option {keyword} has no value",
                  width=len(keyword), hint=f"give it one, as in {keyword} {_example(keyword)}")

    description = _expectation(expected, words, inner, inner_word)
    hint = ""
    if description == _CONDITION_WORDS and token.type == "NAME" and found not in _FORM_WORDS:
        hint = f"a condition compares values: (= ({found} ...) t)"
    if not hint and "LPAR" in expected and found in _FORM_WORDS:
        hint = f"a form is written in parentheses: ({found} ...)"
    if not hint and (token.type in ("NAME", "KEYWORD") or token.type in _TERMINAL_WORDS):
        hint = suggest(found, [w for w in words if len(w) > 2], shown="{}")
    where = f" in ({inner} ...)" if inner else ""
    return at(line, column, f"unexpected {_found(token)}{where}", width=width,
              expected=description, hint=hint)


def _expectation(expected: set[str], words: set[str], inner: str | None,
                 inner_word: Token | None) -> str:
    """What would have been valid, in words, from the expected terminals and the open form."""
    if expected == {"LPAR"} and inner in _AFTER_WORD:
        return _AFTER_WORD[inner]
    if len(words) == 1 and next(iter(words)) in _EXPECTED_WORD:
        return _EXPECTED_WORD[next(iter(words))]
    if inner in (Word.REQUIRES, Word.EFFECT, Word.AND, Word.OR, Word.NOT, Word.OVER, Word.AT) and (
            words & set(_CONDITION_HEADS) or expected == {"LPAR"}):
        return _CONDITION_WORDS
    if words & set(_BODY_HEADS):
        return BODY_WORDS
    if expected == {"LPAR"} and inner_word is not None and inner_word.type == "NAME":
        return "a parameter list such as (robot plant)"
    return _describe_expected(expected)


def stack_top_is_lpar(error: UnexpectedToken) -> bool:
    return stack_top_is(error, "LPAR")


def stack_top_is(error: UnexpectedToken, kind: str) -> bool:
    stack = error.interactive_parser.parser_state.value_stack if error.interactive_parser else []
    return bool(stack) and isinstance(stack[-1], Token) and stack[-1].type == kind


def _found(token: Token) -> str:
    if token.type == "STRING":
        return "string"
    if token.type in ("INT", "FLOAT"):
        return f"number {token}"
    return str(token)


def _example(keyword: str) -> str:
    return {
        ":documentation": '"what it means"',
        ":initform": "nil",
        ":initarg": ":location",
        ":type": "integer",
        ":accessor": "location",
    }.get(keyword, "5")


def _scan_parentheses(text: str, stop: int | None = None) -> tuple[list[int], list[tuple[int, int]]]:
    """Match parentheses outside strings and comments, up to ``stop``.

    Returns the offsets of the "(" still open and the (open, close) pairs closed so far.
    """
    open_at: list[int] = []
    closed: list[tuple[int, int]] = []
    for match in _PAREN_SCAN.finditer(text, 0, len(text) if stop is None else stop):
        piece = match.group()
        if piece == "(":
            open_at.append(match.start())
        elif piece == ")" and open_at:
            closed.append((open_at.pop(), match.start()))
    return open_at, closed


# Strings and comments are skipped whole, with the lexer's own patterns, so their parentheses
# do not count.
_SKIPPED = {"STRING", "LINE_COMMENT", "BLOCK_COMMENT"}
_PAREN_SCAN = re.compile("|".join(t.pattern for t in TERMINALS if t.name in _SKIPPED) + "|[()]",
                         re.DOTALL)


def _line_column(text: str, offset: int) -> tuple[int, int]:
    line = text.count("\n", 0, offset) + 1
    return line, offset - (text.rfind("\n", 0, offset) + 1) + 1


_TOP_LEVEL_START = re.compile(
    r"^\((?:" + "|".join(re.escape(w) for w in _TOP_LEVEL) + rf")(?!{TOKEN_TEXT})", re.MULTILINE)


def _unclosed_before_next_form(text: str, stop: int, at: _At) -> RMPLSyntaxError | None:
    """A top-level form that runs into the next one: a form word opening a line inside a form."""
    for start in _TOP_LEVEL_START.finditer(text, 0, stop):
        open_at, _ = _scan_parentheses(text, start.start())
        if open_at:
            line, column = _line_column(text, open_at[0])
            next_line, _ = _line_column(text, start.start())
            head = re.match(rf"\(\s*({TOKEN_TEXT}*\s*{TOKEN_TEXT}*)", text[open_at[0]:]).group(1)
            return at(line, column,
                      f"unclosed ( : the form ({head} ... runs into the next top-level form at "
                      f"line {next_line}",
                      hint=f"add the missing ) before line {next_line}; {len(open_at)} "
                           f"{'form is' if len(open_at) == 1 else 'forms are'} open there")
    return None


def _unclosed(text: str, at: _At) -> RMPLSyntaxError:
    runs_on = _unclosed_before_next_form(text, len(text), at)
    if runs_on is not None:
        return runs_on
    open_at, _ = _scan_parentheses(text)
    if not open_at:
        end_line, end_column = _line_column(text, len(text))
        return at(end_line, end_column, "the file ends inside a form")
    innermost = open_at[-1]
    line, column = _line_column(text, innermost)
    head = re.match(rf"\(\s*({TOKEN_TEXT}*)", text[innermost:]).group(1)
    shown = f"({head} ..." if head else "("
    count = len(open_at)
    more = ""
    if count > 1:
        outer_line, _ = _line_column(text, open_at[0])
        more = f"; {count} forms are open at the end, the outermost from line {outer_line}"
    return at(line, column, f"unclosed ( : the form {shown} opened here is never closed",
              hint=f"add ) to close it{more}")


def _closed_before(text: str, token: Token) -> str:
    _, closed = _scan_parentheses(text, token.start_pos)
    if not closed:
        return "delete this )"
    start, end = max(closed, key=lambda pair: pair[1])
    start_line, _ = _line_column(text, start)
    end_line, end_column = _line_column(text, end)
    return (f"the form that opened at line {start_line} already closed at line {end_line}, "
            f"column {end_column}; delete this )")


def _stray_text_hint(text: str, token: Token) -> str:
    line = text.splitlines()[token.line - 1]
    if re.match(r"\s*\S+@\S+.*[#$]\s", line) or re.match(r"\s*[$#>] ", line):
        return "this looks like a pasted shell prompt and command; delete the line"
    if "=" in line.split():
        return "RMPL has no assignments; pass values as arguments or initargs"
    return "every top-level form is written in parentheses"


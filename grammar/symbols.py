"""The words and literal spellings of RMPL, shared by the parser, its diagnostics and the emitter.

One home for what they must agree on: the form words, the token patterns (rmpl.lark spells the
same terminals; tests/grammar/test_parse.py checks that they agree), the options each form takes,
and how integers, floats, strings and names are written. No parsing of whole forms happens here.
"""

from __future__ import annotations

import enum
import math
import re
from dataclasses import dataclass
from fractions import Fraction

__all__ = [
    "Word",
    "SLOT_OPTIONS",
    "SIMPLE_OPTIONS",
    "DURATION_FLAGS",
    "TEMPORAL_OPTIONS",
    "STEP_OPTIONS",
    "CHOICE_OPTIONS",
    "TOKEN_END",
    "TOKEN_TEXT",
    "Terminal",
    "TERMINALS",
    "terminal_name",
    "is_name",
    "is_symbol_text",
    "integer_from_text",
    "integer_to_text",
    "float_to_text",
    "string_from_text",
    "string_to_text",
    "MISSION_EXAMPLE",
]


class Word(str, enum.Enum):
    """The form words of the dialect: the heads of forms and their fixed keywords."""

    DEFPACKAGE = "defpackage"
    IN_PACKAGE = "in-package"
    DEFCLASS = "defclass"
    MEMBER = "member"
    DEFINE_CONTROL_PROGRAM = "define-control-program"
    DECLARE = "declare"
    PRIMITIVE = "primitive"
    REQUIRES = "requires"
    EFFECT = "effect"
    DURATION = "duration"
    SIMPLE = "simple"
    SEQUENCE = "sequence"
    PARALLEL = "parallel"
    CHOOSE = "choose"
    WITH_CHOICE = "with-choice"
    WITH_TEMPORAL_CONSTRAINT = "with-temporal-constraint"
    SIMPLE_TEMPORAL = "simple-temporal"
    DELAY = "delay"
    AND = "and"
    OR = "or"
    NOT = "not"
    EQUALS = "="
    OVER = "over"
    AT = "at"
    ALL = ":all"
    START = ":start"
    END = ":end"
    DEFINE_INITIAL_STATE = "define-initial-state"
    OBJECTS = ":objects"
    MAKE_INSTANCE = "make-instance"
    TRUE = "t"
    FALSE = "nil"

    def __str__(self) -> str:
        return self.value


# The options each form takes, keyword names without their colon.
SLOT_OPTIONS = ("initform", "initarg", "type", "accessor", "documentation")
SIMPLE_OPTIONS = ("lower-bound", "upper-bound", "min-observation-delay", "max-observation-delay")
DURATION_FLAGS = ("contingent",)
TEMPORAL_OPTIONS = ("lower-bound", "upper-bound")
STEP_OPTIONS = ("slack",)
CHOICE_OPTIONS = ("reward", "guard")

# A token ends at white space, a parenthesis, a double quote, a quote, a semicolon, a comma or a
# backquote; TOKEN_TEXT is one character that may stand inside a token.
TOKEN_END = r"""[\s()"';,`]"""
TOKEN_TEXT = r"""[^\s()"';,`]"""


@dataclass(frozen=True, slots=True)
class Terminal:
    """One token pattern of rmpl.lark: its name, regular expression and lexer priority."""

    name: str
    pattern: str
    priority: int = 0
    dotall: bool = False


# Numbers outrank names, and only a whole token is a number: 12abc is a name.
TERMINALS: tuple[Terminal, ...] = (
    Terminal("INT", rf"[+-]?\d+(?!{TOKEN_TEXT})", priority=3),
    Terminal("FLOAT", rf"[+-]?(\d+\.\d*|\.\d+|\d+(?=[eE]))([eE][+-]?\d+)?(?!{TOKEN_TEXT})",
             priority=3),
    Terminal("STRING", r'"(?:[^"\\]|\\.)*"', dotall=True),
    Terminal("UNINTERNED", rf"#:{TOKEN_TEXT}+"),
    Terminal("KEYWORD", r""":[^\s()"';,`:]+"""),
    Terminal("QUOTED", rf"'{TOKEN_TEXT}+"),
    Terminal("NAME", rf"""[^\s()"';,`:#'|]{TOKEN_TEXT}*"""),
    Terminal("LINE_COMMENT", r";[^\n]*"),
    Terminal("BLOCK_COMMENT", r"#\|(.|\n)*?\|#"),
)
_PATTERNS = {t.name: t.pattern for t in TERMINALS}


def terminal_name(word: Word) -> str:
    """The rmpl.lark terminal of a form word: ``_SEQUENCE`` (filtered from the tree), ``TRUE``."""
    return word.name if word in (Word.TRUE, Word.FALSE) else f"_{word.name}"


_NAME = re.compile(_PATTERNS["NAME"])
_SYMBOL_TEXT = re.compile(_PATTERNS["KEYWORD"].removeprefix(":"))
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")

# int() and str() refuse more than this many digits (CPython's guard); longer ones go by chunks.
_DIGITS_AT_ONCE = 4000


def is_name(text: str) -> bool:
    """Whether ``text`` reads back as one bare symbol (not a number, not t or nil)."""
    return (
        _NAME.fullmatch(text) is not None
        and _NUMBER.fullmatch(text) is None
        and text not in (Word.TRUE, Word.FALSE)
    )


def is_symbol_text(text: str) -> bool:
    """Whether ``text`` can follow ``:``, ``'`` or ``#:`` in a keyword or quoted symbol."""
    return _SYMBOL_TEXT.fullmatch(text) is not None


def integer_from_text(text: str) -> int:
    """Read an integer of any length.

    >>> integer_from_text("8070450532247991688")
    8070450532247991688
    >>> integer_from_text("-" + "9" * 5000) == -(10**5000 - 1)
    True
    """
    if len(text) <= _DIGITS_AT_ONCE:
        return int(text)
    sign = -1 if text[0] == "-" else 1
    digits = text.lstrip("+-")
    value = 0
    for start in range(0, len(digits), _DIGITS_AT_ONCE):
        chunk = digits[start : start + _DIGITS_AT_ONCE]
        value = value * 10 ** len(chunk) + int(chunk)
    return sign * value


def decimal_from_text(text: str) -> Fraction:
    """Read a decimal number of any length exactly: ``-12.5e-3`` is -1/80.

    >>> decimal_from_text("0.29999999999999999") < Fraction(3, 10)
    True
    >>> decimal_from_text("1" + "0" * 5000 + ".5") == 10**5000 + Fraction(1, 2)
    True
    """
    mantissa, _, exponent = text.lower().partition("e")
    sign = -1 if mantissa.startswith("-") else 1
    whole, _, fraction = mantissa.lstrip("+-").partition(".")
    value = Fraction(integer_from_text(whole + fraction or "0"), 10 ** len(fraction))
    if exponent:
        value *= Fraction(10) ** integer_from_text(exponent)
    return sign * value


def integer_to_text(value: int) -> str:
    """Write an integer of any length; the inverse of integer_from_text."""
    try:
        return str(value)
    except ValueError:
        pass
    sign = "-" if value < 0 else ""
    value = abs(value)
    chunks = []
    base = 10**_DIGITS_AT_ONCE
    while value:
        value, rest = divmod(value, base)
        chunks.append(rest)
    head, *tail = reversed(chunks)
    return sign + str(head) + "".join(str(c).zfill(_DIGITS_AT_ONCE) for c in tail)


def float_to_text(value: float) -> str:
    """The shortest text that reads back as the same float, always with a point or exponent."""
    if not math.isfinite(value):
        raise ValueError(f"RMPL has no spelling for the float {value!r}")
    return repr(float(value))


def string_from_text(text: str) -> str:
    r"""Resolve a string token with its quotes: ``\x`` stands for ``x``, as in Common Lisp."""
    return re.sub(r"\\(.)", r"\1", text[1:-1], flags=re.DOTALL)


def string_to_text(value: str) -> str:
    """Quote a string, escaping backslashes and double quotes."""
    return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'


MISSION_EXAMPLE = '["robot", "move-and-water", "plant", "hallway", (0,3600)]'
"""The thesis' one-line mission, in its list form: what every example and hint shows."""

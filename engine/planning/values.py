"""Values of RMPL attributes and literals: symbols, equality, text, slot types, exact seconds.

Owns what a value is and whether a slot's type accepts it; knows no domain, no program, no plan.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction

from grammar import ast
from grammar.symbols import decimal_from_text, integer_to_text

__all__ = ["Symbol", "Value", "Seconds", "exact_seconds", "bound_text", "same_value", "format_value",
           "literal_value", "type_accepts", "type_text", "BUILTIN_TYPES"]


@dataclass(frozen=True, slots=True)
class Symbol:
    """A symbolic value: an object name, a quoted symbol or a keyword (kept with its colon)."""

    name: str

    def __str__(self) -> str:
        return self.name


Value = int | float | bool | str | Symbol


def same_value(a: Value, b: Value) -> bool:
    """Equality of RMPL values: booleans only equal booleans, numbers compare numerically.

    >>> same_value(1, True), same_value(2, 2.0), same_value(Symbol(":tidy"), Symbol(":tidy"))
    (False, True, True)
    """
    if isinstance(a, bool) or isinstance(b, bool):
        return isinstance(a, bool) and isinstance(b, bool) and a == b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return a == b
    return type(a) is type(b) and a == b


def format_value(value: Value) -> str:
    """A value as RMPL writes it.

    >>> format_value(True), format_value(Symbol("plant-1")), format_value("hi")
    ('t', 'plant-1', '"hi"')
    """
    if isinstance(value, bool):
        return "t" if value else "nil"
    if isinstance(value, str):
        return f'"{value}"'
    return str(value)


def literal_value(expression: ast.Expression) -> Value | None:
    """The value of an expression that needs no state (None for an accessor call).

    >>> literal_value(ast.Keyword("tidy")), literal_value(ast.Boolean(False))
    (Symbol(name=':tidy'), False)
    """
    if isinstance(expression, ast.Boolean):
        return expression.value
    if isinstance(expression, (ast.Integer, ast.Float, ast.String)):
        return expression.value
    if isinstance(expression, ast.Keyword):
        return Symbol(":" + expression.name)
    if isinstance(expression, (ast.Quoted, ast.Uninterned, ast.Variable)):
        return Symbol(expression.name)
    return None


_INTEGER_TYPES = {"integer", "fixnum", "bignum"}
_NUMBER_TYPES = {"float", "real", "number", "double-float", "single-float", "rational"}
_BOOLEAN_TYPES = {"boolean"}
_STRING_TYPES = {"string"}
_SYMBOL_TYPES = {"symbol", "keyword"}
_ANY_TYPES = {"t"}
BUILTIN_TYPES = (_INTEGER_TYPES | _NUMBER_TYPES | _BOOLEAN_TYPES | _STRING_TYPES | _SYMBOL_TYPES
                  | _ANY_TYPES)


def type_accepts(slot_type: ast.SlotType | None, value: Value,
                 instance_of: Callable[[Value, str], bool | None] | None = None) -> bool:
    """Whether ``value`` is of the slot's ``:type`` (a missing type accepts everything).

    A class name as type accepts the names of objects of that class or of a subclass:
    ``instance_of(value, type_name)`` answers that (engine.planning.domain.instance_test), None
    when the name is no class; a name no builtin type and no class knows accepts everything.

    >>> type_accepts(ast.SymbolType("integer"), 8070450532247991688)
    True
    >>> type_accepts(ast.SymbolType("integer"), True)
    False
    >>> type_accepts(ast.MemberType((ast.Keyword("tidy"),)), Symbol(":scattered"))
    False
    """
    if slot_type is None:
        return True
    if isinstance(slot_type, ast.MemberType):
        return any(same_value(value, literal_value(v)) for v in slot_type.values
                   if literal_value(v) is not None)
    name = slot_type.name.lower()
    if name in _ANY_TYPES:
        return True
    if name in _INTEGER_TYPES:
        return isinstance(value, int) and not isinstance(value, bool)
    if name in _NUMBER_TYPES:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if name in _BOOLEAN_TYPES:
        return isinstance(value, bool)
    if name in _STRING_TYPES:
        return isinstance(value, str)
    if name in _SYMBOL_TYPES:
        return isinstance(value, Symbol)
    verdict = instance_of(value, name) if instance_of is not None else None
    return True if verdict is None else verdict


def type_text(slot_type: ast.SlotType | None) -> str:
    if slot_type is None:
        return "t"
    if isinstance(slot_type, ast.MemberType):
        return "(member " + " ".join(format_value(literal_value(v)) for v in slot_type.values) + ")"
    return slot_type.name


Seconds = Fraction | float
"""An exact bound in seconds; an open upper bound is ``math.inf`` (the only float)."""


def exact_seconds(value: int | float) -> Fraction:
    """The exact decimal a bound was written as: ``1.1`` is 11/10, not the float nearest it.

    A number parsed from RMPL text keeps its text (``ast.Written``), which is taken as written:
    ``0.29999999999999999`` stays 1e-17 below 0.3. A float made by a program stands for its
    shortest repr, the decimal it was most likely written as.

    >>> exact_seconds(1.1) + exact_seconds(2.2) == exact_seconds(3.3)
    True
    >>> exact_seconds(ast.Written("0.29999999999999999")) < Fraction(3, 10)
    True
    >>> exact_seconds(2 ** 53 + 1) > 2 ** 53
    True
    """
    if isinstance(value, int):
        return Fraction(value)
    if isinstance(value, ast.Written):
        return decimal_from_text(value.text)
    return Fraction(repr(float(value)))


def bound_text(value: Fraction | float) -> str:
    """An exact bound as the decimal it is: ``3.3``, ``9007199254740993``, ``0.001``.

    >>> bound_text(Fraction("0.29999999999999999")), bound_text(math.inf)
    ('0.29999999999999999', 'inf')
    """
    if isinstance(value, float):
        return "inf" if value > 0 else "-inf"
    value = Fraction(value)
    if value.denominator == 1:
        return integer_to_text(value.numerator)
    sign = "-" if value < 0 else ""
    value = abs(value)
    whole, rest = divmod(value.numerator, value.denominator)
    digits = []
    # A decimal's expansion ends: all of it is written (0.29999999999999999 is not 0.3); 12
    # places are plenty for anything else (a shortfall shared by three bounds).
    denominator = value.denominator
    for prime in (2, 5):
        while denominator % prime == 0:
            denominator //= prime
    places = math.inf if denominator == 1 else 12
    while rest and len(digits) < places:
        rest *= 10
        digit, rest = divmod(rest, value.denominator)
        digits.append(str(digit))
    return f"{sign}{integer_to_text(whole)}." + "".join(digits)

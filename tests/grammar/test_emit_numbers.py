"""The emitter writes a number read from RMPL exactly as it was written, and integers of any size.

The oracle is the decimal text itself, read to an exact fraction here (by chunks of digits, as
CPython refuses int() of more than 4,300 at once) without the grammar: a bound written
``0.29999999999999999`` must come back as that number, not as the float nearest it (whose
shortest spelling is ``0.3``).
"""

from __future__ import annotations

import math
from fractions import Fraction

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from grammar import ast
from grammar.emit import emit, emit_expression
from grammar.parse import parse
from grammar.symbols import integer_to_text

DIGITS = "0123456789"


def _exact(text: str) -> Fraction:
    """The exact value of a decimal text such as ``-1.50e-3``."""
    sign = -1 if text.startswith("-") else 1
    mantissa, _, power = text.lstrip("+-").lower().partition("e")
    whole, _, fraction = mantissa.partition(".")
    digits = (whole + fraction) or "0"
    value = 0
    for start in range(0, len(digits), 1000):
        chunk = digits[start:start + 1000]
        value = value * 10 ** len(chunk) + int(chunk)
    return sign * Fraction(value) * Fraction(10) ** (int(power or 0) - len(fraction))

# Short digit strings, and now and then one of about 5,000 digits.
_digits = st.one_of(
    st.text(DIGITS, min_size=1, max_size=25),
    st.builds(lambda head, body: head + body, st.text(DIGITS, min_size=1, max_size=3),
              st.text(DIGITS, min_size=4990, max_size=5000)),
)


@st.composite
def decimal_texts(draw) -> str:
    """An RMPL float token: a sign, digits with a point (either side may be empty, not both)
    or before an exponent, and an exponent that keeps the number finite."""
    sign = draw(st.sampled_from(["", "+", "-"]))
    whole = draw(st.one_of(st.just(""), _digits))
    fraction = draw(st.one_of(st.just(""), _digits))
    if not whole and not fraction:
        whole = "0"
    form = draw(st.sampled_from(["point", "point-exponent"] + (["exponent"] if whole else [])))
    text = sign + whole + ("" if form == "exponent" else "." + fraction)
    if form != "point":
        # Far enough either way to underflow or come near the largest float, never past it.
        power = draw(st.integers(min_value=-len(whole) - len(fraction) - 330,
                                 max_value=300 - len(whole.lstrip("0") or "0")))
        text += draw(st.sampled_from(["e", "E"])) + ("+" if power >= 0 and draw(st.booleans())
                                                     else "") + str(power)
    return text


def _program(text: str) -> str:
    """A program that carries ``text`` as a bound, a reward and an argument."""
    return ("(define-control-program p ()\n"
            f"  (choose (with-choice :reward {text} (go {text}))\n"
            f"    (with-temporal-constraint (simple-temporal :lower-bound {text})\n"
            f"      (delay (simple :upper-bound {text})))))\n")


def _numbers(program: ast.Program) -> list[float]:
    """Every float in the program, where it stands: reward, argument, bounds."""
    found = []
    for node in ast.walk(program.forms[0]):
        if isinstance(node, ast.Float):
            found.append(node.value)
        for name in ("reward", "lower", "upper"):
            value = getattr(node, name, None)
            if isinstance(value, float):
                found.append(value)
    return found


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(decimal_texts())
def test_a_written_number_is_emitted_as_written(text: str):
    if not math.isfinite(float(text)):
        return      # the parser refuses it with its own message (test_parse)
    program = parse(_program(text))
    emitted = emit(program)
    again = parse(emitted)
    assert again == program
    numbers = _numbers(again)
    assert len(numbers) == 4
    for number in numbers:
        assert isinstance(number, ast.Written)
        assert number.text == text
        assert _exact(number.text) == _exact(text)
        assert float(number) == float(text)
    # Stable: the emitted text is a fixed point.
    assert emit(again) == emitted


def test_the_deadline_that_is_not_three_tenths_survives():
    program = parse(_program("0.29999999999999999"))
    emitted = emit(program)
    assert "0.29999999999999999" in emitted and ":upper-bound 0.3)" not in emitted
    bound = _numbers(parse(emitted))[-1]
    assert _exact(bound.text) == Fraction(3, 10) - Fraction(1, 10**17)


def test_the_oracle_reads_decimals():
    assert _exact("-1.50e-3") == Fraction(-3, 2000)
    assert _exact(".5") == _exact("5.e-1") == _exact("+5E-1") == Fraction(1, 2)
    assert _exact("1" * 5000 + "e-4999") == Fraction((10**5000 - 1) // 9, 10**4999)


def test_trailing_zeros_and_signs_are_kept():
    for text in ("1.50", "+2.5e0", "-0.0", ".5", "5.", "1E+3", "007.100"):
        emitted = emit(parse(_program(text)))
        assert all(n.text == text for n in _numbers(parse(emitted))), text


@settings(max_examples=40, deadline=None)
@given(st.integers(min_value=-(10**5000), max_value=10**5000)
       | st.integers(min_value=10**4999, max_value=10**5000 - 1))
def test_integers_of_five_thousand_digits_round_trip(value: int):
    text = emit_expression(ast.Integer(value))
    assert text == integer_to_text(value)
    program = parse(f"(define-control-program p () (go {text}))")
    assert emit(program).count(text) == 1
    call = program.forms[0].body
    assert call.arguments[0].value == value


def test_a_computed_float_is_written_shortest():
    assert emit_expression(ast.Float(0.1 + 0.2)) == "0.30000000000000004"
    assert emit_expression(ast.Float(2.0)) == "2.0"


@pytest.mark.parametrize("text", ["5", "1_000.5", " 1.5", "inf", "nan", "1.5e999"])
def test_a_written_text_that_would_not_read_back_is_refused(text: str):
    with pytest.raises(ValueError, match="does not read back"):
        emit_expression(ast.Float(ast.Written(text)))

"""AST to canonical RMPL text: the only way groundplan writes RMPL.

Layout follows the thesis listings: two-space indentation, a body form's steps one per line, short
forms on one line, closing parentheses gathered at the end of the last line. The text is a pure
function of the AST (spans are ignored), so ``parse(emit(x)) == x`` and emitted files are stable;
a number read from RMPL (``ast.Written``) is written exactly as it was read, digit for digit.
It refuses an AST that could not be read back (a name with a space, a call named ``sequence``).
Nothing here recurses on the depth of the tree: deep nesting is built inside out and laid out with
an explicit stack.
"""

from __future__ import annotations

import math
import re
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from functools import singledispatch
from typing import Any, Callable

from grammar import ast
from grammar.errors import GroundplanError
from grammar.symbols import (
    TERMINALS,
    Word,
    float_to_text,
    integer_to_text,
    is_name,
    is_symbol_text,
    string_to_text,
)

__all__ = ["EmitError", "emit", "emit_form", "emit_expression", "emit_condition"]


class EmitError(GroundplanError, ValueError):
    """A program that RMPL text cannot hold as it is: a name that would read back as a form
    word or not as a name, a number that would not read back as itself."""

WIDTH = 100
_INDENT = "  "
_RESERVED_HEADS = frozenset(w.value for w in Word)
_FLOAT = re.compile(next(t.pattern for t in TERMINALS if t.name == "FLOAT"))


def emit(program: ast.Program) -> str:
    """The canonical text of a whole file: forms separated by a blank line, a final newline.

    Examples
    --------
    >>> from grammar.parse import parse
    >>> text = "(define-control-program go (r) (sequence (:slack t) (move r) (water r)))"
    >>> print(emit(parse(text)), end="")
    (define-control-program go (r)
      (sequence (:slack t)
        (move r)
        (water r)))
    """
    return "\n".join(emit_form(form) for form in program.forms)


def emit_form(form: ast.TopLevel) -> str:
    """The canonical text of one top-level form, ending in a newline."""
    return _render(_inside_out(_top_level, form), 0) + "\n"


def emit_expression(expression: ast.Expression) -> str:
    return _render(_inside_out(_expression, expression), 0)


def emit_condition(condition: ast.Condition) -> str:
    return _render(_inside_out(_condition, condition), 0)


# ---------------------------------------------------------------- building inside out

# The layouts of the nested forms already built for the form being emitted, by node identity. Each
# builder below asks for its children through _built, so that, with the children built first,
# no builder waits on another more than one level down.
_done = threading.local()


def _built(build: Callable[[Any], _Doc], node: Any) -> _Doc:
    memo = getattr(_done, "docs", None)
    if memo is not None and id(node) in memo:
        return memo[id(node)]
    return build(node)


def _inside_out(build: Callable[[Any], _Doc], root: Any) -> _Doc:
    """``build(root)``, after building every nested body, condition and accessor application."""
    memo: dict[int, _Doc] = {}
    _done.docs = memo
    try:
        for node in reversed(list(ast.walk(root))):
            nested = _NESTED.get(type(node))
            if nested is not None:
                memo[id(node)] = nested(node)
        return build(root)
    finally:
        _done.docs = None


# ---------------------------------------------------------------- a small layout engine


@dataclass(frozen=True, slots=True)
class _Form:
    """A parenthesised form: ``head`` on the first line, then ``items`` one per line if broken.

    ``broken`` forces one item per line (body forms, top-level forms); otherwise the form stays on
    one line when it fits in WIDTH.
    """

    head: str
    items: tuple[_Doc, ...] = ()
    broken: bool = False


@dataclass(frozen=True, slots=True)
class _Column:
    """A parenthesised list with no head, its items one under the other: a defclass's slots."""

    items: tuple[_Doc, ...]


_Doc = str | _Form | _Column


def _pieces(doc: _Doc) -> Iterator[str]:
    """The one-line text of ``doc``, piece by piece."""
    stack: list[_Doc] = [doc]
    while stack:
        current = stack.pop()
        if isinstance(current, str):
            yield current
            continue
        items = current.items
        stack.append(")")
        for index in range(len(items) - 1, -1, -1):
            stack.append(items[index])
            if index or isinstance(current, _Form):
                stack.append(" ")
        stack.append("(" if isinstance(current, _Column) else "(" + current.head)


def _flat(doc: _Doc) -> str:
    return "".join(_pieces(doc))


def _fits(doc: _Doc, indent: int) -> bool:
    """Whether ``doc`` may stay on one line: nothing inside must break, and the line is short.

    Stops as soon as the line is too long, so a deep form costs no more than a line's width.
    """
    width = indent
    stack: list[_Doc] = [doc]
    while stack:
        current = stack.pop()
        if isinstance(current, str):
            width += len(current)
        elif isinstance(current, _Column) or current.broken:
            return False
        else:
            # "(" head, a space before each item, ")".
            width += 2 + len(current.head) + len(current.items)
            stack.extend(current.items)
        if width > WIDTH:
            return False
    return True


def _render(doc: _Doc, indent: int) -> str:
    """``doc`` laid out from column ``indent``: on one line when it fits, else one item a line."""
    out: list[str] = []
    stack: list[tuple[_Doc, int] | str] = [(doc, indent)]
    while stack:
        task = stack.pop()
        if isinstance(task, str):
            out.append(task)
            continue
        current, at = task
        if isinstance(current, str):
            out.append(current)
        elif not current.items or _fits(current, at):
            out.append(_flat(current))
        elif isinstance(current, _Column):
            inner = at + 1
            stack.append(")")
            for index in range(len(current.items) - 1, -1, -1):
                stack.append((current.items[index], inner))
                if index:
                    stack.append("\n" + " " * inner)
            stack.append("(")
        else:
            inner = at + len(_INDENT)
            stack.append(")")
            for item in reversed(current.items):
                stack.append((item, inner))
                stack.append("\n" + " " * inner)
            stack.append(f"({current.head}")
    return "".join(out)


# ---------------------------------------------------------------- atoms


def _name(text: str, what: str) -> str:
    if not is_name(text):
        raise EmitError(f"{what} {text!r} cannot be written as an RMPL name")
    return text


def _head(text: str, what: str) -> str:
    if text in _RESERVED_HEADS:
        raise EmitError(f"{what} {text!r} would read back as the form word {text}")
    return _name(text, what)


def _symbol(prefix: str, text: str, what: str) -> str:
    if not is_symbol_text(text):
        raise EmitError(f"{what} {text!r} cannot be written after {prefix!r}")
    return prefix + text


def _number(value: int | float) -> str:
    if isinstance(value, bool):
        raise EmitError(f"{value!r} is not a number")
    return integer_to_text(value) if isinstance(value, int) else _float(value)


def _float(value: float) -> str:
    """A number read from RMPL as it was written (the engine takes its exact value from the
    text: ``0.29999999999999999`` is not 0.3), any other float as its shortest text."""
    if not isinstance(value, ast.Written):
        return float_to_text(value)
    if _FLOAT.fullmatch(value.text) is None or not math.isfinite(value):
        raise EmitError(f"the number text {value.text!r} does not read back as an RMPL float")
    return value.text


def _options(pairs: list[tuple[str, str | None]]) -> list[str]:
    return [part for name, text in pairs if text is not None for part in (f":{name}", text)]


def _number_or_none(value: int | float | None) -> str | None:
    return None if value is None else _number(value)


def _boolean(value: bool) -> str:
    return Word.TRUE.value if value else Word.FALSE.value


# ---------------------------------------------------------------- expressions and conditions


@singledispatch
def _expression(node) -> _Doc:
    raise TypeError(f"not an RMPL expression: {node!r}")


@_expression.register
def _(node: ast.Variable) -> _Doc:
    return _name(node.name, "variable")


@_expression.register
def _(node: ast.Integer) -> _Doc:
    return _number(node.value)


@_expression.register
def _(node: ast.Float) -> _Doc:
    return _float(node.value)


@_expression.register
def _(node: ast.String) -> _Doc:
    return string_to_text(node.value)


@_expression.register
def _(node: ast.Keyword) -> _Doc:
    return _symbol(":", node.name, "keyword")


@_expression.register
def _(node: ast.Quoted) -> _Doc:
    return _symbol("'", node.name, "quoted symbol")


@_expression.register
def _(node: ast.Uninterned) -> _Doc:
    return _symbol("#:", node.name, "symbol")


@_expression.register
def _(node: ast.Boolean) -> _Doc:
    return _boolean(node.value)


@_expression.register
def _(node: ast.Application) -> _Doc:
    return _Form(_head(node.function, "accessor"), tuple(_built(_expression, a) for a in node.arguments))


@singledispatch
def _condition(node) -> _Doc:
    raise TypeError(f"not an RMPL condition: {node!r}")


@_condition.register
def _(node: ast.Conjunction) -> _Doc:
    return _Form(Word.AND, tuple(_built(_condition, c) for c in node.items))


@_condition.register
def _(node: ast.Disjunction) -> _Doc:
    return _Form(Word.OR, tuple(_built(_condition, c) for c in node.items))


@_condition.register
def _(node: ast.Negation) -> _Doc:
    return _Form(Word.NOT, (_built(_condition, node.item),))


@_condition.register
def _(node: ast.Equality) -> _Doc:
    return _Form(Word.EQUALS, (_built(_expression, node.left), _built(_expression, node.right)))


@_condition.register
def _(node: ast.Timed) -> _Doc:
    return _Form(node.when.value, (_built(_condition, node.condition),))


def _option_value(value) -> _Doc:
    if isinstance(value, ast.MemberType):
        return _Form(Word.MEMBER, tuple(_expression(v) for v in value.values))
    if isinstance(value, ast.SymbolType):
        return _name(value.name, "type")
    if isinstance(value, _CONDITION_TYPES):
        return _built(_condition, value)
    return _built(_expression, value)


_CONDITION_TYPES = (ast.Conjunction, ast.Disjunction, ast.Negation, ast.Equality, ast.Timed)

# ---------------------------------------------------------------- durations and bodies


def _duration(node: ast.Duration) -> list[_Doc]:
    simple = _Form(Word.SIMPLE, tuple(_options([
        ("lower-bound", _number_or_none(node.lower)),
        ("upper-bound", _number_or_none(node.upper)),
        ("min-observation-delay", _number_or_none(node.min_observation_delay)),
        ("max-observation-delay", _number_or_none(node.max_observation_delay)),
    ])))
    return [simple, *(_options([("contingent", "t")]) if node.contingent else [])]


def _slack_head(word: Word, slack: bool | None) -> str:
    return word.value if slack is None else f"{word} (:slack {_boolean(slack)})"


@singledispatch
def _body(node) -> _Doc:
    raise TypeError(f"not an RMPL body form: {node!r}")


@_body.register
def _(node: ast.Call) -> _Doc:
    return _Form(_head(node.program, "program"), tuple(_built(_expression, a) for a in node.arguments))


@_body.register
def _(node: ast.Sequence) -> _Doc:
    return _Form(_slack_head(Word.SEQUENCE, node.slack), tuple(_built(_body, s) for s in node.steps),
                 broken=bool(node.steps))


@_body.register
def _(node: ast.Parallel) -> _Doc:
    return _Form(_slack_head(Word.PARALLEL, node.slack), tuple(_built(_body, b) for b in node.branches),
                 broken=bool(node.branches))


@_body.register
def _(node: ast.Choose) -> _Doc:
    return _Form(Word.CHOOSE, tuple(_built(_alternative, a) for a in node.alternatives),
                 broken=True)


def _alternative(node: ast.Alternative) -> _Doc:
    if node.reward is None and node.guard is None:
        return _built(_body, node.body)
    options: list[_Doc] = []
    if node.reward is not None:
        options += [":reward", _number(node.reward)]
    if node.guard is not None:
        options += [":guard", _built(_condition, node.guard)]
    head = " ".join([Word.WITH_CHOICE.value, *(_flat(o) for o in options)])
    return _Form(head, (_built(_body, node.body),))


@_body.register
def _(node: ast.WithTemporalConstraint) -> _Doc:
    bounds = _Form(Word.SIMPLE_TEMPORAL, tuple(_options([
        ("lower-bound", _number_or_none(node.lower)),
        ("upper-bound", _number_or_none(node.upper)),
    ])))
    return _Form(f"{Word.WITH_TEMPORAL_CONSTRAINT} {_flat(bounds)}", (_built(_body, node.body),),
                 broken=True)


@_body.register
def _(node: ast.Delay) -> _Doc:
    return _Form(Word.DELAY, tuple(_duration(node.duration)))


# ---------------------------------------------------------------- top-level forms


def _names(names: tuple[str, ...], what: str) -> str:
    return "(" + " ".join(_name(n, what) for n in names) + ")"


@singledispatch
def _top_level(node) -> _Doc:
    raise TypeError(f"not an RMPL top-level form: {node!r}")


@_top_level.register
def _(node: ast.DefPackage) -> _Doc:
    options = tuple(
        _Form(_symbol(":", o.name, "package option"), tuple(_expression(v) for v in o.values))
        for o in node.options
    )
    return _Form(f"{Word.DEFPACKAGE} {_symbol('#:', node.name, 'package')}", options)


@_top_level.register
def _(node: ast.InPackage) -> _Doc:
    return _Form(f"{Word.IN_PACKAGE} {_symbol('#:', node.name, 'package')}")


@_top_level.register
def _(node: ast.DefClass) -> _Doc:
    head = f"{Word.DEFCLASS} {_name(node.name, 'class')} {_names(node.superclasses, 'class')}"
    slots = _Column(tuple(_slot(s) for s in node.slots)) if node.slots else "()"
    options = tuple(_Form(_symbol(":", o.name, "class option"), (_expression(o.value),))
                    for o in node.options)
    return _Form(head, (slots, *options), broken=True)


def _slot(node: ast.Slot) -> _Doc:
    options = _options([
        ("initform", None if node.initform is None else _flat(_expression(node.initform))),
        ("initarg", None if node.initarg is None else _symbol(":", node.initarg, "initarg")),
        ("type", None if node.type is None else _flat(_option_value(node.type))),
        ("accessor", None if node.accessor is None else _name(node.accessor, "accessor")),
        ("documentation", None if node.documentation is None
         else string_to_text(node.documentation)),
    ])
    pairs = tuple(f"{options[i]} {options[i + 1]}" for i in range(0, len(options), 2))
    return _Form(_name(node.name, "slot"), pairs, broken=len(pairs) > 1)


@_top_level.register
def _(node: ast.ControlProgram) -> _Doc:
    head = f"{Word.DEFINE_CONTROL_PROGRAM} {_name(node.name, 'program')} " + _names(
        node.parameters, "parameter")
    items: list[_Doc] = []
    if node.documentation is not None:
        items.append(string_to_text(node.documentation))
    if isinstance(node.body, ast.Primitive):
        items.append(_primitive(node.body))
    else:
        items.append(_built(_body, node.body))
    return _Form(head, tuple(items), broken=True)


def _primitive(node: ast.Primitive) -> _Doc:
    clauses: list[_Doc] = []
    if node.requires is not None:
        clauses.append(_Form(Word.REQUIRES, (_built(_condition, node.requires),)))
    if node.effect is not None:
        clauses.append(_Form(Word.EFFECT, (_built(_condition, node.effect),)))
    if node.duration is not None:
        clauses.append(_Form(Word.DURATION, tuple(_duration(node.duration))))
    return _Form(f"{Word.DECLARE} ({Word.PRIMITIVE})", tuple(clauses), broken=bool(clauses))


@_top_level.register
def _(node: ast.InitialState) -> _Doc:
    head = f"{Word.DEFINE_INITIAL_STATE} {_name(node.name, 'initial state')} " + _names(
        node.parameters, "parameter")
    objects = _Form(Word.OBJECTS, tuple(_object(o) for o in node.objects),
                    broken=bool(node.objects))
    return _Form(head, (objects,), broken=True)


def _object(node: ast.ObjectDefinition) -> _Doc:
    initargs = tuple(f"{_symbol(':', arg.name, 'initarg')} {_flat(_expression(arg.value))}"
                     for arg in node.initargs)
    instance = _Form(f"{Word.MAKE_INSTANCE} {_symbol(chr(39), node.class_name, 'class')}",
                     initargs)
    return _Form(_name(node.name, "object"), (instance,))


# The nested forms built inside out before their parents (see _inside_out).
_NESTED: dict[type, Callable[[Any], _Doc]] = {
    **{kind: _body for kind in (ast.Sequence, ast.Parallel, ast.Choose,
                                ast.WithTemporalConstraint)},
    **{kind: _condition for kind in _CONDITION_TYPES},
    ast.Alternative: _alternative,
    ast.Application: _expression,
}

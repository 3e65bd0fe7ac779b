"""The RMPL abstract syntax: one frozen dataclass per form, each with the span it came from.

This is all the engine ever sees of RMPL text. Beyond the nodes it holds small derived views, a
plain-data view for JSON (``to_data``) and the walkers over a tree (``walk``, ``bodies``, ``calls``,
``expressions``, ``equalities``), iterative so that no nesting depth can overflow Python's stack.
It knows nothing of parsing or emitting. Spans are excluded from equality, so
``parse(emit(x)) == x`` compares meaning, not layout.
"""

from __future__ import annotations

import enum
from collections.abc import Iterator
from dataclasses import dataclass, field, fields, is_dataclass
from functools import lru_cache
from typing import Any, Union

from grammar.errors import GroundplanError
from grammar.symbols import integer_to_text

__all__ = [
    "JSON_NESTING_LIMIT",
    "NestingError",
    "Span",
    "NO_SPAN",
    "Variable",
    "Integer",
    "Float",
    "Written",
    "String",
    "Keyword",
    "Quoted",
    "Uninterned",
    "Boolean",
    "Application",
    "Expression",
    "Conjunction",
    "Disjunction",
    "Negation",
    "Equality",
    "When",
    "Timed",
    "Condition",
    "Duration",
    "Call",
    "Sequence",
    "Parallel",
    "Alternative",
    "Choose",
    "WithTemporalConstraint",
    "Delay",
    "Body",
    "Primitive",
    "ControlProgram",
    "SymbolType",
    "MemberType",
    "SlotType",
    "Slot",
    "ClassOption",
    "DefClass",
    "PackageOption",
    "DefPackage",
    "InPackage",
    "InitArg",
    "ObjectDefinition",
    "InitialState",
    "TopLevel",
    "Program",
    "Node",
    "to_data",
    "walk",
    "bodies",
    "calls",
    "expressions",
    "equalities",
]


@dataclass(frozen=True, slots=True)
class Span:
    """Where a form stands in its file: 1-based lines and columns, the end exclusive."""

    file: str
    line: int
    column: int
    end_line: int
    end_column: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.column}"


NO_SPAN = Span("<built>", 0, 0, 0, 0)


def _span() -> Span:
    return field(default=NO_SPAN, compare=False, repr=False)


# ---------------------------------------------------------------- expressions


@dataclass(frozen=True, slots=True)
class Variable:
    """A bare symbol: a parameter, an object name or an enumeration value."""

    name: str
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class Integer:
    """An integer of any size; place ids are 64-bit and must survive exactly."""

    value: int
    span: Span = _span()


class Written(float):
    """A number read from RMPL text, keeping its text: the float is the binary number nearest
    it, ``text`` the decimal as written (``0.29999999999999999`` is not 0.3), from which the
    engine takes the exact value. It compares and hashes as the float."""

    __slots__ = ("text",)

    def __new__(cls, text: str) -> Written:
        number = super().__new__(cls, text)
        number.text = text
        return number

    def __getnewargs__(self) -> tuple[str]:
        return (self.text,)


@dataclass(frozen=True, slots=True)
class Float:
    """A number with a point or an exponent; parsed ones are ``Written`` (their text kept)."""

    value: float
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class String:
    """A string literal, escapes already resolved."""

    value: str
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class Keyword:
    """``:name``; ``name`` is stored without the colon."""

    name: str
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class Quoted:
    """``'name``, a quoted symbol such as the class in ``(make-instance 'plant)``."""

    name: str
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class Uninterned:
    """``#:name``, as package names are written."""

    name: str
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class Boolean:
    """``t`` or ``nil``."""

    value: bool
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class Application:
    """An accessor applied to arguments, ``(location plant)``."""

    function: str
    arguments: tuple[Expression, ...]
    span: Span = _span()


Expression = Union[
    Variable, Integer, Float, String, Keyword, Quoted, Uninterned, Boolean, Application
]

# ---------------------------------------------------------------- conditions


@dataclass(frozen=True, slots=True)
class Conjunction:
    items: tuple[Condition, ...]
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class Disjunction:
    items: tuple[Condition, ...]
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class Negation:
    item: Condition
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class Equality:
    """``(= left right)``; either side may be an attribute, so two attributes may be compared."""

    left: Expression
    right: Expression
    span: Span = _span()


class When(enum.Enum):
    """The part of an episode a timed condition speaks of."""

    OVER_ALL = "over :all"
    AT_START = "at :start"
    AT_END = "at :end"


@dataclass(frozen=True, slots=True)
class Timed:
    """``(over :all C)``, ``(at :start C)`` or ``(at :end C)``."""

    when: When
    condition: Condition
    span: Span = _span()


Condition = Union[Conjunction, Disjunction, Negation, Equality, Timed]

# ---------------------------------------------------------------- durations and bodies


@dataclass(frozen=True, slots=True)
class Duration:
    """``(simple :lower-bound L :upper-bound U ...)`` with its flags; a missing bound is None."""

    lower: int | float | None = None
    upper: int | float | None = None
    min_observation_delay: int | float | None = None
    max_observation_delay: int | float | None = None
    contingent: bool = False
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class Call:
    """A call of a control program, ``(move robot (location plant))``."""

    program: str
    arguments: tuple[Expression, ...]
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class Sequence:
    """Steps one after another; ``slack`` is the ``(:slack t|nil)`` option, None when absent."""

    steps: tuple[Body, ...]
    slack: bool | None = None
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class Parallel:
    """Branches that fork together and join together; ``slack`` as in Sequence."""

    branches: tuple[Body, ...]
    slack: bool | None = None
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class Alternative:
    """One branch of a ``choose``; a reward or guard is written ``(with-choice ...)``."""

    body: Body
    reward: int | float | None = None
    guard: Condition | None = None
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class Choose:
    alternatives: tuple[Alternative, ...]
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class WithTemporalConstraint:
    """``(with-temporal-constraint (simple-temporal :lower-bound L :upper-bound U) BODY)``."""

    body: Body
    lower: int | float | None = None
    upper: int | float | None = None
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class Delay:
    """A wait with no activity."""

    duration: Duration
    span: Span = _span()


Body = Union[Call, Sequence, Parallel, Choose, WithTemporalConstraint, Delay]


@dataclass(frozen=True, slots=True)
class Primitive:
    """What ``(declare (primitive) ...)`` says of a program: requirements, effects, duration."""

    requires: Condition | None = None
    effect: Condition | None = None
    duration: Duration | None = None
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class ControlProgram:
    """``define-control-program``: a primitive (``body`` is a Primitive) or a composite."""

    name: str
    parameters: tuple[str, ...]
    body: Primitive | Body
    documentation: str | None = None
    span: Span = _span()

    @property
    def is_primitive(self) -> bool:
        return isinstance(self.body, Primitive)


# ---------------------------------------------------------------- classes


@dataclass(frozen=True, slots=True)
class SymbolType:
    """A named slot type such as ``integer`` or ``boolean``."""

    name: str
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class MemberType:
    """``(member a b ...)``: one of the listed values."""

    values: tuple[Expression, ...]
    span: Span = _span()


SlotType = Union[SymbolType, MemberType]


@dataclass(frozen=True, slots=True)
class Slot:
    name: str
    initform: Expression | None = None
    initarg: str | None = None
    type: SlotType | None = None
    accessor: str | None = None
    documentation: str | None = None
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class ClassOption:
    """A class option after the slots, such as ``(:documentation "...")``."""

    name: str
    value: Expression
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class DefClass:
    name: str
    superclasses: tuple[str, ...]
    slots: tuple[Slot, ...]
    options: tuple[ClassOption, ...] = ()
    span: Span = _span()


# ---------------------------------------------------------------- packages and initial states


@dataclass(frozen=True, slots=True)
class PackageOption:
    """``(:use #:cl)`` and the like; the values are kept as written."""

    name: str
    values: tuple[Expression, ...]
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class DefPackage:
    name: str
    options: tuple[PackageOption, ...] = ()
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class InPackage:
    name: str
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class InitArg:
    """``:location 8070450532247991688`` inside a make-instance; ``name`` without the colon."""

    name: str
    value: Expression
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class ObjectDefinition:
    """``(plant-1 (make-instance 'plant :location 807...))``."""

    name: str
    class_name: str
    initargs: tuple[InitArg, ...]
    span: Span = _span()


@dataclass(frozen=True, slots=True)
class InitialState:
    name: str
    parameters: tuple[str, ...]
    objects: tuple[ObjectDefinition, ...]
    span: Span = _span()


TopLevel = Union[DefPackage, InPackage, DefClass, ControlProgram, InitialState]


@dataclass(frozen=True, slots=True)
class Program:
    """One RMPL file: its top-level forms in order."""

    forms: tuple[TopLevel, ...]
    file: str = field(default="<string>", compare=False)

    @property
    def classes(self) -> tuple[DefClass, ...]:
        return tuple(f for f in self.forms if isinstance(f, DefClass))

    @property
    def control_programs(self) -> tuple[ControlProgram, ...]:
        return tuple(f for f in self.forms if isinstance(f, ControlProgram))

    @property
    def initial_states(self) -> tuple[InitialState, ...]:
        return tuple(f for f in self.forms if isinstance(f, InitialState))


JSON_NESTING_LIMIT = 200
"""How many forms deep the JSON view goes: json's encoder recurses on Python's stack."""


class NestingError(GroundplanError, ValueError):
    """A program nested deeper than its JSON view can hold; ``span`` is the form at the limit."""

    def __init__(self, span: Span) -> None:
        self.span = span
        super().__init__(
            f"{span.file}:{span.line}:{span.column}: error: the program nests more than "
            f"{JSON_NESTING_LIMIT} forms deep here, the most its JSON view holds "
            "(parse, emit and plan take any depth)")


def to_data(node: Any) -> Any:
    """A JSON-ready view of an AST node: dicts tagged with ``"form"``, spans as a small dict.

    Integers too long for ``json`` (more than 4,000 digits) are written as their digits in a
    string. A tree more than ``JSON_NESTING_LIMIT`` forms deep raises NestingError.

    >>> to_data(Call("water", (Variable("robot-1"), Integer(8070450532247991688))))["arguments"]
    [{'form': 'Variable', 'name': 'robot-1'}, {'form': 'Integer', 'value': 8070450532247991688}]
    """
    return _data(node, 0, NO_SPAN)


def _data(node: Any, depth: int, where: Span) -> Any:
    if isinstance(node, Span):
        if node is NO_SPAN:
            return None
        return {"file": node.file, "line": node.line, "column": node.column,
                "end_line": node.end_line, "end_column": node.end_column}
    if isinstance(node, enum.Enum):
        return node.value
    if isinstance(node, tuple):
        return [_data(item, depth, where) for item in node]
    if is_dataclass(node):
        span = getattr(node, "span", NO_SPAN)
        where = where if span is NO_SPAN else span
        if depth >= JSON_NESTING_LIMIT:
            raise NestingError(where)
        data: dict[str, Any] = {"form": type(node).__name__}
        for f in fields(node):
            value = getattr(node, f.name)
            if isinstance(value, Span) and value is NO_SPAN:
                continue
            data[f.name] = _data(value, depth + 1, where)
        return data
    if isinstance(node, int) and not isinstance(node, bool) and abs(node) >= _JSON_INTEGER_LIMIT:
        return integer_to_text(node)
    return node


_JSON_INTEGER_LIMIT = 10**4000


# ---------------------------------------------------------------- walking a tree

Node = Union[Expression, Condition, Duration, Body, Alternative, Primitive, ControlProgram, SlotType,
             Slot, ClassOption, DefClass, PackageOption, DefPackage, InPackage, InitArg,
             ObjectDefinition, InitialState, Program]


@lru_cache(maxsize=None)
def _child_fields(kind: type) -> tuple[str, ...]:
    return tuple(f.name for f in fields(kind) if f.name not in ("span", "file"))


def _children(node: Any) -> list[Any]:
    """The nodes directly inside ``node``, in source order.

    Fields give the written order (the order emit writes); where every child was read from text,
    their spans give the order of that text, which may differ for options ("(with-choice :guard C
    BODY)" has the guard first, a slot's options come in any order).
    """
    found: list[Any] = []
    for name in _child_fields(type(node)):
        value = getattr(node, name)
        if isinstance(value, tuple):
            found.extend(v for v in value if is_dataclass(v))
        elif is_dataclass(value):
            found.append(value)
    spans = [getattr(child, "span", NO_SPAN) for child in found]
    if len(found) > 1 and all(span is not NO_SPAN for span in spans):
        order = sorted(range(len(found)), key=lambda i: (spans[i].line, spans[i].column))
        found = [found[i] for i in order]
    return found


def walk(node: Node) -> Iterator[Node]:
    """``node`` and every node inside it: depth first, each before what it holds, in source order.

    Spans are not nodes; names and numbers are fields, not nodes.

    Examples
    --------
    >>> call = Call("move", (Variable("r"), Application("location", (Variable("p"),))))
    >>> [type(n).__name__ for n in walk(Sequence((call, Delay(Duration(1)))))]
    ['Sequence', 'Call', 'Variable', 'Application', 'Variable', 'Delay', 'Duration']
    """
    stack = [node]
    while stack:
        current = stack.pop()
        yield current
        stack.extend(reversed(_children(current)))


def bodies(body: Body) -> Iterator[Body]:
    """``body`` and every body form inside it (steps, branches, alternatives), outermost first.

    >>> steps = Sequence((Call("a", ()), Parallel((Call("b", ()), Call("c", ())))))
    >>> [b.program if isinstance(b, Call) else type(b).__name__ for b in bodies(steps)]
    ['Sequence', 'a', 'Parallel', 'b', 'c']
    """
    stack: list[Body] = [body]
    while stack:
        current = stack.pop()
        yield current
        if isinstance(current, Sequence):
            stack.extend(reversed(current.steps))
        elif isinstance(current, Parallel):
            stack.extend(reversed(current.branches))
        elif isinstance(current, Choose):
            stack.extend(reversed([a.body for a in current.alternatives]))
        elif isinstance(current, WithTemporalConstraint):
            stack.append(current.body)


def calls(body: Body) -> Iterator[Call]:
    """Every call in a body, in the order it is written (a guard's conditions are not bodies).

    >>> [c.program for c in calls(Choose((Alternative(Call("a", ())), Alternative(Call("b", ())))))]
    ['a', 'b']
    """
    return (b for b in bodies(body) if isinstance(b, Call))


def expressions(node: Condition | Call | Expression) -> Iterator[Application]:
    """Every accessor application inside a condition, a call or an expression, outermost first.

    Bare values (variables, numbers) are not yielded: these are the attribute reads, which is what
    the checks need. A body other than a call yields nothing (walk it with ``calls``).

    >>> condition = Equality(Application("location", (Application("owner", (Variable("p"),)),)),
    ...                      Variable("x"))
    >>> [a.function for a in expressions(Negation(condition))]
    ['location', 'owner']
    """
    stack: list[Any] = [node]
    while stack:
        current = stack.pop()
        if isinstance(current, (Conjunction, Disjunction)):
            stack.extend(reversed(current.items))
        elif isinstance(current, Negation):
            stack.append(current.item)
        elif isinstance(current, Timed):
            stack.append(current.condition)
        elif isinstance(current, Equality):
            stack.extend((current.right, current.left))
        elif isinstance(current, Application):
            yield current
            stack.extend(reversed(current.arguments))
        elif isinstance(current, Call):
            stack.extend(reversed(current.arguments))


def equalities(node: Condition) -> Iterator[Equality]:
    """Every ``(= a b)`` inside a condition, in the order it is written.

    >>> first, second = Equality(Variable("a"), Boolean(True)), Equality(Variable("b"), Integer(1))
    >>> list(equalities(Conjunction((Negation(first), Timed(When.AT_END, second))))) == [first, second]
    True
    """
    stack: list[Any] = [node]
    while stack:
        current = stack.pop()
        if isinstance(current, Equality):
            yield current
        elif isinstance(current, (Conjunction, Disjunction)):
            stack.extend(reversed(current.items))
        elif isinstance(current, Negation):
            stack.append(current.item)
        elif isinstance(current, Timed):
            stack.append(current.condition)

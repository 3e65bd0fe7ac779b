"""RMPL text to AST: the one place RMPL is read, and the one error boundary of that reading.

The Lark LALR parser builds the AST as it reduces (an inline transformer, for speed), taking spans
from the tokens, which grammar/lexer.py reads; a text that lexer or the parser rejects is read
again with Lark's contextual lexer, so that every error is the one Lark's lexer gives. Every
failure leaves as an RMPLSyntaxError naming file:line:col; grammar/diagnose.py finds the words for
Lark's failures. It does not check meaning across forms (unknown classes, arity): that is
engine.planning.domain's work. It runs a little over 600 lines because the transformer is one
class, one method per rule of rmpl.lark, kept together.
"""

from __future__ import annotations

import math

import functools
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

from lark import Lark, Token, Transformer
from lark.exceptions import UnexpectedInput, VisitError

from grammar import ast
from grammar.diagnose import BODY_WORDS, explain
from grammar.errors import GroundplanError, RMPLSyntaxError
from grammar.lexer import RMPLLexer, Unlexable
from grammar.symbols import (
    CHOICE_OPTIONS,
    DURATION_FLAGS,
    SIMPLE_OPTIONS,
    SLOT_OPTIONS,
    STEP_OPTIONS,
    TEMPORAL_OPTIONS,
    TERMINALS,
    Word,
    integer_from_text,
    string_from_text,
)
from grammar.words import one_of, suggest

__all__ = ["parse", "parse_file", "GRAMMAR", "FormWordsAsNames", "MAX_FILE_BYTES",
           "RMPLTooLargeError"]

MAX_FILE_BYTES = 8_000_000
"""The largest RMPL file parse_file reads: the parser goes at about 2 MB/s of CPU (bench row
parse-initial-state), and what a larger file holds would take minutes to ground and plan with no
word; it is refused up front instead."""


class RMPLTooLargeError(GroundplanError, ValueError):
    """An RMPL file larger than MAX_FILE_BYTES."""


def parse(text: str, file: str = "<string>") -> ast.Program:
    """Parse RMPL text into a Program.

    Parameters
    ----------
    text
        The whole text of one RMPL file.
    file
        The name errors and spans report.

    Raises
    ------
    RMPLSyntaxError
        On any text that is not a valid program.

    Examples
    --------
    >>> program = parse("(define-control-program wait () (delay (simple :lower-bound 1)))")
    >>> program.control_programs[0].body
    Delay(duration=Duration(lower=1, upper=None, min_observation_delay=None, \
max_observation_delay=None, contingent=False))
    """
    with _lock:
        try:
            return _run(_parser, text, file)
        except (Unlexable, UnexpectedInput):
            pass   # read again by Lark's own lexer below: the error and its diagnostic are Lark's
        try:
            return _run(_lark_lexed(), text, file)
        except UnexpectedInput as error:
            raise explain(error, text, file) from None


def _run(parser: Lark, text: str, file: str) -> ast.Program:
    _builder.reset(file, text)
    try:
        return parser.parse(text)
    except VisitError as error:
        if isinstance(error.orig_exc, RMPLSyntaxError):
            raise error.orig_exc from None
        raise


def parse_file(path: str | Path) -> ast.Program:
    """Read and parse one RMPL file; bytes that are not UTF-8 are a syntax error too.

    Raises RMPLTooLargeError, before reading, for a file of more than MAX_FILE_BYTES.
    """
    path = Path(path)
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise RMPLTooLargeError(
            f"{path}: error: the file is {size / 1e6:.1f} MB; groundplan reads RMPL files of up "
            f"to {MAX_FILE_BYTES / 1e6:g} MB (larger ones take minutes to parse and plan): split it, or give "
            "a large initial state fewer objects")
    data = path.read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as error:
        before = data[: error.start].decode("utf-8", errors="replace")
        line = before.count("\n") + 1
        column = len(before) - (before.rfind("\n") + 1) + 1
        source = data.decode("utf-8", errors="replace").splitlines()[line - 1]
        raise RMPLSyntaxError(
            f"byte 0x{data[error.start]:02x} is not UTF-8 text",
            str(path), line, column, source,
            hint="save the file as UTF-8",
        ) from None
    return parse(text, str(path))


# ---------------------------------------------------------------- building the AST


@dataclass(frozen=True, slots=True)
class _Option:
    """``:name value`` inside a form, before we know which form takes it."""

    name: str
    value: Any
    token: Token


@dataclass(frozen=True, slots=True)
class _OptionList:
    """``(:slack t ...)`` where a sequence, parallel or choose may begin."""

    options: tuple[_Option, ...]
    span: ast.Span


@dataclass(frozen=True, slots=True)
class _Clause:
    """``(requires ...)``, ``(effect ...)`` or ``(duration ...)`` of a primitive program."""

    word: Word
    value: Any
    span: ast.Span


@dataclass(frozen=True, slots=True)
class _Declare:
    items: tuple[Any, ...]
    span: ast.Span


@dataclass(frozen=True, slots=True)
class _Names:
    names: tuple[str, ...]
    span: ast.Span


@dataclass(frozen=True, slots=True)
class _Doc:
    text: str


@dataclass(frozen=True, slots=True)
class _Simple:
    options: tuple[_Option, ...]
    span: ast.Span


_EXPRESSIONS = (
    ast.Variable, ast.Integer, ast.Float, ast.String, ast.Keyword, ast.Quoted, ast.Uninterned,
    ast.Boolean, ast.Application,
)
_CONDITIONS = (ast.Conjunction, ast.Disjunction, ast.Negation, ast.Equality, ast.Timed)
_BODIES = (ast.Call, ast.Sequence, ast.Parallel, ast.Choose, ast.WithTemporalConstraint, ast.Delay)
_NUMBERS = (ast.Integer, ast.Float)


class _Builder(Transformer):
    """One method per grammar rule; each returns AST nodes (or the private pieces above)."""

    def __init__(self) -> None:
        super().__init__()
        self.file = "<string>"
        self.lines: list[str] = []

    def reset(self, file: str, text: str) -> None:
        self.file = file
        self._text = text
        self.lines = []

    # -- places and errors

    def span(self, first: Token, last: Token) -> ast.Span:
        return ast.Span(self.file, first.line, first.column, last.end_line, last.end_column)

    def token_span(self, token: Token) -> ast.Span:
        return self.span(token, token)

    def fail(self, message: str, where: ast.Span | Token, *, expected: str = "", hint: str = ""):
        if not self.lines:
            self.lines = self._text.splitlines() or [""]
        line, column = where.line, where.column
        if isinstance(where, Token):
            width = len(str(where)) if where.end_line == where.line else 1
        elif where.end_line == where.line:
            width = where.end_column - where.column
        else:
            width = 1
        source = self.lines[line - 1] if 0 < line <= len(self.lines) else ""
        raise RMPLSyntaxError(message, self.file, line, column, source,
                              width=width, expected=expected, hint=hint)

    def options(self, options: Iterable[_Option], allowed: tuple[str, ...], form: str,
                hints: dict[str, str] | None = None) -> dict[str, _Option]:
        """Check a form's options: each known, none twice. Returns them by name."""
        seen: dict[str, _Option] = {}
        for option in options:
            if option.name in seen:
                first = seen[option.name].token
                self.fail(f"duplicate option :{option.name} in {form}", option.token,
                          hint=f"it was already given at line {first.line}, column {first.column}; "
                               f"keep one")
            if option.name not in allowed:
                hint = (hints or {}).get(option.name) or suggest(
                    option.name, allowed, shown=":{}")
                self.fail(f"unknown option :{option.name} in {form}", option.token,
                          expected=one_of([f":{a}" for a in allowed]), hint=hint)
            seen[option.name] = option
        return seen

    def number(self, option: _Option | None) -> int | float | None:
        if option is None:
            return None
        if not isinstance(option.value, _NUMBERS):
            self.fail(f"option :{option.name} takes a number", option.token,
                      hint=f"write it as :{option.name} 5")
        return option.value.value

    def flag(self, option: _Option | None) -> bool | None:
        if option is None:
            return None
        value = option.value
        if isinstance(value, ast.Boolean):
            return value.value
        if isinstance(value, ast.Keyword) and value.name in ("t", "nil"):
            self.fail(f"option :{option.name} takes t or nil, not :{value.name}", value.span,
                      hint=f"write :{option.name} {value.name} (no colon before {value.name})")
        self.fail(f"option :{option.name} takes t or nil", option.token,
                  hint=f"write :{option.name} t or :{option.name} nil")

    def expression(self, value: Any, where: ast.Span | Token, what: str) -> ast.Expression:
        if not isinstance(value, _EXPRESSIONS):
            self.fail(f"{what} must be a value such as 5, t, :key or (location plant)", where)
        return value

    # -- values

    def variable(self, c):
        return ast.Variable(str(c[0]), self.token_span(c[0]))

    def integer(self, c):
        return ast.Integer(integer_from_text(c[0]), self.token_span(c[0]))

    def float(self, c):
        value = ast.Written(str(c[0]))
        if not math.isfinite(value):
            self.fail(f"{c[0]} is beyond the largest float, about 1.8e308", c[0],
                      hint="write a smaller number")
        return ast.Float(value, self.token_span(c[0]))

    def string(self, c):
        return ast.String(string_from_text(c[0]), self.token_span(c[0]))

    def keyword(self, c):
        return ast.Keyword(c[0][1:], self.token_span(c[0]))

    def quoted(self, c):
        return ast.Quoted(c[0][1:], self.token_span(c[0]))

    def uninterned(self, c):
        return ast.Uninterned(c[0][2:], self.token_span(c[0]))

    def true(self, c):
        return ast.Boolean(True, self.token_span(c[0]))

    def false(self, c):
        return ast.Boolean(False, self.token_span(c[0]))

    def application(self, c):
        lpar, name, *arguments, rpar = c
        return ast.Application(str(name), tuple(arguments), self.span(lpar, rpar))

    def option(self, c):
        keyword, value = c
        return _Option(keyword[1:], value, keyword)

    def member_type(self, c):
        lpar, *values, rpar = c
        return ast.MemberType(tuple(values), self.span(lpar, rpar))

    # -- conditions

    def conjunction(self, c):
        lpar, *items, rpar = c
        return ast.Conjunction(tuple(items), self.span(lpar, rpar))

    def disjunction(self, c):
        lpar, *items, rpar = c
        return ast.Disjunction(tuple(items), self.span(lpar, rpar))

    def negation(self, c):
        lpar, item, rpar = c
        return ast.Negation(item, self.span(lpar, rpar))

    def equality(self, c):
        lpar, left, right, rpar = c
        return ast.Equality(left, right, self.span(lpar, rpar))

    def over_all(self, c):
        lpar, condition, rpar = c
        return ast.Timed(ast.When.OVER_ALL, condition, self.span(lpar, rpar))

    def at_start(self, c):
        lpar, condition, rpar = c
        return ast.Timed(ast.When.AT_START, condition, self.span(lpar, rpar))

    def at_end(self, c):
        lpar, condition, rpar = c
        return ast.Timed(ast.When.AT_END, condition, self.span(lpar, rpar))

    # -- packages

    def defpackage(self, c):
        lpar, name, *options, rpar = c
        return ast.DefPackage(_package_name(name), tuple(options), self.span(lpar, rpar))

    def package_option(self, c):
        lpar, keyword, *values, rpar = c
        return ast.PackageOption(keyword[1:], tuple(values), self.span(lpar, rpar))

    def in_package(self, c):
        lpar, name, rpar = c
        return ast.InPackage(_package_name(name), self.span(lpar, rpar))

    # -- classes

    def superclasses(self, c):
        lpar, *names, rpar = c
        return _Names(tuple(str(n) for n in names), self.span(lpar, rpar))

    def slots(self, c):
        lpar, *slots, rpar = c
        return tuple(slots)

    def bare_slot(self, c):
        return ast.Slot(str(c[0]), span=self.token_span(c[0]))

    def slot(self, c):
        lpar, name, *options, rpar = c
        form = f"slot {name}"
        found = self.options(options, SLOT_OPTIONS, form)
        fields: dict[str, Any] = {}
        if (o := found.get("initform")) is not None:
            fields["initform"] = self.expression(o.value, o.token, ":initform")
        if (o := found.get("initarg")) is not None:
            if not isinstance(o.value, ast.Keyword):
                self.fail(":initarg takes a keyword", o.token, hint=f"write :initarg :{name}")
            fields["initarg"] = o.value.name
        if (o := found.get("type")) is not None:
            if isinstance(o.value, ast.MemberType):
                fields["type"] = o.value
            elif isinstance(o.value, ast.Variable):
                fields["type"] = ast.SymbolType(o.value.name, o.value.span)
            else:
                self.fail(":type takes a type name or (member ...)", o.token,
                          hint=":type integer, :type boolean or :type (member a b)")
        if (o := found.get("accessor")) is not None:
            if not isinstance(o.value, ast.Variable):
                self.fail(":accessor takes a name", o.token, hint=f"write :accessor {name}")
            fields["accessor"] = o.value.name
        if (o := found.get("documentation")) is not None:
            if not isinstance(o.value, ast.String):
                self.fail(":documentation takes a string", o.token,
                          hint=':documentation "what this slot means"')
            fields["documentation"] = o.value.value
        return ast.Slot(str(name), span=self.span(lpar, rpar), **fields)

    def class_option(self, c):
        lpar, keyword, value, rpar = c
        return ast.ClassOption(keyword[1:], self.expression(value, keyword, f"class option {keyword}"),
                               self.span(lpar, rpar))

    def defclass(self, c):
        lpar, name, supers, slots, *options, rpar = c
        names = [s.name for s in slots]
        for index, slot in enumerate(slots):
            if slot.name in names[:index]:
                self.fail(f"duplicate slot {slot.name} in class {name}", slot.span)
        return ast.DefClass(str(name), supers.names, slots, tuple(options), self.span(lpar, rpar))

    # -- control programs

    def parameters(self, c):
        lpar, *names, rpar = c
        seen: set[str] = set()
        for token in names:
            if str(token) in seen:
                self.fail(f"duplicate parameter {token}", token)
            seen.add(str(token))
        return _Names(tuple(str(n) for n in names), self.span(lpar, rpar))

    def docstring(self, c):
        return _Doc(string_from_text(c[0]))

    def declare(self, c):
        lpar, _primitive_lpar, _primitive_rpar, *items, rpar = c
        return _Declare(tuple(items), self.span(lpar, rpar))

    def requires(self, c):
        lpar, condition, rpar = c
        return _Clause(Word.REQUIRES, condition, self.span(lpar, rpar))

    def effect(self, c):
        lpar, condition, rpar = c
        return _Clause(Word.EFFECT, condition, self.span(lpar, rpar))

    def duration(self, c):
        lpar, duration, rpar = c
        return _Clause(Word.DURATION, duration, self.span(lpar, rpar))

    def simple(self, c):
        lpar, *options, rpar = c
        return _Simple(tuple(options), self.span(lpar, rpar))

    def duration_spec(self, c):
        simple, *flags = c
        inside = self.options(simple.options, SIMPLE_OPTIONS, "(simple ...)", hints={
            "contingent": "write :contingent t after the (simple ...) form: "
                          "(duration (simple :lower-bound 1 :upper-bound 5) :contingent t)"})
        after = self.options(flags, DURATION_FLAGS, "a duration", hints={
            name: f"move :{name} inside the (simple ...) form" for name in SIMPLE_OPTIONS})
        end = simple.span if not flags else self.token_span(flags[-1].token)
        return ast.Duration(
            lower=self.number(inside.get("lower-bound")),
            upper=self.number(inside.get("upper-bound")),
            min_observation_delay=self.number(inside.get("min-observation-delay")),
            max_observation_delay=self.number(inside.get("max-observation-delay")),
            contingent=bool(self.flag(after.get("contingent"))),
            span=ast.Span(self.file, simple.span.line, simple.span.column, end.end_line,
                          end.end_column),
        )

    def control_program(self, c):
        lpar, name, parameters, *items, rpar = c
        span = self.span(lpar, rpar)
        documentation = None
        if items and isinstance(items[0], _Doc):
            documentation = items.pop(0).text
        if items and isinstance(items[0], _Declare):
            declare = items.pop(0)
            body: ast.Primitive | ast.Body = self.primitive(name, declare, items)
        else:
            body = self.composite(name, items, rpar)
        return ast.ControlProgram(str(name), parameters.names, body, documentation, span)

    def primitive(self, name: Token, declare: _Declare, after: list[Any]) -> ast.Primitive:
        clauses: dict[Word, _Clause] = {}
        for item in (*declare.items, *after):
            if isinstance(item, _OptionList):
                self.misplaced_options(item, f"primitive program {name}")
            if not isinstance(item, _Clause):
                self.fail(f"primitive program {name} has a body form", item.span,
                          hint="a primitive has only requires, effect and duration; drop "
                               "(declare (primitive)) to make it a composite program")
            if item.word in clauses:
                first = clauses[item.word].span
                self.fail(f"duplicate ({item.word} ...) in primitive program {name}", item.span,
                          hint=f"the first is at line {first.line}; combine them with (and ...)")
            clauses[item.word] = item
        get = lambda word: clauses[word].value if word in clauses else None  # noqa: E731
        return ast.Primitive(get(Word.REQUIRES), get(Word.EFFECT), get(Word.DURATION),
                             declare.span)

    def composite(self, name: Token, items: list[Any], rpar: Token) -> ast.Body:
        bodies = []
        for item in items:
            if isinstance(item, _OptionList):
                self.misplaced_options(item, f"control program {name}")
            if isinstance(item, _Clause):
                self.fail(f"({item.word} ...) outside (declare (primitive))", item.span,
                          hint=f"a primitive program puts it after (declare (primitive)): "
                               f"(define-control-program {name} (...) (declare (primitive) "
                               f"({item.word} ...)))")
            bodies.append(item)
        if not bodies:
            self.fail(f"control program {name} has no body", rpar,
                      expected=BODY_WORDS,
                      hint="a primitive program starts with (declare (primitive))")
        if len(bodies) > 1:
            self.fail(f"control program {name} has more than one body form", bodies[1].span,
                      hint="wrap the forms in (sequence ...) or (parallel ...)")
        return bodies[0]

    def misplaced_options(self, item: _OptionList, where: str):
        shown = " ".join(f":{o.name} ..." for o in item.options)
        self.fail(f"misplaced option list ({shown}) in {where}", item.span,
                  hint="an option list such as (:slack t) may only be the first thing inside "
                       "a sequence or parallel")

    # -- bodies

    def call(self, c):
        lpar, name, *arguments, rpar = c
        return ast.Call(str(name), tuple(arguments), self.span(lpar, rpar))

    def option_list(self, c):
        lpar, keyword, value, *options, rpar = c
        return _OptionList((_Option(keyword[1:], value, keyword), *options), self.span(lpar, rpar))

    def steps(self, word: Word, c) -> tuple[tuple[ast.Body, ...], bool | None, ast.Span]:
        lpar, *items, rpar = c
        slack = None
        if items and isinstance(items[0], _OptionList):
            found = self.options(items.pop(0).options, STEP_OPTIONS, f"({word} ...)")
            slack = self.flag(found.get("slack"))
        elif items and isinstance(items[0], ast.Call) and items[0].program == "slack":
            self.fail("(slack ...) reads as a call of a program named slack", items[0].span,
                      hint="the slack option is written (:slack t) or (:slack nil)")
        for item in items:
            if isinstance(item, _OptionList):
                self.misplaced_options(item, f"({word} ...) after its first step")
        return tuple(items), slack, self.span(lpar, rpar)

    def sequence(self, c):
        steps, slack, span = self.steps(Word.SEQUENCE, c)
        return ast.Sequence(steps, slack, span)

    def parallel(self, c):
        branches, slack, span = self.steps(Word.PARALLEL, c)
        return ast.Parallel(branches, slack, span)

    def choose(self, c):
        lpar, *items, rpar = c
        alternatives = []
        for item in items:
            if isinstance(item, _OptionList):
                self.fail("misplaced option list in (choose ...)", item.span,
                          hint="put :reward and :guard on an alternative: "
                               "(with-choice :reward 5 (move robot place))")
            alternatives.append(item if isinstance(item, ast.Alternative)
                                else ast.Alternative(item, span=item.span))
        if not alternatives:
            self.fail("(choose) has no alternatives", rpar, expected=BODY_WORDS)
        return ast.Choose(tuple(alternatives), self.span(lpar, rpar))

    def with_choice(self, c):
        lpar, *options, body, rpar = c
        found = self.options(options, CHOICE_OPTIONS, "(with-choice ...)")
        guard = found.get("guard")
        if guard is not None and not isinstance(guard.value, _CONDITIONS):
            self.fail(":guard takes a condition", guard.token,
                      hint=":guard (= (location robot) 5)")
        return ast.Alternative(body, self.number(found.get("reward")),
                               guard.value if guard else None, self.span(lpar, rpar))

    def simple_temporal(self, c):
        lpar, *options, rpar = c
        return _Simple(tuple(options), self.span(lpar, rpar))

    def with_temporal_constraint(self, c):
        lpar, bounds, body, rpar = c
        found = self.options(bounds.options, TEMPORAL_OPTIONS, "(simple-temporal ...)")
        return ast.WithTemporalConstraint(body, self.number(found.get("lower-bound")),
                                          self.number(found.get("upper-bound")),
                                          self.span(lpar, rpar))

    def delay(self, c):
        lpar, duration, rpar = c
        return ast.Delay(duration, self.span(lpar, rpar))

    # -- initial states

    def make_instance(self, c):
        lpar, quoted, *options, rpar = c
        seen: dict[str, _Option] = {}
        initargs = []
        for option in options:
            if option.name in seen:
                self.fail(f"duplicate initarg :{option.name} in make-instance", option.token,
                          hint=f"it was already given at line {seen[option.name].token.line}")
            seen[option.name] = option
            value = self.expression(option.value, option.token, f"initarg :{option.name}")
            initargs.append(ast.InitArg(option.name, value, self.token_span(option.token)))
        return quoted[1:], tuple(initargs)

    def object_definition(self, c):
        lpar, name, (class_name, initargs), rpar = c
        return ast.ObjectDefinition(str(name), class_name, initargs, self.span(lpar, rpar))

    def objects(self, c):
        lpar, *definitions, rpar = c
        seen: dict[str, ast.ObjectDefinition] = {}
        for definition in definitions:
            if definition.name in seen:
                self.fail(f"duplicate object {definition.name}", definition.span,
                          hint=f"it was already defined at line {seen[definition.name].span.line}")
            seen[definition.name] = definition
        return tuple(definitions)

    def initial_state(self, c):
        lpar, name, parameters, objects, rpar = c
        return ast.InitialState(str(name), parameters.names, objects, self.span(lpar, rpar))

    def start(self, c):
        return ast.Program(tuple(c), self.file)


def _package_name(token: Token) -> str:
    text = str(token)
    if token.type == "STRING":
        return string_from_text(text)
    return text.removeprefix("#:").removeprefix(":")


class FormWordsAsNames:
    """Lark's post-lexer hook that lexes every terminal but the form words in every parser state.

    With it, Lark's contextual lexer reads ``sequence`` or ``:all`` as a form word only when the
    whole token is that word and the parser can take it where it stands; elsewhere it stays a NAME
    (or KEYWORD): a parameter may be called ``duration``, and ``defclassx`` is one word, never
    ``defclass`` ``x``. Any other token is lexed as what it is, wherever it stands, so that the
    parser (not the lexer) rejects a misplaced one and diagnose.py can say what was expected.
    Tokens pass through unchanged.
    """

    always_accept = ("LPAR", "RPAR", *(t.name for t in TERMINALS))

    def process(self, stream):
        return stream


GRAMMAR = Path(__file__).with_name("rmpl.lark")
_builder = _Builder()
# Lark keeps the parse tables in a temporary file (cache): start-up is a third shorter.
_OPTIONS: dict[str, Any] = dict(parser="lalr", transformer=_builder, maybe_placeholders=False,
                                cache=True)
_parser = Lark(GRAMMAR.read_text(encoding="utf-8"), lexer=RMPLLexer, **_OPTIONS)
_lock = threading.Lock()


@functools.cache
def _lark_lexed() -> Lark:
    """The same parser with Lark's contextual lexer: built on the first text that fails."""
    return Lark(GRAMMAR.read_text(encoding="utf-8"), lexer="contextual",
                postlex=FormWordsAsNames(), **_OPTIONS)

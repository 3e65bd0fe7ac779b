"""RMPL text to AST: the one place RMPL is read, and the one error boundary of that reading.

The Lark LALR parser builds the AST as it reduces (an inline transformer, for speed), taking spans
from the tokens. Every failure leaves as an RMPLSyntaxError naming file:line:col, with what was
expected in words and a hint for the slips people make. It does not check meaning across forms
(unknown classes, arity): that is engine.domain's work.
"""

from __future__ import annotations

import difflib
import re
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

from lark import Lark, Token, Transformer
from lark.common import LexerConf
from lark.lexer import Lexer
from lark.exceptions import UnexpectedCharacters, UnexpectedInput, UnexpectedToken, VisitError

from grammar import ast
from grammar.errors import RMPLSyntaxError
from grammar.symbols import (
    CHOICE_OPTIONS,
    DURATION_FLAGS,
    SIMPLE_OPTIONS,
    SLOT_OPTIONS,
    STEP_OPTIONS,
    TEMPORAL_OPTIONS,
    Word,
    integer_from_text,
    string_from_text,
)

__all__ = ["parse", "parse_file"]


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
        _builder.reset(file, text)
        try:
            return _parser.parse(text)
        except VisitError as error:
            if isinstance(error.orig_exc, RMPLSyntaxError):
                raise error.orig_exc from None
            raise
        except UnexpectedInput as error:
            raise _explain(error, text, file) from None


def parse_file(path: str | Path) -> ast.Program:
    """Read and parse one RMPL file; bytes that are not UTF-8 are a syntax error too."""
    path = Path(path)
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
                hint = (hints or {}).get(option.name) or _did_you_mean(
                    option.name, allowed, prefix=":")
                self.fail(f"unknown option :{option.name} in {form}", option.token,
                          expected=_words([f":{a}" for a in allowed]), hint=hint)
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
        return ast.Float(float(c[0]), self.token_span(c[0]))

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
                      expected=_BODY_WORDS,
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
            self.fail("(choose) has no alternatives", rpar, expected=_BODY_WORDS)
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


class _Lexer(Lexer):
    """One regular expression over the grammar's own terminals, with Lark's contextual rule for words.

    A word such as ``sequence`` or ``:all`` becomes its form-word terminal only when the whole token
    is that word and the parser can take it where it stands; otherwise it stays a NAME (or KEYWORD),
    so a parameter may be called ``duration`` and ``defclassx`` is never ``defclass`` ``x``. This is
    what Lark's contextual lexer does, at the cost of one dictionary look-up per word instead of a
    scanner per parser state: the parse benchmark in bench/ is why.
    """

    __future_interface__ = 2

    def __init__(self, conf: LexerConf) -> None:
        # White space is skipped as the prefix of every match: one regex call per token.
        terminals = [t for t in conf.terminals if t.name != "WS"]
        singles = [t for t in terminals if t.pattern.type == "str" and t.pattern.value in "()"]
        regexes = sorted((t for t in terminals if t.pattern.type == "re"), key=lambda t: -t.priority)
        self.words = {t.pattern.value: t.name for t in terminals if t.pattern.type == "str"}
        self.master = re.compile(_WHITE_SPACE + "(?:" + "|".join(
            f"(?P<{t.name}>{t.pattern.to_regexp()})" for t in (*singles, *regexes)) + ")")
        self.ignore = frozenset(conf.ignore)
        self.multiline = frozenset({"STRING", "BLOCK_COMMENT"})

    def lex(self, lexer_state, parser_state):
        text = lexer_state.text.text
        position, end = lexer_state.line_ctr.char_pos, len(text)
        line, line_start = 1, 0
        match, words, ignore, multiline = self.master.match, self.words, self.ignore, self.multiline
        states = parser_state.parse_conf.states
        while position < end:
            found = match(text, position)
            if found is None:
                rest = re.match(_WHITE_SPACE, text[position:]).end() + position
                if rest == end:
                    return
                line += text.count("\n", position, rest)
                line_start = text.rfind("\n", 0, rest) + 1
                raise UnexpectedCharacters(text, rest, line, rest - line_start + 1,
                                           state=parser_state)
            kind = found.lastgroup
            start, stop = found.span(kind)
            if start != position:
                newlines = text.count("\n", position, start)
                if newlines:
                    line += newlines
                    line_start = text.rfind("\n", position, start) + 1
            start_line, column = line, start - line_start + 1
            value = text[start:stop]
            if kind in multiline:
                newlines = value.count("\n")
                if newlines:
                    line += newlines
                    line_start = start + value.rfind("\n") + 1
            if kind not in ignore:
                word = words.get(value)
                if word is not None and word in states[parser_state.position]:
                    kind = word
                yield Token(kind, value, start, start_line, column, line,
                            stop - line_start + 1, stop)
            position = stop


_WHITE_SPACE = r"[ \t\f\r\n]*"
_builder = _Builder()
_parser = Lark.open(
    "rmpl.lark",
    rel_to=__file__,
    parser="lalr",
    lexer=_Lexer,
    transformer=_builder,
    maybe_placeholders=False,
)
_lock = threading.Lock()

# ---------------------------------------------------------------- explaining parse failures

_TERMINAL_WORDS: dict[str, str] = {
    term.name: term.pattern.value
    for term in _parser.terminals
    if term.pattern.type == "str"
}
_TERMINAL_WORDS.update({"LPAR": "(", "RPAR": ")"})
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
_BODY_WORDS = ("a body form: a call such as (move robot place), or (sequence ...), (parallel ...), "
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


def _words(items: Iterable[str]) -> str:
    items = list(dict.fromkeys(items))
    if len(items) <= 1:
        return "".join(items)
    return ", ".join(items[:-1]) + " or " + items[-1]


def _did_you_mean(word: str, candidates: Iterable[str], prefix: str = "") -> str:
    match = difflib.get_close_matches(word, list(candidates), n=1, cutoff=0.6)
    return f"did you mean {prefix}{match[0]}?" if match else ""


def _explain(error: UnexpectedInput, text: str, file: str) -> RMPLSyntaxError:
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


def _explain_character(error: UnexpectedCharacters, text: str, at) -> RMPLSyntaxError:
    position, line, column = error.pos_in_stream, error.line, error.column
    char = text[position]
    following = text[position + 1 : position + 40]
    if char == '"':
        return _unterminated_string(text, position, line, column, at)
    if text.startswith("#|", position):
        return at(line, column, "unterminated #| comment", width=2,
                  hint="close the comment with |#")
    if char == ":" and following[:1].isspace():
        word = re.match(r"\s*([^\s()\"';]*)", following).group(1)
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


def _unterminated_string(text: str, position: int, line: int, column: int, at) -> RMPLSyntaxError:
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
    return _words(parts)


def _explain_token(error: UnexpectedToken, text: str, at) -> RMPLSyntaxError:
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
                  expected=_words(_TOP_LEVEL), hint=_did_you_mean(found, _TOP_LEVEL))

    if token.type == "KEYWORD" and words & {Word.ALL, Word.START, Word.END, Word.OBJECTS}:
        choices = sorted(words & {Word.ALL, Word.START, Word.END, Word.OBJECTS})
        hint = _did_you_mean(found, choices) or (
            "(at :start C) and (at :end C) speak of an episode's ends, (over :all C) of all of it"
            if inner in (Word.AT, Word.OVER) else "")
        return at(line, column, f"unexpected {found} in ({inner} ...)", width=width,
                  expected=_words(choices), hint=hint)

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
        hint = _did_you_mean(found, sorted(w for w in words if len(w) > 2))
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
        return _BODY_WORDS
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


_PAREN_SCAN = re.compile(r'"(?:[^"\\]|\\.)*"|;[^\n]*|#\|.*?\|#|[()]', re.DOTALL)


def _line_column(text: str, offset: int) -> tuple[int, int]:
    line = text.count("\n", 0, offset) + 1
    return line, offset - (text.rfind("\n", 0, offset) + 1) + 1


_TOP_LEVEL_START = re.compile(
    r"^\((?:" + "|".join(re.escape(w) for w in _TOP_LEVEL) + r")(?![^\s()\"';,`])", re.MULTILINE)


def _unclosed_before_next_form(text: str, stop: int, at) -> RMPLSyntaxError | None:
    """A top-level form that runs into the next one: a form word opening a line inside a form."""
    for start in _TOP_LEVEL_START.finditer(text, 0, stop):
        open_at, _ = _scan_parentheses(text, start.start())
        if open_at:
            line, column = _line_column(text, open_at[0])
            next_line, _ = _line_column(text, start.start())
            head = re.match(r"\(\s*([^\s()\"';]*\s*[^\s()\"';]*)", text[open_at[0]:]).group(1)
            return at(line, column,
                      f"unclosed ( : the form ({head} ... runs into the next top-level form at "
                      f"line {next_line}",
                      hint=f"add the missing ) before line {next_line}; {len(open_at)} "
                           f"{'form is' if len(open_at) == 1 else 'forms are'} open there")
    return None


def _unclosed(text: str, at) -> RMPLSyntaxError:
    runs_on = _unclosed_before_next_form(text, len(text), at)
    if runs_on is not None:
        return runs_on
    open_at, _ = _scan_parentheses(text)
    if not open_at:
        end_line, end_column = _line_column(text, len(text))
        return at(end_line, end_column, "the file ends inside a form")
    innermost = open_at[-1]
    line, column = _line_column(text, innermost)
    head = re.match(r"\(\s*([^\s()\"';]*)", text[innermost:]).group(1)
    shown = f"({head} ..." if head else "("
    count = len(open_at)
    more = ""
    if count > 1:
        outer_line, outer_column = _line_column(text, open_at[0])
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

"""The operator's sentences -> typed queries (grammar/command.lark), and the errors they raise.

Owns the query dataclasses and the command-error format (column, caret, did-you-mean). It knows
nothing of scene graphs: class names and room types stay words here; the engine resolves them.
"""

from __future__ import annotations

import difflib
import re
from dataclasses import dataclass
from functools import lru_cache

from lark import Lark, Token, Transformer, Tree, UnexpectedCharacters, UnexpectedEOF
from lark import UnexpectedInput, UnexpectedToken, v_args

from grammar.errors import GroundplanError

__all__ = [
    "CommandError", "CommandSyntaxError", "Words", "Ref", "Query", "ObjectsQuery",
    "ContainsQuery", "WhereQuery", "ContentsQuery", "RoomsWithQuery", "CountQuery", "NearQuery",
    "parse_query", "keywords", "keyword_slip",
]


class CommandError(GroundplanError, ValueError):
    """A command that cannot be used, pointing at the column where the trouble is.

    >>> print(CommandError("no class 'plnts' in this scene", "plnts in hallway", 1, 5,
    ...                    hint="did you mean plants?"))
    error: no class 'plnts' in this scene
        plnts in hallway
        ^^^^^
      hint: did you mean plants?
    """

    def __init__(self, message: str, text: str, column: int, width: int = 1, *,
                 expected: str = "", hint: str = "") -> None:
        self.message = message
        self.text = text
        self.column = max(1, column)
        self.width = max(1, width)
        self.expected = expected
        self.hint = hint
        super().__init__(str(self))

    @property
    def caret(self) -> str:
        return " " * (self.column - 1) + "^" * self.width

    def __str__(self) -> str:
        lines = [f"error: {self.message}", f"    {self.text}", f"    {self.caret}"]
        if self.expected:
            lines.append(f"  expected: {self.expected}")
        if self.hint:
            lines.append(f"  hint: {self.hint}")
        return "\n".join(lines)

    def __reduce__(self):
        return (_rebuild, (type(self), self.message, self.text, self.column, self.width,
                           self.expected, self.hint))


def _rebuild(cls, message, text, column, width, expected, hint):
    return cls(message, text, column, width, expected=expected, hint=hint)


class CommandSyntaxError(CommandError):
    """A sentence the command grammar does not accept."""


@dataclass(frozen=True, slots=True)
class Words:
    """One or more words where a class, a room type or an object name goes (``conference room``)."""

    text: str
    column: int
    end_column: int


@dataclass(frozen=True, slots=True)
class Ref:
    """A node id as written: a NodeSymbol (``p(62856)``) or its integer."""

    text: str
    column: int
    end_column: int


@dataclass(frozen=True, slots=True)
class Query:
    """Base of every query; ``source`` is the sentence it was read from."""

    source: str


@dataclass(frozen=True, slots=True)
class ObjectsQuery(Query):
    """Objects of a class, in rooms of a type or one room (``plants in hallways``)."""

    cls: Words
    room: Words | Ref | None


@dataclass(frozen=True, slots=True)
class ContainsQuery(Query):
    """Whether a room (or rooms of a type, or anywhere) holds an object of a class: yes or no."""

    room: Words | Ref | None
    cls: Words


@dataclass(frozen=True, slots=True)
class WhereQuery(Query):
    """Where an object is: its room, place and position."""

    target: Words | Ref


@dataclass(frozen=True, slots=True)
class ContentsQuery(Query):
    """What a room (or the rooms of a type) holds."""

    room: Words | Ref


@dataclass(frozen=True, slots=True)
class RoomsWithQuery(Query):
    """Which rooms hold an object of a class."""

    cls: Words


@dataclass(frozen=True, slots=True)
class CountQuery(Query):
    """How many objects of a class, anywhere or in rooms of a type."""

    cls: Words
    room: Words | Ref | None


@dataclass(frozen=True, slots=True)
class NearQuery(Query):
    """Objects (of a class, or any) within a distance in metres of an object or a place."""

    cls: Words | None
    distance: float
    target: Words | Ref


@lru_cache(maxsize=1)
def _parser() -> Lark:
    return Lark.open("command.lark", rel_to=__file__, parser="lalr", lexer="basic",
                     start="query", propagate_positions=True)


def keywords() -> tuple[str, ...]:
    """The words the grammar reserves (they cannot name a class or a room type).

    >>> "where" in keywords() and "within" in keywords()
    True
    """
    found = set()
    for terminal in _parser().terminals:
        if (terminal.pattern.type == "str" and terminal.pattern.value.isalpha()
                and terminal.name not in ("ROOM", "ROOMS")):
            found.add(terminal.pattern.value)
    return tuple(sorted(found))


@v_args(inline=True)
class _ToQuery(Transformer):
    """One method per rule of command.lark; returns the query dataclasses."""

    def __init__(self, source: str) -> None:
        super().__init__()
        self.source = source

    def words(self, *tokens: Token) -> Words:
        return Words(" ".join(tokens), tokens[0].column, tokens[-1].end_column)

    def rooms_with(self, *items):
        return RoomsWithQuery(self.source, items[-1])

    def _ref(self, item: Token | Words) -> Words | Ref:
        if isinstance(item, Token):
            return Ref(str(item), item.column, item.end_column)
        return item

    room = target = _ref

    def location(self, room):
        return room

    def query(self, question):
        return question

    def objects_in(self, cls, room=None):
        return ObjectsQuery(self.source, cls, room)

    def contains(self, room, cls):
        return ContainsQuery(self.source, room, cls)

    def contains_there(self, cls, room=None):
        return ContainsQuery(self.source, room, cls)

    def where_is(self, target):
        return WhereQuery(self.source, target)

    def contents(self, room):
        return ContentsQuery(self.source, room)

    def count(self, cls, room=None):
        return CountQuery(self.source, cls, room)

    def near(self, *items):
        cls = items[0] if isinstance(items[0], Words) else None
        distance, target = items[-2], items[-1]
        return NearQuery(self.source, cls, float(distance), target)


_TOKEN_NAMES = {"WORD": "a word", "REF": "a node id such as O(12)", "NUMBER": "a number",
                "$END": "the end of the question", "QMARK": "?"}
_NODE = re.compile(r"[A-Za-z]\(\d+\)")


def _expected(names) -> str:
    parser = _parser()
    shown = set()
    for name in names:
        if name in _TOKEN_NAMES:
            shown.add(_TOKEN_NAMES[name])
            continue
        try:
            pattern = parser.get_terminal(name).pattern
        except KeyError:
            continue
        shown.add(pattern.value if pattern.type == "str" else name.lower())
    return ", ".join(sorted(shown))


def keyword_slip(text: str, upto: int | None = None) -> str:
    """A did-you-mean for the first word (before column ``upto``) that is a slip for a keyword.

    >>> keyword_slip("hw many plants")
    "did you mean 'how' instead of 'hw'?"
    """
    reserved = keywords()
    for match in re.finditer(r"[a-z][a-z-]*", text.lower()[:upto]):
        word = match.group(0)
        if word in reserved:
            continue
        close = difflib.get_close_matches(word, reserved, n=1, cutoff=0.75)
        if close:
            return f"did you mean '{close[0]}' instead of '{word}'?"
    return ""


def _normalise(text: str) -> str:
    """Lower-case everything but node ids (p(3) and P(3) are different nodes); columns stay."""
    return re.sub(r"[A-Za-z]\(\d+\)|[^\sA-Za-z]+|[A-Za-z]+",
                  lambda m: m.group(0) if _NODE.fullmatch(m.group(0)) else m.group(0).lower(),
                  text)


def parse_query(text: str) -> Query:
    """Read one question.

    Examples
    --------
    >>> parse_query("plants in hallways?")
    ObjectsQuery(source='plants in hallways?', cls=Words(text='plants', column=1, end_column=7), \
room=Words(text='hallways', column=11, end_column=19))
    >>> parse_query("where is O(12)").target
    Ref(text='O(12)', column=10, end_column=15)

    Raises
    ------
    CommandSyntaxError
        For a sentence the grammar does not accept: the column, a caret, what was expected and,
        when a word looks like a slip for a keyword, a did-you-mean.
    """
    source = text.strip()
    if not source:
        raise CommandSyntaxError("empty question", text, 1, expected="a question such as "
                                 "'plants in hallways?'")
    normal = _normalise(source)
    try:
        tree: Tree = _parser().parse(normal)
    except UnexpectedInput as error:
        raise _syntax_error(source, error) from None
    return _ToQuery(source).transform(tree)


def _syntax_error(source: str, error: UnexpectedInput) -> CommandSyntaxError:
    if isinstance(error, UnexpectedEOF) or (isinstance(error, UnexpectedToken)
                                            and error.token.type == "$END"):
        column = len(source) + 1
        return CommandSyntaxError("the question ends too early", source, column,
                                  expected=_expected(error.expected),
                                  hint=keyword_slip(source, column))
    if isinstance(error, UnexpectedCharacters):
        column = error.column
        return CommandSyntaxError(f"unexpected character {source[column - 1]!r}", source, column,
                                  expected=_expected(error.allowed or ()),
                                  hint=keyword_slip(source, column))
    token = error.token
    column = token.column
    return CommandSyntaxError(f"unexpected '{token}'", source, column, len(token),
                              expected=_expected(error.expected),
                              hint=keyword_slip(source, column + len(token)))

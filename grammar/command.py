"""The operator's command language (grammar/command.lark) -> typed commands, queries and missions.

Owns the Command, query and mission dataclasses, the words the grammar reserves (for completion
and did-you-mean) and the command-error format (column, caret, did-you-mean). It knows nothing of
scene graphs, domains or what a command does: names stay words here; the engine resolves them.
About 750 lines: one transformer per grammar, and the completion that reads the same grammar
(next_words), stay beside the grammar they mirror.
"""

from __future__ import annotations

import enum
import re
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

from lark import Lark, Token, Transformer, Tree, UnexpectedCharacters, UnexpectedEOF
from lark import UnexpectedInput, UnexpectedToken, v_args
from lark.exceptions import VisitError

from grammar.errors import GroundplanError, display_width, tail_lines
from grammar.symbols import MISSION_EXAMPLE
from grammar.words import did_you_mean

__all__ = [
    "CommandError", "CommandSyntaxError", "Words", "Ref", "Query", "ObjectsQuery",
    "ContainsQuery", "WhereQuery", "ContentsQuery", "RoomsWithQuery", "CountQuery", "NearQuery",
    "NEAR_DISTANCE", "parse_query", "keywords", "keyword_slip", "MissionCommand", "parse_mission",
    "Verb", "Topic", "Command", "parse_command", "command_words", "NextWords", "next_words",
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
        """Carets under the trouble, in display cells (a wide character takes two); past the
        end of the text, one per character of ``width`` left."""
        span = self.text[self.column - 1: self.column - 1 + self.width]
        return (" " * display_width(self.text[: self.column - 1])
                + "^" * (display_width(span) + self.width - len(span)))

    def __str__(self) -> str:
        return "\n".join([f"error: {self.message}", f"    {self.text}", f"    {self.caret}",
                          *tail_lines(self.expected, self.hint)])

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


NEAR_DISTANCE = 2.0
"""Metres: what "near" means in a question with no distance ("objects near plant-1")."""


@dataclass(frozen=True, slots=True)
class NearQuery(Query):
    """Objects (of a class, or any) within a distance in metres of an object or a place."""

    cls: Words | None
    distance: float
    target: Words | Ref


@dataclass(frozen=True, slots=True)
class MissionCommand:
    """A one-line mission: which agent type does which action to which objects, where, when.

    ``room`` is None for any room; ``lower`` and ``upper`` are seconds from the mission's start.
    Each name keeps its column, so that the engine can point at the element it rejects.
    """

    source: str
    agent: Words
    action: Words
    target: Words
    room: Words | None
    lower: float
    upper: float


class _WordsEverywhere:
    """Lark's post-lexer hook, used only for ``always_accept``: the contextual lexer of every
    parser state can read a WORD, so a keyword is never the prefix of a longer word ("iss" is
    one word, an error after "where", not "is" + "s"); tokens pass through unchanged."""

    always_accept = ("WORD",)

    def process(self, stream):
        return stream


@lru_cache(maxsize=1)
def _parser() -> Lark:
    # The contextual lexer reserves a keyword only where the grammar can take it: objects and
    # rooms named 's', 'mission', 'seconds' or 'room-3' are names everywhere else.
    return Lark.open("command.lark", rel_to=__file__, parser="lalr", lexer="contextual",
                     postlex=_WordsEverywhere(), start=["command", "query", "mission"],
                     propagate_positions=True, cache=True)


@lru_cache(maxsize=2)
def _terminals_from(starts: tuple[str, ...]) -> frozenset[str]:
    """The terminals the rules reachable from ``starts`` use."""
    by_origin: dict[str, list] = {}
    for rule in _parser().rules:
        by_origin.setdefault(rule.origin.name, []).append(rule.expansion)
    seen, found, pending = set(starts), set(), list(starts)
    while pending:
        for expansion in by_origin.get(pending.pop(), ()):
            for symbol in expansion:
                if symbol.is_term:
                    found.add(symbol.name)
                elif symbol.name not in seen:
                    seen.add(symbol.name)
                    pending.append(symbol.name)
    return frozenset(found)


@lru_cache(maxsize=1)
def keywords() -> tuple[str, ...]:
    """The keywords of questions and missions; each is reserved only where the grammar can take
    it. The command words (``run``, ``step``...) are reserved first on a line only.

    >>> "where" in keywords() and "within" in keywords() and "step" not in keywords()
    True
    """
    parser, found = _parser(), set()
    for name in _terminals_from(("query", "mission")) - {"ROOM", "ROOMS"}:
        pattern = parser.get_terminal(name).pattern
        if pattern.type == "str" and pattern.value.isalpha():
            found.add(pattern.value)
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
        cls = items[0] if len(items) >= 2 and isinstance(items[0], Words) else None
        target = items[-1]
        given = len(items) >= 2 and not isinstance(items[-2], Words)
        return NearQuery(self.source, cls, float(items[-2]) if given else NEAR_DISTANCE, target)


_TOKEN_NAMES = {"WORD": "a word", "REF": "a node id such as O(12)", "NUMBER": "a number",
                "SIGNED": "a number", "STRING": 'a quoted name such as "plant"',
                "$END": "the end", "QMARK": "?", "PATH": "a path",
                "DISTURBANCE": "a disturbance such as noise:0.05", "RMPL": "RMPL"}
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
        close = did_you_mean(word, reserved, cutoff=0.75)
        if close:
            return f"did you mean '{close}' instead of '{word}'?"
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
        tree: Tree = _parser().parse(normal, start="query")
    except UnexpectedInput as error:
        raise _syntax_error(source, error) from None
    return _ToQuery(source).transform(tree)


_MISSION_ELEMENTS = (
    ("agent type", '"robot"'),
    ("action", '"move-and-water"'),
    ("target class", '"plant"'),
    ("room type", '"hallway" (or "any")'),
    ("time bounds", "(0,3600), seconds from the start"),
)


@dataclass(frozen=True, slots=True)
class _Element:
    kind: str            # "name", "number" or "group"
    value: object        # str, float or tuple of _Element
    column: int
    end_column: int


@v_args(meta=True)
class _ToMission(Transformer):
    """Turns command.lark's ``mission`` rules into a MissionCommand, element by element."""

    def __init__(self, source: str) -> None:
        super().__init__()
        self.source = source

    def _fail(self, message: str, column: int, end_column: int, hint: str = "") -> None:
        raise CommandSyntaxError(message, self.source, column, end_column - column,
                                 expected=f"a mission such as {MISSION_EXAMPLE}", hint=hint)

    def quoted(self, meta, children):
        (token,) = children
        return _Element("name", self.source[token.start_pos + 1:token.end_pos - 1].strip(),
                        token.column, token.end_column)

    def bare(self, meta, children):
        (token,) = children
        return _Element("name", str(token), token.column, token.end_column)

    def any_room(self, meta, children):
        return _Element("name", "any", meta.column, meta.end_column)

    def number(self, meta, children):
        (token,) = children
        return _Element("number", float(token), token.column, token.end_column)

    def group(self, meta, children):
        return _Element("group", tuple(children), meta.column, meta.end_column)

    def words(self, meta, children):
        return Words(" ".join(children), children[0].column, children[-1].end_column)

    def mission_room(self, meta, children):
        return children[0] if children and isinstance(children[0], Words) else None

    def bounds(self, meta, children):
        numbers = [float(c) for c in children]
        lower, upper = (0.0, numbers[0]) if len(numbers) == 1 else numbers
        return self._bounds(lower, upper, meta.column, meta.end_column)

    def _bounds(self, lower: float, upper: float, column: int, end_column: int):
        if lower < 0 or upper < 0:
            self._fail("time bounds cannot be negative: they are seconds from the start",
                       column, end_column)
        if lower > upper:
            self._fail(f"the time bounds are the wrong way round: {lower:g} > {upper:g}",
                       column, end_column, hint=f"write ({upper:g},{lower:g})")
        return lower, upper

    def mission_words(self, meta, children):
        agent, action, target, room, (lower, upper) = children
        word = lambda t: Words(str(t), t.column, t.end_column)  # noqa: E731
        return MissionCommand(self.source, word(agent), word(action), word(target), room,
                              lower, upper)

    def mission_list(self, meta, children):
        if len(children) != len(_MISSION_ELEMENTS):
            where = children[len(_MISSION_ELEMENTS)] if len(children) > len(_MISSION_ELEMENTS) \
                else None
            column, end = (where.column, where.end_column) if where else (meta.column,
                                                                          meta.end_column)
            self._fail(f"a mission has {len(_MISSION_ELEMENTS)} elements, not {len(children)}",
                       column, end, hint="agent type, action, target class, room type, "
                                         "time bounds")
        names = []
        for index, (element, (what, example)) in enumerate(zip(children, _MISSION_ELEMENTS)):
            ordinal = ("1st", "2nd", "3rd", "4th", "5th")[index]
            if index < 4:
                if element.kind != "name" or not element.value:
                    self._fail(f"the {ordinal} element, the {what}, must be a name such as "
                               f"{example}", element.column, element.end_column)
                names.append(Words(str(element.value).lower(), element.column,
                                   element.end_column))
                continue
            pair = element.value if element.kind == "group" else ()
            if len(pair) != 2 or any(p.kind != "number" for p in pair):
                self._fail(f"the {ordinal} element, the {what}, must be two numbers such as "
                           f"{example}", element.column, element.end_column)
            lower, upper = self._bounds(pair[0].value, pair[1].value, element.column,
                                        element.end_column)
        agent, action, target, room = names
        return MissionCommand(self.source, agent, action, target,
                              None if room.text == "any" else room, lower, upper)


def parse_mission(text: str) -> MissionCommand:
    """Read a mission command, in the thesis' list form or in words.

    Examples
    --------
    >>> m = parse_mission('["robot", "move-and-water", "plant", "hallway", (0,3600)]')
    >>> m.agent.text, m.action.text, m.target.text, m.room.text, m.lower, m.upper
    ('robot', 'move-and-water', 'plant', 'hallway', 0.0, 3600.0)
    >>> parse_mission("mission robot move-and-water plant any room within 0..600").room is None
    True

    Raises
    ------
    CommandSyntaxError
        For a command that is not a mission, naming the element that is wrong and what it
        should be.
    """
    source = text.strip()
    if not source:
        raise CommandSyntaxError("empty mission", text, 1,
                                 expected=f"a mission such as {MISSION_EXAMPLE}")
    try:
        tree: Tree = _parser().parse(_normalise(source), start="mission")
    except UnexpectedInput as error:
        raise _syntax_error(source, error, "mission") from None
    try:
        return _ToMission(source).transform(tree)
    except VisitError as error:
        raise error.orig_exc from None


# Terminals that only a command's argument takes: out of place, what they matched is a character
# the sentence cannot hold (Lark's contextual lexer names the terminal that would take it).
_ARGUMENTS = frozenset({"PATH", "DISTURBANCE", "RMPL"})


def _syntax_error(source: str, error: UnexpectedInput, what: str = "question",
                  slip: Callable[[str, int], str] | None = None) -> CommandSyntaxError:
    slip = slip or keyword_slip
    if isinstance(error, UnexpectedEOF) or (isinstance(error, UnexpectedToken)
                                            and error.token.type == "$END"):
        column = len(source) + 1
        return CommandSyntaxError(f"the {what} ends too early", source, column,
                                  expected=_expected(error.expected),
                                  hint=slip(source, column))
    misplaced = (isinstance(error, UnexpectedToken) and error.token.type in _ARGUMENTS
                 and error.token.type not in error.expected)
    if isinstance(error, UnexpectedCharacters) or (
            misplaced and not source[error.column - 1].isalnum()):
        column = error.column
        allowed = error.allowed if isinstance(error, UnexpectedCharacters) else error.expected
        return CommandSyntaxError(f"unexpected character {source[column - 1]!r}", source, column,
                                  expected=_expected(allowed or ()),
                                  hint=slip(source, column))
    token = error.token
    column = token.column
    if misplaced:   # a word or a number that only an argument's terminal matched whole
        token = re.match(r"[\w.-]+", source[column - 1:]).group(0)
    close = did_you_mean(str(token).lower(), _words_of(error.expected), cutoff=0.75)
    return CommandSyntaxError(f"unexpected '{token}'", source, column, len(token),
                              expected=_expected(error.expected),
                              hint=(f"did you mean '{close}' instead of '{token}'?" if close
                                    else slip(source, column + len(token))))


# ------------------------------------------------------------ command lines


class Verb(enum.Enum):
    """What a command line asks for: one of the command words, a question, a mission, RMPL."""

    HELP = "help"
    ASK = "ask"
    MISSION = "mission"
    VERIFY = "verify"
    PLAN = "plan"
    EXPLAIN = "explain"
    SHOW = "show"
    EXECUTE = "execute"
    STEP = "step"
    RUN = "run"
    PAUSE = "pause"
    RESUME = "resume"
    ABORT = "abort"
    RESET = "reset"
    LOAD = "load"
    WORLD = "world"
    EXPORT = "export"
    MAP = "map"
    SOURCE = "source"
    QUIT = "quit"
    RMPL = "rmpl"


class Topic(enum.Enum):
    """What a command word is about: show's topic, load's kind, map's layer."""

    PLAN = "plan"
    RMPL = "rmpl"
    TPN = "tpn"
    MODEL = "model"
    REGIONS = "regions"
    STATE = "state"
    WORLD = "world"
    DSG = "dsg"
    VEHICLES = "vehicles"
    DOMAIN = "domain"


@dataclass(frozen=True, slots=True)
class Command:
    """One command line as the grammar read it.

    ``topic`` is show's topic, load's kind (``DOMAIN`` for ``load domain``) or map's layer;
    ``subject`` the command help asks about, as written; ``number`` is step's count or
    execute's seed; ``paths`` are the paths as written (their case kept, quotes removed);
    ``disturbances`` execute's, as written; ``text`` the question, the mission or the RMPL of
    the line as written.
    """

    source: str
    verb: Verb
    topic: Topic | None = None
    subject: str | None = None
    number: int | None = None
    paths: tuple[str, ...] = ()
    disturbances: tuple[str, ...] = ()
    text: str = ""


def _whole_number(source: str, token: Token, what: str) -> int:
    text = str(token)
    if not text.isdigit() or int(text) < 1:
        raise CommandSyntaxError(f"'{text}' is not {what}", source, token.column, len(text),
                                 expected="a whole number above 0")
    return int(text)


def _read_command(source: str, tree: Tree) -> Command:
    """The Command of one of command.lark's ``command`` alternatives."""
    kind = str(tree.data)
    tokens = [c for c in tree.children if isinstance(c, Token)]
    subtrees = [c for c in tree.children if isinstance(c, Tree)]

    def written(token: Token) -> str:
        text = source[token.start_pos:token.end_pos]
        return text[1:-1] if token.type == "STRING" else text

    paths = tuple(written(t) for t in tokens if t.type in ("PATH", "STRING"))
    if kind in ("query",):
        return Command(source, Verb.ASK, text=source)
    if kind in ("mission_list", "mission_words"):
        return Command(source, Verb.MISSION, text=source)
    if kind == "rmpl":
        return Command(source, Verb.RMPL, text=source[tokens[0].start_pos:])
    if kind in ("verify", "plan") and subtrees:
        mission = subtrees[0].meta
        return Command(source, Verb(kind), text=source[mission.start_pos:mission.end_pos])
    if kind in ("help", "show", "map", "load"):
        words = str(subtrees[0].children[0]) if subtrees else None
        if kind == "help":
            return Command(source, Verb.HELP, subject=words)
        return Command(source, Verb(kind), topic=None if words is None else Topic(words),
                       paths=paths)
    if kind == "load_domain":
        return Command(source, Verb.LOAD, topic=Topic.DOMAIN, paths=paths)
    if kind == "step":
        number = _whole_number(source, tokens[0], "a number of events") if tokens else None
        return Command(source, Verb.STEP, number=number)
    if kind == "execute":
        seeds = [t for t in tokens if t.type == "NUMBER"]
        return Command(source, Verb.EXECUTE,
                       number=_whole_number(source, seeds[0], "a seed") if seeds else None,
                       disturbances=tuple(written(t) for t in tokens
                                          if t.type == "DISTURBANCE"))
    return Command(source, Verb(kind), paths=paths)


def _what(source: str) -> str:
    """What a line that does not parse was most likely meant to be, for its error message."""
    first = _normalise(source).split(" ", 1)[0]
    if source.startswith("[") or first == "mission":
        return "mission"
    return "command" if first in _command_only_words() else "question"


def parse_command(text: str) -> Command:
    """Read one command line: a command word and its arguments, a question, a mission or RMPL.

    Examples
    --------
    >>> parse_command("step 3")
    Command(source='step 3', verb=<Verb.STEP: 'step'>, topic=None, subject=None, number=3, \
paths=(), disturbances=(), text='')
    >>> parse_command("load dsg Files/Office.json").paths
    ('Files/Office.json',)
    >>> parse_command("where is run").verb
    <Verb.ASK: 'ask'>

    Raises
    ------
    CommandSyntaxError
        For a line the grammar does not accept: the column, a caret, what was expected there
        and, when a word looks like a slip for a keyword, a did-you-mean.
    """
    source = text.strip()
    if not source:
        raise CommandSyntaxError("empty command", text, 1,
                                 expected="a command, a question or a mission ('help' lists "
                                          "them)")
    try:
        tree: Tree = _parser().parse(_normalise(source), start="command")
    except UnexpectedInput as error:
        raise _syntax_error(source, error, _what(source), _command_slip) from None
    return _read_command(source, tree.children[0])


def _command_slip(text: str, upto: int) -> str:
    """A did-you-mean for a first word that is a slip for a command word (``stpe`` for
    ``step``: as long, give or take a letter, so that ``plants`` is not taken for ``plan``),
    else for a later word that is a slip for a keyword of questions and missions.

    >>> _command_slip("stpe 3", 6)
    "did you mean 'step' instead of 'stpe'?"
    """
    first = _normalise(text).split(" ", 1)[0]
    if first.isalpha() and first not in command_words():
        close = did_you_mean(first, [w for w in _command_only_words()
                                     if abs(len(w) - len(first)) <= 1], cutoff=0.75)
        if close:
            return f"did you mean '{close}' instead of '{first}'?"
    return keyword_slip(text, upto)


def _keyword_order() -> dict[str, int]:
    return {t.name: i for i, t in enumerate(_parser().terminals)}


@lru_cache(maxsize=1)
def _fillers() -> frozenset[str]:
    """The terminals that are names (``room``) or articles (``the``): words, not keywords to
    offer."""
    articles = {symbol.name for rule in _parser().rules if rule.origin.name == "_article"
                for symbol in rule.expansion}
    return frozenset(articles | {"ROOM", "ROOMS"})


def _words_of(names) -> tuple[str, ...]:
    """The keywords among terminal names, in the order the grammar first uses them."""
    parser, order, fillers = _parser(), _keyword_order(), _fillers()
    found = []
    for name in sorted(names, key=lambda n: order.get(n, len(order))):
        if name in fillers:
            continue
        try:
            pattern = parser.get_terminal(name).pattern
        except KeyError:
            continue
        if pattern.type == "str" and pattern.value.isalpha():
            found.append(pattern.value)
    return tuple(found)


@lru_cache(maxsize=1)
def command_words() -> tuple[str, ...]:
    """The words a command line can start with: the command words, then the question words.

    >>> command_words()[:4]
    ('help', 'verify', 'plan', 'explain')
    """
    first = _words_of(_parser().parse_interactive("", start="command").accepts())
    question = set(_words_of(_parser().parse_interactive("", start="query").accepts()))
    return (tuple(w for w in first if w not in question)
            + tuple(w for w in first if w in question))


@lru_cache(maxsize=1)
def _command_only_words() -> frozenset[str]:
    question = set(_words_of(_parser().parse_interactive("", start="query").accepts()))
    return frozenset(set(command_words()) - question - {"mission"})


@dataclass(frozen=True, slots=True)
class NextWords:
    """What the grammar takes after a line's beginning: its keywords there, in the grammar's
    order, and whether a name (a class, a room, an object), a path or a number fits."""

    keywords: tuple[str, ...]
    names: bool
    paths: bool
    numbers: bool


def next_words(prefix: str) -> NextWords:
    """What may come after ``prefix`` (completion asks this with the text before its word).

    A prefix the grammar cannot read takes nothing more.

    >>> next_words("show ").keywords
    ('plan', 'rmpl', 'tpn', 'model', 'regions', 'state')
    >>> next_words("load world ").paths, next_words("where is ").names
    (True, True)
    """
    interactive = _parser().parse_interactive(_normalise(prefix), start="command")
    try:
        interactive.exhaust_lexer()
    except UnexpectedInput:
        return NextWords((), False, False, False)
    accepted = interactive.accepts()
    paths = "PATH" in accepted
    names = bool(accepted & {"WORD", "REF"}) or ("STRING" in accepted and not paths)
    return NextWords(_words_of(accepted), names, paths, "NUMBER" in accepted)

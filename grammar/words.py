"""The words a user reads: did-you-mean, articles, plurals, lists, and the lexicon of class names.

One home for turning names into English ("4 trash cans", "an office", "did you mean 'plant'?") and
English back into class names (synonyms, plurals). It knows no scene graph and no domain: callers
pass the names they know. A world's ``labels.yaml`` extends the default lexicon (Lexicon.from_yaml).
"""

from __future__ import annotations

import difflib
from collections.abc import Collection, Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import yaml

from grammar.errors import GroundplanError

__all__ = [
    "did_you_mean",
    "close_matches",
    "suggest",
    "one_of",
    "article",
    "plural",
    "singular",
    "LexiconError",
    "Lexicon",
    "DEFAULT",
]


def close_matches(word: str, candidates: Iterable[str], *, cutoff: float = 0.6,
                  most: int = 3) -> tuple[str, ...]:
    """Up to ``most`` candidates close to ``word``, closest first (difflib's ratio).

    Candidates are taken once each; ties go the same way whatever order they come in.

    >>> close_matches("plnt", ["plant", "plants", "paint", "robot"])
    ('plant', 'plants', 'paint')
    """
    unique = sorted(set(candidates))
    return tuple(difflib.get_close_matches(word, unique, n=most, cutoff=cutoff))


def did_you_mean(word: str, candidates: Iterable[str], *, cutoff: float = 0.6) -> str | None:
    """The candidate closest to ``word``, or None when none is close enough.

    Parameters
    ----------
    word
        What the user wrote.
    candidates
        The names that would have been right there.
    cutoff
        How alike (0 to 1, difflib's ratio) a candidate must be to count.

    Examples
    --------
    >>> did_you_mean("defclas", ["defclass", "defpackage"])
    'defclass'
    >>> did_you_mean("xyz", ["defclass"]) is None
    True
    """
    found = close_matches(word, candidates, cutoff=cutoff, most=1)
    return found[0] if found else None


def suggest(word: str, candidates: Iterable[str], *, cutoff: float = 0.6, what: str = "",
            shown: str = "'{}'", most: int = 1, listed: int = 8) -> str:
    """The hint for a word that names nothing: a did-you-mean, else (given ``what``) the names known.

    Parameters
    ----------
    word, candidates, cutoff
        As in did_you_mean.
    what
        What the candidates are ("class"); when none is close, the hint lists them, or says none
        is defined. Empty: no hint then.
    shown
        How a match is written: ``"'{}'"`` quotes it, ``":{}"`` writes a keyword, ``"{}"`` bare.
    most
        How many matches to offer, joined by "or".
    listed
        How many known names a listing shows before "...".

    Examples
    --------
    >>> suggest("plnt", ["plant", "robot"])
    "did you mean 'plant'?"
    >>> suggest("lower-bond", ["lower-bound", "upper-bound"], shown=":{}")
    'did you mean :lower-bound?'
    >>> suggest("xyz", ["plant", "robot"], what="class")
    'known classes: plant, robot'
    >>> suggest("xyz", [], what="initarg")
    'no initarg is defined'
    >>> suggest("xyz", ["plant"])
    ''
    """
    candidates = sorted(set(candidates))
    found = close_matches(word, candidates, cutoff=cutoff, most=most)
    if found:
        return "did you mean " + " or ".join(shown.format(f) for f in found) + "?"
    if not what:
        return ""
    if not candidates:
        return f"no {what} is defined"
    more = ", ..." if len(candidates) > listed else ""
    return f"known {plural(what)}: " + ", ".join(candidates[:listed]) + more


def one_of(items: Iterable[str]) -> str:
    """Items as a reader lists alternatives: "a", "a or b", "a, b or c" (each once, in order).

    >>> one_of([":lower-bound", ":upper-bound", ":lower-bound", ":slack"])
    ':lower-bound, :upper-bound or :slack'
    """
    unique = list(dict.fromkeys(items))
    if len(unique) <= 1:
        return "".join(unique)
    return ", ".join(unique[:-1]) + " or " + unique[-1]


def article(noun: str) -> str:
    """"an" before a vowel letter, "a" otherwise (by spelling, not by sound).

    >>> article("office"), article("unused"), article("id"), article("plant")
    ('an', 'an', 'an', 'a')
    """
    return "an" if noun[:1].lower() in ("a", "e", "i", "o", "u") else "a"


def plural(noun: str, count: int = 2) -> str:
    """The word for ``count`` of a thing; in a phrase, the last word takes the ending.

    >>> plural("couch"), plural("bookshelf"), plural("plant", 1), plural("trash can")
    ('couches', 'bookshelves', 'plant', 'trash cans')
    """
    if count == 1:
        return noun
    if noun.endswith(("s", "sh", "ch", "x")):
        return noun + "es"
    if noun.endswith("f"):
        return noun[:-1] + "ves"
    if noun.endswith("y") and noun[-2:-1] not in ("a", "e", "i", "o", "u"):
        return noun[:-1] + "ies"
    return noun + "s"


def singular(noun: str) -> tuple[str, ...]:
    """The forms a (possibly plural) word may stand for, the word itself first.

    >>> singular("hallways")
    ('hallways', 'hallway')
    >>> "bookshelf" in singular("bookshelves")
    True
    >>> singular("trash cans")
    ('trash cans', 'trash can')
    """
    head, _, last = noun.rpartition(" ")
    forms = [last]
    if last.endswith("ies"):
        forms.append(last[:-3] + "y")
    if last.endswith("ves"):
        forms += [last[:-3] + "f", last[:-3] + "fe"]
    if last.endswith("es"):
        forms.append(last[:-2])
    if last.endswith("s") and not last.endswith("ss"):
        forms.append(last[:-1])
    return tuple(dict.fromkeys(f"{head} {f}" if head else f for f in forms))


class LexiconError(GroundplanError, ValueError):
    """A labels file that cannot be read as a lexicon; the message names file:line."""


def _frozen(mapping: Mapping[str, str]) -> Mapping[str, str]:
    return MappingProxyType(dict(mapping))


@dataclass(frozen=True)
class Lexicon:
    """Class names and the words a user reads and writes for them.

    Parameters
    ----------
    display
        Class name -> the words shown for it ("trashcan" -> "trash can"); a class not listed is
        shown by its name.
    synonyms
        A word a user may write -> the class it means ("trash" -> "trashcan").

    Examples
    --------
    >>> DEFAULT.count(4, "trashcan"), DEFAULT.count(1, "plant"), DEFAULT.count(10, "seat")
    ('4 trash cans', '1 plant', '10 seats')
    >>> DEFAULT.canonical("trash cans"), DEFAULT.canonical("sofas"), DEFAULT.canonical("plants")
    ('trashcan', 'couch', 'plant')
    """

    display: Mapping[str, str] = field(default_factory=dict)
    synonyms: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "display", _frozen(self.display))
        object.__setattr__(self, "synonyms", _frozen(self.synonyms))

    @property
    def classes(self) -> frozenset[str]:
        """The class names this lexicon speaks of."""
        return frozenset(self.display) | frozenset(self.synonyms.values())

    def canonical(self, word: str, known: Collection[str] = ()) -> str | None:
        """The class a word names: a class, a synonym or a displayed name, or the singular of one.

        ``known`` adds class names the lexicon does not list (a scene's own classes). Forms are
        tried most likely first (the word as written, then its singulars); None when none names a
        class.

        >>> DEFAULT.canonical("bins"), DEFAULT.canonical("hallways", known={"hallway"})
        ('trashcan', 'hallway')
        >>> DEFAULT.canonical("spaceships") is None
        True
        """
        classes = self.classes | frozenset(known)
        shown = {words: name for name, words in self.display.items()}
        for form in singular(word):
            if form in classes:
                return form
            for table in (self.synonyms, shown):
                if form in table:
                    return table[form]
        return None

    def noun(self, name: str) -> str:
        """The words shown for a class: ``noun("trashcan") == "trash can"``."""
        return self.display.get(name, name)

    def count(self, n: int, name: str) -> str:
        """``n`` and the noun for that many of a class: "4 trash cans", "1 plant"."""
        return f"{n} {plural(self.noun(name), n)}"

    def merged(self, other: Lexicon) -> Lexicon:
        """This lexicon with ``other``'s entries added; where both say something, ``other`` wins."""
        return Lexicon({**self.display, **other.display}, {**self.synonyms, **other.synonyms})

    @classmethod
    def from_yaml(cls, text: str, source: str) -> Lexicon:
        """Read a ``labels.yaml``: two optional mappings of words, ``display`` and ``synonyms``.

        Words are lower-cased, as the command language reads them::

            display:            # class name -> the words shown for it
              trashcan: trash can
            synonyms:           # a word a user may write -> the class it means
              bin: trashcan

        Raises
        ------
        LexiconError
            For text that is not YAML, a key other than those two, or an entry that is not a
            word mapped to a word; the message names ``source:line``.

        Examples
        --------
        >>> Lexicon.from_yaml("synonyms:\\n  Bin: trashcan\\n", "labels.yaml").synonyms["bin"]
        'trashcan'
        >>> Lexicon.from_yaml("synonym:\\n  bin: trashcan\\n", "labels.yaml")
        Traceback (most recent call last):
        grammar.words.LexiconError: labels.yaml:1: unknown key 'synonym'; did you mean 'synonyms'?
        """
        try:
            root = yaml.compose(text, Loader=yaml.SafeLoader)
        except yaml.YAMLError as error:
            mark = getattr(error, "problem_mark", None)
            line = f":{mark.line + 1}" if mark is not None else ""
            problem = getattr(error, "problem", None) or str(error)
            raise LexiconError(f"{source}{line}: not YAML: {problem}") from None
        if root is None:
            return cls()
        tables: dict[str, dict[str, str]] = {"display": {}, "synonyms": {}}
        for key, value in _mapping(root, source, "a labels file"):
            name = _word(key, source, "a key")
            if name not in tables:
                hint = suggest(name, tables)
                raise LexiconError(f"{source}:{key.start_mark.line + 1}: unknown key {name!r}"
                                   + (f"; {hint}" if hint else "; the keys are display and synonyms"))
            if isinstance(value, yaml.ScalarNode) and value.tag.endswith(":null"):
                continue
            for word, meaning in _mapping(value, source, name):
                tables[name][_word(word, source, f"a word in {name}")] = _word(
                    meaning, source, f"what {word.value!r} means in {name}")
        return cls(tables["display"], tables["synonyms"])


def _mapping(node: yaml.Node, source: str, what: str) -> list[tuple[yaml.Node, yaml.Node]]:
    if not isinstance(node, yaml.MappingNode):
        raise LexiconError(f"{source}:{node.start_mark.line + 1}: {what} must be a mapping of "
                           f"words to words")
    return node.value


def _word(node: yaml.Node, source: str, what: str) -> str:
    text = node.value.strip().lower() if isinstance(node, yaml.ScalarNode) else ""
    if not text or node.tag.endswith((":null", ":bool")):
        raise LexiconError(f"{source}:{node.start_mark.line + 1}: {what} must be a word")
    return text


DEFAULT = Lexicon(
    display={"trashcan": "trash can"},
    synonyms={
        "trash can": "trashcan", "trash": "trashcan", "bin": "trashcan", "garbage can": "trashcan",
        "wastebasket": "trashcan", "sofa": "couch", "refrigerator": "fridge",
        "picture": "painting", "potted plant": "plant", "houseplant": "plant",
        "bookcase": "bookshelf", "wc": "toilet", "basin": "sink", "seat": "chair",
    },
)

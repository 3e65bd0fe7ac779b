"""grammar.words: did-you-mean, articles, plurals and the lexicon, in the words users read."""

from __future__ import annotations

import difflib

import pytest
from hypothesis import given
from hypothesis import strategies as st

from grammar.errors import GroundplanError
from grammar.words import (
    DEFAULT,
    Lexicon,
    LexiconError,
    article,
    close_matches,
    did_you_mean,
    one_of,
    plural,
    singular,
    suggest,
)

lower_words = st.from_regex(r"[a-z]{1,12}", fullmatch=True)
nouns = st.lists(lower_words, min_size=1, max_size=3).map(" ".join)


def _closest(word: str, candidates: list[str], cutoff: float) -> str | None:
    """The oracle: the candidate with the highest similarity ratio, ties to the greatest string."""
    scored = [(difflib.SequenceMatcher(None, c, word).ratio(), c) for c in set(candidates)]
    scored = [pair for pair in scored if pair[0] >= cutoff]
    return max(scored)[1] if scored else None


@given(lower_words, st.lists(lower_words, max_size=8), st.randoms())
def test_did_you_mean_is_the_closest_whatever_the_order(word, candidates, random):
    shuffled = list(candidates)
    random.shuffle(shuffled)
    assert did_you_mean(word, candidates) == did_you_mean(word, shuffled)
    assert did_you_mean(word, candidates) == _closest(word, candidates, 0.6)


def test_did_you_mean_honours_the_cutoff():
    assert did_you_mean("wher", ["where", "is"]) == "where"
    assert did_you_mean("wher", ["where"], cutoff=0.95) is None
    assert did_you_mean("anything", []) is None


def test_close_matches_offers_each_candidate_once():
    assert close_matches("kitchn", ["kitchen", "kitchen", "kitchens"]) == ("kitchen", "kitchens")


@pytest.mark.parametrize("arguments, options, hint", [
    # The parser's option hint: a keyword, bare.
    (("lower-bond", ["lower-bound", "upper-bound"]), {"shown": ":{}"},
     "did you mean :lower-bound?"),
    # The parser's form-word hint: bare.
    (("defclas", ["defclass", "defpackage"]), {"shown": "{}"}, "did you mean defclass?"),
    # The domain's hints: quoted, or the known names.
    (("plnt", ["plant", "robot"]), {"what": "class"}, "did you mean 'plant'?"),
    (("zzz", ["plant", "robot"]), {"what": "class"}, "known classes: plant, robot"),
    (("zzz", [f"p{i}" for i in range(10)]), {"what": "parameter"},
     "known parameters: p0, p1, p2, p3, p4, p5, p6, p7, ..."),
    (("zzz", []), {"what": "initarg"}, "no initarg is defined"),
    # The query's hint: up to three, joined by or.
    (("plnts", ["plant", "plants", "robot"]), {"shown": "{}", "most": 3},
     "did you mean plants or plant?"),
    (("zzz", ["plant"]), {}, ""),
])
def test_suggest_writes_each_callers_hint(arguments, options, hint):
    assert suggest(*arguments, **options) == hint


def test_one_of_lists_alternatives_once_each():
    assert one_of([]) == ""
    assert one_of(["a"]) == "a"
    assert one_of(["a", "b"]) == "a or b"
    assert one_of(["a", "b", "a", "c"]) == "a, b or c"


@pytest.mark.parametrize("noun, expected", [
    ("office", "an"), ("unused", "an"), ("id", "an"), ("elevator", "an"), ("Archive", "an"),
    ("plant", "a"), ("robot", "a"), ("trash can", "a"), ("", "a"),
])
def test_article(noun, expected):
    assert article(noun) == expected


@pytest.mark.parametrize("noun, expected", [
    ("plant", "plants"), ("couch", "couches"), ("box", "boxes"), ("glass", "glasses"),
    ("bookshelf", "bookshelves"), ("city", "cities"), ("day", "days"), ("trash can", "trash cans"),
    ("conference room", "conference rooms"), ("dish", "dishes"),
])
def test_plural_of_current_nouns(noun, expected):
    assert plural(noun) == expected
    assert plural(noun, 1) == noun
    assert plural(noun, 0) == expected


@given(nouns)
def test_singular_undoes_plural(noun):
    assert noun in singular(plural(noun))


@given(nouns)
def test_singular_offers_the_word_itself_first_and_each_form_once(noun):
    forms = singular(noun)
    assert forms[0] == noun
    assert len(set(forms)) == len(forms)
    head = noun.rpartition(" ")[0]
    assert all(form.rpartition(" ")[0] == head for form in forms)


def test_singular_of_current_plurals():
    assert singular("hallways") == ("hallways", "hallway")
    assert "bookshelf" in singular("bookshelves")
    assert "city" in singular("cities")
    assert singular("glass") == ("glass",)


def test_default_lexicon_counts_in_words():
    assert DEFAULT.count(4, "trashcan") == "4 trash cans"
    assert DEFAULT.count(1, "trashcan") == "1 trash can"
    assert DEFAULT.count(1, "plant") == "1 plant"
    assert DEFAULT.count(10, "seat") == "10 seats"
    assert DEFAULT.count(0, "couch") == "0 couches"
    assert DEFAULT.noun("robot") == "robot"


@pytest.mark.parametrize("word, expected", [
    ("trashcan", "trashcan"), ("trashcans", "trashcan"), ("trash", "trashcan"),
    ("bins", "trashcan"), ("trash cans", "trashcan"), ("garbage cans", "trashcan"),
    ("sofas", "couch"), ("seat", "chair"), ("potted plants", "plant"), ("plants", "plant"),
    ("spaceship", None),
])
def test_default_lexicon_canonical(word, expected):
    assert DEFAULT.canonical(word) == expected


def test_canonical_takes_the_classes_a_scene_knows():
    assert DEFAULT.canonical("lamps") is None
    assert DEFAULT.canonical("lamps", known={"lamp"}) == "lamp"
    # The word as written wins over its singular: a class may be called "glasses".
    assert DEFAULT.canonical("glasses", known={"glasses", "glass"}) == "glasses"


def test_lexicon_is_frozen():
    with pytest.raises(TypeError):
        DEFAULT.synonyms["x"] = "y"  # type: ignore[index]


def test_merged_lets_the_other_lexicon_win():
    world = Lexicon(display={"trashcan": "waste bin", "couch": "settee"},
                    synonyms={"trash": "recycling", "pot": "plant"})
    merged = DEFAULT.merged(world)
    assert merged.noun("trashcan") == "waste bin"
    assert merged.canonical("settees") == "couch"
    assert merged.canonical("trash") == "recycling"
    assert merged.canonical("pots") == "plant"
    assert merged.canonical("sofa") == "couch"
    assert DEFAULT.canonical("trash") == "trashcan"


def test_from_yaml_reads_display_and_synonyms():
    text = "display:\n  trashcan: Trash Can\n  tv: television\nsynonyms:\n  telly: tv\n"
    lexicon = Lexicon.from_yaml(text, "labels.yaml")
    assert lexicon == Lexicon({"trashcan": "trash can", "tv": "television"}, {"telly": "tv"})
    assert lexicon.count(2, "tv") == "2 televisions"
    assert lexicon.canonical("tellies") == "tv"
    assert Lexicon.from_yaml("", "empty.yaml") == Lexicon()
    assert Lexicon.from_yaml("display:\n", "half.yaml") == Lexicon()


@pytest.mark.parametrize("text, where, words", [
    ("display: [1, 2\n", "labels.yaml:2", "not YAML"),
    ("- trash\n", "labels.yaml:1", "a labels file must be a mapping"),
    ("display:\n  a: b\nsynonym:\n  bin: trashcan\n", "labels.yaml:3",
     "unknown key 'synonym'; did you mean 'synonyms'?"),
    ("colours:\n  a: b\n", "labels.yaml:1", "the keys are display and synonyms"),
    ("synonyms:\n  - bin\n", "labels.yaml:2", "synonyms must be a mapping"),
    ("synonyms:\n  bin: [trashcan]\n", "labels.yaml:2", "what 'bin' means in synonyms must be a word"),
    ("synonyms:\n  bin:\n", "labels.yaml:2", "must be a word"),
    ("display:\n  a: b\n  yes: c\n", "labels.yaml:3", "a word in display must be a word"),
])
def test_from_yaml_names_the_line_of_a_bad_file(text, where, words):
    with pytest.raises(LexiconError) as caught:
        Lexicon.from_yaml(text, "labels.yaml")
    assert isinstance(caught.value, GroundplanError)
    assert str(caught.value).startswith(where + ":")
    assert words in str(caught.value)

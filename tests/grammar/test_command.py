"""grammar.command: the query sentences, their dataclasses, and syntax errors with carets."""

from __future__ import annotations

import pickle

import pytest
from hypothesis import given, strategies as st

from grammar.command import (CommandError, CommandSyntaxError, ContainsQuery, ContentsQuery,
                             CountQuery, NearQuery, ObjectsQuery, Ref, RoomsWithQuery, WhereQuery,
                             Words, keywords, parse_mission, parse_query)


@pytest.mark.parametrize("text, kind, fields", [
    ("plants in hallway?", ObjectsQuery, {"cls": "plants", "room": "hallway"}),
    ("Where are the plants in the hallways?", ObjectsQuery, {"cls": "plants", "room": "hallways"}),
    ("list chairs", ObjectsQuery, {"cls": "chairs", "room": None}),
    ("does the conference room contain a painting?", ContainsQuery,
     {"room": "conference room", "cls": "painting"}),
    ("is there a fridge in the kitchen?", ContainsQuery, {"room": "kitchen", "cls": "fridge"}),
    ("are there plants?", ContainsQuery, {"room": None, "cls": "plants"}),
    ("where is plant-3?", WhereQuery, {"target": "plant-3"}),
    ("where is O(12)", WhereQuery, {"target": "O(12)"}),
    ("what is in R(2)?", ContentsQuery, {"room": "R(2)"}),
    ("what does the kitchen contain", ContentsQuery, {"room": "kitchen"}),
    ("which rooms contain a plant?", RoomsWithQuery, {"cls": "plant"}),
    ("how many plants are in the hallways?", CountQuery, {"cls": "plants", "room": "hallways"}),
    ("how many chairs are there", CountQuery, {"cls": "chairs", "room": None}),
    ("plants within 5 m of plant-3", NearQuery, {"cls": "plants", "target": "plant-3"}),
    ("what is within 2.5 meters of p(62856)?", NearQuery, {"cls": None, "target": "p(62856)"}),
])
def test_sentences(text, kind, fields):
    query = parse_query(text)
    assert type(query) is kind
    assert query.source == text
    for name, expected in fields.items():
        value = getattr(query, name)
        assert (None if value is None else value.text) == expected


def test_positions_and_ids():
    query = parse_query("does the conference room contain a painting?")
    assert query.room == Words("conference room", 10, 25)
    assert parse_query("where is 8070450532247991688").target == Ref(
        "8070450532247991688", 10, 29)
    assert parse_query("what is within 2.5 m of p(1)").distance == 2.5


@pytest.mark.parametrize("text, name", [
    ("where is s", "s"), ("where is room-3", "room-3"), ("where is mission", "mission"),
    ("where is seconds", "seconds"), ("what is in room-3", "room-3"),
    ("plants within 5 m of s", "s"), ("which rooms contain s", "s"),
])
def test_keywords_are_reserved_only_where_the_grammar_takes_them(text, name):
    query = parse_query(text)
    words = getattr(query, "target", None) or getattr(query, "room", None) or query.cls
    assert words.text == name


def test_a_mission_room_may_be_named_s_and_s_is_still_the_unit_after_the_bounds():
    mission = parse_mission("mission robot move-and-water plant s within 0..10 s")
    assert mission.room.text == "s" and mission.upper == 10


def test_a_keyword_slip_inside_words_reaches_the_engine_as_words():
    # 'many' is a keyword only after 'how': here the sentence is a class the scene will reject
    assert parse_query("hw many plants").cls.text == "hw many plants"


def test_case_is_folded_except_in_node_ids():
    assert parse_query("PLANTS In Hallways").cls.text == "plants"
    assert parse_query("where is P(3)").target.text == "P(3)"


@pytest.mark.parametrize("text, message, column, hint", [
    ("wher is plant-3", "unexpected 'is'", 6, "did you mean 'where' instead of 'wher'?"),
    ("plants in", "ends too early", 10, ""),
    ("plants within x m of plant-3", "unexpected 'x'", 15, ""),
    ("plants % kitchen", "unexpected character '%'", 8, ""),
    ("where iss plant-3", "unexpected 'iss'", 7, "did you mean 'is' instead of 'iss'?"),
    ("how mny plants", "unexpected 'mny'", 5, "did you mean 'many' instead of 'mny'?"),
    ("whre is plant-3", "unexpected 'is'", 6, "did you mean 'where' instead of 'whre'?"),
    ("   ", "empty question", 1, ""),
])
def test_syntax_errors(text, message, column, hint):
    with pytest.raises(CommandSyntaxError, match=message) as caught:
        parse_query(text)
    assert caught.value.column == column
    assert caught.value.hint == hint
    lines = str(caught.value).splitlines()
    assert lines[2].index("^") == 4 + column - 1   # the caret sits under the column


def test_expected_words_are_listed():
    with pytest.raises(CommandSyntaxError) as caught:
        parse_query("plants in")
    assert "a word" in caught.value.expected and "the" in caught.value.expected


def test_errors_survive_pickling():
    error = CommandSyntaxError("unexpected 'is'", "wher is x", 6, 2, hint="h")
    again = pickle.loads(pickle.dumps(error))
    assert type(again) is CommandSyntaxError and str(again) == str(error)


def test_keywords():
    assert {"where", "within", "contain", "many"} <= set(keywords())
    assert "plant" not in keywords()


WORDS = st.sampled_from(["plants", "in", "the", "hallway", "where", "is", "what", "within", "3",
                         "m", "of", "p(3)", "does", "contain", "a", "how", "many", "?", "%",
                         "which", "rooms", "conference", "room"])


@given(st.lists(WORDS, max_size=8))
def test_any_word_salad_parses_or_fails_cleanly(words):
    text = " ".join(words)
    try:
        parse_query(text)
    except CommandError as error:
        assert 1 <= error.column <= len(text.strip()) + 1

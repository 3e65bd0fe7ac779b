"""grammar.command's command lines: every command word's form, the words reserved only where the
grammar takes them (names from the corpus graphs included), completion's next words, and errors
with a column, a caret and a did-you-mean."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import given, strategies as st

from grammar.command import (CommandSyntaxError, Topic, Verb, command_words, keywords,
                             next_words, parse_command, parse_query)
from grammar.symbols import MISSION_EXAMPLE


@pytest.mark.parametrize("line, verb, fields", [
    ("help", Verb.HELP, {"subject": None, "topic": None}),
    ("help run", Verb.HELP, {"subject": "run"}),
    ("help (", Verb.HELP, {"subject": "("}),
    ("?", Verb.HELP, {"subject": None}),
    ("verify " + MISSION_EXAMPLE, Verb.VERIFY, {"text": MISSION_EXAMPLE}),
    ("plan", Verb.PLAN, {"text": "", "paths": ()}),
    ("plan a.rmpl Dir/B.rmpl", Verb.PLAN, {"paths": ("a.rmpl", "Dir/B.rmpl")}),
    ("plan mission robot move-and-water plant hallway within 0..60", Verb.PLAN,
     {"text": "mission robot move-and-water plant hallway within 0..60"}),
    ("plan " + MISSION_EXAMPLE, Verb.PLAN, {"text": MISSION_EXAMPLE}),
    ("explain", Verb.EXPLAIN, {}),
    *[(f"show {t}", Verb.SHOW, {"topic": Topic(t)})
      for t in ("plan", "rmpl", "tpn", "model", "regions", "state")],
    ("execute", Verb.EXECUTE, {"number": None, "disturbances": ()}),
    ("execute seed 3 noise:0.05 push block:R(3)/R(4)", Verb.EXECUTE,
     {"number": 3, "disturbances": ("noise:0.05", "push", "block:R(3)/R(4)")}),
    ("step", Verb.STEP, {"number": None}),
    ("step 12", Verb.STEP, {"number": 12}),
    *[(word, Verb(word), {}) for word in ("run", "pause", "resume", "abort", "reset", "quit")],
    ("exit", Verb.QUIT, {}),
    ("load world office", Verb.LOAD, {"topic": Topic.WORLD, "paths": ("office",)}),
    ("load dsg $GROUNDPLAN_CORPUS/dsg/B45.json", Verb.LOAD,
     {"topic": Topic.DSG, "paths": ("$GROUNDPLAN_CORPUS/dsg/B45.json",)}),
    ("load domain a.rmpl 'my b.rmpl'", Verb.LOAD,
     {"topic": Topic.DOMAIN, "paths": ("a.rmpl", "my b.rmpl")}),
    ("load vehicles fleet.yaml", Verb.LOAD, {"topic": Topic.VEHICLES, "paths": ("fleet.yaml",)}),
    ("world", Verb.WORLD, {"paths": ()}),
    ("world Office.sparkdsg", Verb.WORLD, {"paths": ("Office.sparkdsg",)}),
    ("export My-Run", Verb.EXPORT, {"paths": ("My-Run",)}),
    ("map", Verb.MAP, {"topic": None}),
    ("map regions", Verb.MAP, {"topic": Topic.REGIONS}),
    ("source script.txt", Verb.SOURCE, {"paths": ("script.txt",)}),
    (MISSION_EXAMPLE, Verb.MISSION, {"text": MISSION_EXAMPLE}),
    ("mission robot move-and-water plant any room within 0..600", Verb.MISSION, {}),
    ("(defclass Gadget ()\n  ())", Verb.RMPL, {"text": "(defclass Gadget ()\n  ())"}),
    ("plants in hallway?", Verb.ASK, {"text": "plants in hallway?"}),
    ("show plants in hallway", Verb.ASK, {}),
])
def test_every_command_form(line, verb, fields):
    command = parse_command(line)
    assert command.verb is verb and command.source == line.strip()
    for name, expected in fields.items():
        assert getattr(command, name) == expected


@pytest.mark.parametrize("line, name", [
    ("where is run", "run"), ("where is step", "step"), ("where is s", "s"),
    ("what is in room-3", "room-3"), ("plants in s?", "s"), ("where is map", "map"),
    ("plants near load", "load"), ("which rooms contain source", "source"),
    ("where is mission", "mission"), ("what is in reset", "reset"),
])
def test_command_words_are_names_past_the_first_word(line, name):
    command = parse_command(line)
    assert command.verb is Verb.ASK
    query = parse_query(command.text)
    words = getattr(query, "target", None) or getattr(query, "room", None) or query.cls
    assert words.text == name


_ARTICLES = {"the", "a", "an", "any", "all", "some"}
_NAME = st.from_regex(r"[a-z][a-z0-9_]{0,8}(-[a-z0-9_]{1,4}){0,2}", fullmatch=True)


@given(_NAME.filter(lambda n: n not in _ARTICLES))
def test_any_word_is_an_object_name_after_where_is(name):
    """Whatever the word, a keyword or a command word included, 'where is WORD' asks for it."""
    command = parse_command(f"where is {name}")
    assert command.verb is Verb.ASK
    assert parse_query(command.text).target.text == name


def _corpus_names() -> list[str]:
    folder = os.environ.get("GROUNDPLAN_CORPUS")
    if not folder:
        return []
    from engine.scene.dsg import SceneGraphError, load_scene_graph
    from engine.scene.query import SceneIndex

    names = set()
    for path in sorted((Path(folder) / "dsg").glob("*.json")):
        try:
            index = SceneIndex(load_scene_graph(path))
        except SceneGraphError:
            continue   # a file spark-dsg cannot read is the scene tests' to report
        names |= set(index.by_name) | set(index.room_by_name)
    return sorted(names)


def test_names_from_the_corpus_graphs_parse_as_names(corpus):
    names = _corpus_names()
    assert names
    for name in names:
        where = parse_command(f"where is {name}")
        assert where.verb is Verb.ASK, name
        assert parse_query(where.text).target.text == name
        inside = parse_query(parse_command(f"what is in {name}").text)
        assert inside.room.text == name


@pytest.mark.parametrize("line, message, column, caret, hint", [
    ("step two", "unexpected 'two'", 6, "^^^", ""),
    ("step 0", "'0' is not a number of events", 6, "^", ""),
    ("stpe 3", "unexpected '3'", 6, "^", "did you mean 'step' instead of 'stpe'?"),
    ("load worlds x", "unexpected 'worlds'", 6, "^^^^^^",
     "did you mean 'world' instead of 'worlds'?"),
    ("load", "the command ends too early", 5, "^", ""),
    ("show plan now", "unexpected 'now'", 11, "^^^", ""),
    ("run fast", "unexpected 'fast'", 5, "^^^^", ""),
    ("execute seed x", "unexpected 'x'", 14, "^", ""),
    ("map % x", "unexpected character '%'", 5, "^", ""),
    ("mission robot", "the mission ends too early", 14, "^", ""),
])
def test_errors_point_at_the_column(line, message, column, caret, hint):
    with pytest.raises(CommandSyntaxError) as caught:
        parse_command(line)
    error = caught.value
    assert error.message == message and error.column == column
    assert str(error).splitlines()[2] == "    " + " " * (column - 1) + caret
    assert error.hint == hint


def test_plants_is_not_taken_for_a_slip_of_plan():
    with pytest.raises(CommandSyntaxError) as caught:
        parse_command("plants % kitchen")
    assert caught.value.hint == ""


def test_the_words_a_line_starts_with_and_what_follows():
    first = command_words()
    assert first[:3] == ("help", "verify", "plan") and "where" in first and "run" in first
    assert "step" not in keywords()    # a command word is reserved first on a line only
    assert next_words("show ").keywords == ("plan", "rmpl", "tpn", "model", "regions", "state")
    assert next_words("load world ").paths and not next_words("load world ").names
    assert next_words("step ").numbers and next_words("where is ").names
    assert next_words("run ").keywords == () and not next_words("run ").names
    assert next_words("where is %") == next_words("%")   # a prefix it cannot read takes nothing

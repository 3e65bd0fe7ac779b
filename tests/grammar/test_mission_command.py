"""Mission commands: the thesis' list form and the words form, and a message per wrong element."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from grammar.command import CommandSyntaxError, MissionCommand, parse_mission, parse_query
from grammar.symbols import MISSION_EXAMPLE


def fields(mission: MissionCommand):
    return (mission.agent.text, mission.action.text, mission.target.text,
            mission.room.text if mission.room else None, mission.lower, mission.upper)


def test_the_thesis_form():
    mission = parse_mission(MISSION_EXAMPLE)
    assert fields(mission) == ("robot", "move-and-water", "plant", "hallway", 0, 3600)
    assert (mission.action.column, mission.action.end_column) == (11, 27)


@pytest.mark.parametrize("text, expected", [
    ("mission robot move-and-water plant hallway within 0..3600",
     ("robot", "move-and-water", "plant", "hallway", 0, 3600)),
    ("mission robot move-and-water plant hallway within 3600 s",
     ("robot", "move-and-water", "plant", "hallway", 0, 3600)),
    ("mission robot move-and-inspect painting conference room within 10..20.5 seconds",
     ("robot", "move-and-inspect", "painting", "conference room", 10, 20.5)),
    ("mission robot move-and-water plant any room within 0..600",
     ("robot", "move-and-water", "plant", None, 0, 600)),
    ("[robot, move-and-water, plant, any, (0, 60)]",
     ("robot", "move-and-water", "plant", None, 0, 60)),
    ("['robot', 'move-and-water', 'Plant', 'conference room', (+5, 7200)]",
     ("robot", "move-and-water", "plant", "conference room", 5, 7200)),
])
def test_the_same_mission_in_other_spellings(text, expected):
    assert fields(parse_mission(text)) == expected


@pytest.mark.parametrize("text, message, column", [
    ('["robot", "move-and-water", "plant", (0,3600)]', "a mission has 5 elements, not 4", 1),
    ('["robot", "move-and-water", "plant", "hallway", (0,3600), "x"]',
     "a mission has 5 elements, not 6", 59),
    ('["robot", "move-and-water", 5, "hallway", (0,3600)]',
     'the 3rd element, the target class, must be a name such as "plant"', 29),
    ('["robot", (1, 2), "plant", "hallway", (0,3600)]',
     'the 2nd element, the action, must be a name', 11),
    ('["robot", "move-and-water", "plant", "hallway", 3600]',
     "the 5th element, the time bounds, must be two numbers such as (0,3600)", 49),
    ('["robot", "move-and-water", "plant", "hallway", (0, "a")]',
     "the 5th element, the time bounds, must be two numbers", 49),
    ('["robot", "move-and-water", "plant", "hallway", (3600,0)]',
     "the time bounds are the wrong way round: 3600 > 0", 49),
    ('["robot", "move-and-water", "plant", "hallway", (-5,10)]',
     "time bounds cannot be negative", 49),
    ('["robot", "move-and-water", "plant", "hallway", (0,3600)', "the mission ends too early", 57),
    ("mission robot move-and-water plant hallway", "the mission ends too early", 43),
    ("", "empty mission", 1),
])
def test_a_malformed_mission_says_which_element_is_wrong(text, message, column):
    with pytest.raises(CommandSyntaxError) as caught:
        parse_mission(text)
    assert message in caught.value.message
    assert caught.value.column == column


def test_the_wrong_way_round_hint_gives_the_fix():
    with pytest.raises(CommandSyntaxError, match=r"write \(0,3600\)"):
        parse_mission('["robot", "move-and-water", "plant", "hallway", (3600, 0)]')


def test_questions_still_read_as_questions():
    assert parse_query("plants in hallways?").cls.text == "plants"


names = st.from_regex(r"[a-z][a-z0-9]{0,6}(-[a-z0-9]{1,5}){0,2}", fullmatch=True).filter(
    lambda n: n not in {"any", "mission", "within", "s", "seconds", "room", "rooms"})


@given(names, names, names, names, st.integers(0, 10**6), st.integers(0, 10**6))
def test_any_list_mission_reads_back_its_elements(agent, action, target, room, a, b):
    lower, upper = sorted((a, b))
    text = f'["{agent}", "{action}", "{target}", "{room}", ({lower},{upper})]'
    assert fields(parse_mission(text)) == (agent, action, target, room, lower, upper)

"""The thesis listings: as printed each parses or is reported at its slip with the fix; corrected,
each parses."""

from __future__ import annotations

from pathlib import Path

import pytest

from grammar import ast
from grammar.errors import RMPLSyntaxError
from grammar.parse import parse_file

THESIS = Path(__file__).parents[1] / "fixtures" / "thesis"

SLIPS = {
    # listing: (line, column, words the message or hint must contain)
    "listing-3.1": (13, 52, ["unterminated string", "begins at line 13, column 5", 'add " before )))']),
    "listing-3.2": (6, 53, ["unmatched )", "delete this )"]),
    "listing-3.4": (2, 4, ["without a space", "did you mean :objects?"]),
    "listing-3.5": (3, 15, ["call of a program named slack", "(:slack t)"]),
    "listing-6.2.2": (11, 5, ["option :documentation has no value", ':documentation "']),
}


@pytest.mark.parametrize("name", sorted(SLIPS))
def test_a_printed_listing_is_reported_at_its_slip(name: str):
    line, column, words = SLIPS[name]
    with pytest.raises(RMPLSyntaxError) as caught:
        parse_file(THESIS / "printed" / f"{name}.rmpl")
    error = caught.value
    assert (error.line, error.column) == (line, column)
    for word in words:
        assert word in str(error)


def test_the_printed_listing_without_a_slip_parses():
    assert parse_file(THESIS / "printed" / "listing-3.3.rmpl").control_programs[0].name == (
        "move-and-water")


def _location(name: str) -> ast.Application:
    return ast.Application("location", (ast.Variable(name),))


def _integer_slot(documentation: str | None = None) -> ast.Slot:
    return ast.Slot("location", initarg="location", type=ast.SymbolType("integer"),
                    accessor="location", documentation=documentation)


# Each corrected listing's forms, read off its text by hand: nil and t are the booleans, a
# keyword's colon is dropped, a slot's unset options are None.
CORRECTED = {
    "listing-3.1": (ast.DefClass("plant", (), (
        ast.Slot("watered", initform=ast.Boolean(False), type=ast.SymbolType("boolean"),
                 accessor="watered",
                 documentation="A boolean stating if the plant has been watered."),
        _integer_slot("The graph location of the plant as an integer."))),),
    "listing-3.2": (ast.ControlProgram("water", ("robot", "plant"), ast.Primitive(
        requires=ast.Conjunction((ast.Timed(ast.When.OVER_ALL, ast.Equality(
            _location("robot"), _location("plant"))),)),
        effect=ast.Timed(ast.When.AT_END, ast.Equality(
            ast.Application("watered", (ast.Variable("plant"),)), ast.Boolean(True))),
        duration=ast.Duration(lower=2, upper=5))),),
    "listing-3.3": (ast.ControlProgram("move-and-water", ("robot", "plant"), ast.Sequence((
        ast.Call("move", (ast.Variable("robot"), _location("plant"))),
        ast.Call("water", (ast.Variable("robot"), ast.Variable("plant")))), slack=True)),),
    "listing-3.4": (ast.InitialState("start-state", (), (
        ast.ObjectDefinition("plant-1", "plant", (
            ast.InitArg("location", ast.Integer(8070450532247991688)),)),
        ast.ObjectDefinition("plant-2", "plant", (
            ast.InitArg("location", ast.Integer(8070450532247997291)),)),
        ast.ObjectDefinition("plant-3", "plant", (
            ast.InitArg("location", ast.Integer(8070450532247954865)),)),
        ast.ObjectDefinition("robot-1", "robot", (
            ast.InitArg("id", ast.Integer(1)),
            ast.InitArg("location", ast.Integer(5774839202384754346)))))),),
    "listing-3.5": (ast.ControlProgram(
        "main", ("robot-1", "plant-1", "plant-2", "plant-3"), ast.WithTemporalConstraint(
            ast.Sequence(tuple(ast.Call("move-and-water", (ast.Variable("robot-1"),
                                                           ast.Variable(f"plant-{k}")))
                               for k in (1, 2, 3)), slack=True), lower=5, upper=100)),),
    "listing-6.2.2": (ast.DefClass("class1", (), (_integer_slot(),)),
                      ast.DefClass("class2", (), (_integer_slot(
                          "The graph location of the object."),))),
}


def test_every_corrected_listing_is_checked():
    assert sorted(p.stem for p in (THESIS / "corrected").glob("*.rmpl")) == sorted(CORRECTED)


@pytest.mark.parametrize("name", sorted(CORRECTED))
def test_every_corrected_listing_parses(name: str):
    assert parse_file(THESIS / "corrected" / f"{name}.rmpl").forms == CORRECTED[name]


def test_the_corrected_mission_reads_as_the_thesis_means_it():
    main = parse_file(THESIS / "corrected" / "listing-3.5.rmpl").control_programs[0]
    assert main.name == "main" and main.parameters == ("robot-1", "plant-1", "plant-2", "plant-3")
    assert (main.body.lower, main.body.upper) == (5, 100)
    assert main.body.body.slack is True and len(main.body.body.steps) == 3
    state = parse_file(THESIS / "corrected" / "listing-3.4.rmpl").initial_states[0]
    assert state.objects[0].initargs[0].value.value == 8070450532247991688

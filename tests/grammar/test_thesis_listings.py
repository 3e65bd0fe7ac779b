"""The thesis listings: as printed each parses or is reported at its slip with the fix; corrected,
each parses."""

from __future__ import annotations

from pathlib import Path

import pytest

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


@pytest.mark.parametrize("path", sorted((THESIS / "corrected").glob("*.rmpl")),
                         ids=lambda p: p.stem)
def test_every_corrected_listing_parses(path: Path):
    assert parse_file(path).forms


def test_the_corrected_mission_reads_as_the_thesis_means_it():
    main = parse_file(THESIS / "corrected" / "listing-3.5.rmpl").control_programs[0]
    assert main.name == "main" and main.parameters == ("robot-1", "plant-1", "plant-2", "plant-3")
    assert (main.body.lower, main.body.upper) == (5, 100)
    assert main.body.body.slack is True and len(main.body.body.steps) == 3
    state = parse_file(THESIS / "corrected" / "listing-3.4.rmpl").initial_states[0]
    assert state.objects[0].initargs[0].value.value == 8070450532247991688

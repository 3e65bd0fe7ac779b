"""Conformance with real Kirk files from the shared corpus (skipped without GROUNDPLAN_CORPUS)."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from grammar.emit import emit
from grammar.errors import RMPLSyntaxError
from grammar.parse import parse, parse_file

BROKEN = {
    # file: (line of the first bad token, words the message must hold)
    "case-two-sim-pointenv.lisp": (113, ["text outside any form", "pasted shell prompt"]),
    "multi-drone-multi-mission.lisp": (47, ["text outside any form", "no assignments"]),
}


def kirk_files(corpus: Path) -> list[Path]:
    return sorted((corpus / "rmpl" / "kirk").glob("*.lisp"))


def test_the_corpus_says_which_files_are_broken(corpus: Path):
    with open(corpus / "SOURCES.tsv", newline="") as handle:
        rows = {row["file"]: row["notes"] for row in csv.DictReader(handle, delimiter="\t")}
    broken = {Path(name).name for name, notes in rows.items()
              if name.startswith("rmpl/kirk/") and notes.startswith("NOT valid")}
    assert broken == set(BROKEN)


def test_every_valid_kirk_file_parses_and_round_trips(corpus: Path):
    valid = [p for p in kirk_files(corpus) if p.name not in BROKEN]
    assert len(valid) == 7
    for path in valid:
        program = parse_file(path)
        assert program.control_programs, path.name
        assert any(p.name == "main" for p in program.control_programs), path.name
        assert parse(emit(program)) == program, path.name


def test_contingent_durations_with_observation_delays_are_read(corpus: Path):
    program = parse_file(corpus / "rmpl" / "kirk" / "case-one.lisp")
    start = next(p for p in program.control_programs if p.name == "start-mission-one-drone-one")
    duration = start.body.duration
    assert (duration.lower, duration.upper, duration.min_observation_delay,
            duration.max_observation_delay, duration.contingent) == (1, 600, 5, 10, True)


@pytest.mark.parametrize("name", sorted(BROKEN))
def test_a_broken_file_is_rejected_at_its_first_bad_token(corpus: Path, name: str):
    line, words = BROKEN[name]
    with pytest.raises(RMPLSyntaxError) as caught:
        parse_file(corpus / "rmpl" / "kirk" / name)
    assert caught.value.line == line and caught.value.column == 1
    for word in words:
        assert word in str(caught.value)

"""Golden tests of the syntax errors: every message, with its place, caret, expectation and hint.

Each golden/errors/NAME.rmpl is a broken program and NAME.txt the whole message it must produce.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import pytest

from grammar.errors import RMPLSyntaxError
from grammar.parse import parse

GOLDEN = Path(__file__).parent / "golden" / "errors"
CASES = sorted(GOLDEN.glob("*.rmpl"))


@pytest.mark.parametrize("path", CASES, ids=lambda p: p.stem)
def test_error_message_is_the_golden_one(path: Path):
    with pytest.raises(RMPLSyntaxError) as caught:
        parse(path.read_text(), path.name)
    assert str(caught.value) + "\n" == path.with_suffix(".txt").read_text()


def test_there_is_a_golden_message_for_each_kind_of_mistake():
    names = {p.stem for p in CASES}
    assert {"unknown-option", "duplicate-option", "misplaced-options", "unclosed",
            "unclosed-then-next", "extra-close"} <= names


def test_the_error_carries_its_parts():
    with pytest.raises(RMPLSyntaxError) as caught:
        parse("(define-control-program w ()\n  (declare (primitive)\n"
              "    (duration (simple :lower-bond 2))))", "w.rmpl")
    error = caught.value
    assert (error.file, error.line, error.column, error.width) == ("w.rmpl", 3, 23, 11)
    assert error.source_line == "    (duration (simple :lower-bond 2))))"
    assert error.caret == " " * 22 + "^" * 11
    assert error.hint == "did you mean :lower-bound?"
    assert ":max-observation-delay" in error.expected
    assert error.location == "w.rmpl:3:23"


def test_the_caret_keeps_the_tabs_of_the_source_line():
    with pytest.raises(RMPLSyntaxError) as caught:
        parse("(define-control-program m ()\n\t(sequence (:slak t) (a)))")
    assert caught.value.caret == "\t" + " " * 11 + "^^^^^"


def test_the_error_survives_pickling_for_worker_threads_and_processes():
    with pytest.raises(RMPLSyntaxError) as caught:
        parse("(defclas a () ())")
    copy = pickle.loads(pickle.dumps(caught.value))
    assert str(copy) == str(caught.value) and copy.hint == caught.value.hint


def test_the_error_is_a_value_error_and_a_groundplan_error():
    from grammar.errors import GroundplanError

    with pytest.raises(GroundplanError):
        parse(")")
    with pytest.raises(ValueError):
        parse(")")

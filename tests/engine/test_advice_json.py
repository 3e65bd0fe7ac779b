"""The ``advice`` of ``mission --json`` is what docs/formats.md says it is.

The paragraph of the docs is read here and each key and value it names is checked against what
engine.advice writes, for a verified advice (the example the docs quote) and one that is not.
"""

from __future__ import annotations

import re
from fractions import Fraction
from pathlib import Path

from engine.advice import Advice, Setter
from engine.planning.qsp import Relaxation

FORMATS = Path(__file__).parents[2] / "docs" / "formats.md"
RAISE = Relaxation("main.rmpl:11", "<= 30", Fraction(30), Fraction("64.084"),
                   "raise the upper bound of main (main.rmpl:11) from 30 to 64.084")


def _paragraph() -> str:
    text = FORMATS.read_text()
    start = text.index("`advice` (engine/advice.py")
    return " ".join(text[start:text.index("\n\n", start)].split())


def test_every_key_written_is_documented_and_every_documented_key_written():
    paragraph = _paragraph()
    document = Advice((RAISE,), Setter.EXECUTION, 3, True).to_json()
    keys = paragraph[paragraph.index("Keys:"):paragraph.index("`relaxations` (each")]
    documented = re.findall(r"`(\w+)` \(", keys) + ["relaxations"]
    assert sorted(documented) == sorted(document)
    inner = paragraph[paragraph.index("`relaxations` (each"):]
    (relaxation,) = document["relaxations"]
    for key in relaxation:
        assert f"`{key}`" in inner, key
    for setter in Setter:
        assert f"`{setter.name.lower()}`" in keys


def test_the_documented_example_is_what_a_verified_advice_writes():
    paragraph = _paragraph()
    (relaxation,) = Advice((RAISE,), Setter.EXECUTION, 3, True).to_json()["relaxations"]
    assert relaxation["old"] == "30" and relaxation["new"] == "64.084"
    assert '(`"30"`, `"64.084"`)' in paragraph
    assert relaxation["needs"] == "a nominal execution needs 64.084 s"
    assert f"`{relaxation['needs']}`" in paragraph
    assert relaxation["text"].endswith("from 30 to 64.084: a nominal execution needs 64.084 s")


def test_an_advice_that_does_not_hold_says_why():
    paragraph = _paragraph()
    why = "a nominal execution: the door is shut (after 6 relaxations tried)"
    document = Advice((RAISE,), Setter.TRAJECTORY, 6, False, why).to_json()
    assert document["verified"] is False and document["message"] == why
    assert document["set_by"] == "trajectory"
    (relaxation,) = document["relaxations"]
    assert relaxation["text"].endswith(f", though the mission still fails then: {why}")
    assert "`..., though the mission still fails then: MESSAGE`" in paragraph

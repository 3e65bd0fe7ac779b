"""Parsing benchmarks: a large generated initial state and a long sequence of calls.

The baseline is the same text split by one regular-expression tokenizer: the floor for any parser
written in Python, so the ratio says how much the grammar and AST cost on top of reading tokens.
"""

from __future__ import annotations

import re

from bench.harness import Case, register
from grammar.parse import parse

_TOKENS = re.compile(r'\s+|;[^\n]*|"(?:[^"\\]|\\.)*"|[()]|[^\s()";]+')


def initial_state_text(objects: int) -> str:
    """An initial state of ``objects`` plants and one robot, as the mission translator writes it."""
    base = 8070450532247991688
    lines = [f"    (plant-{i} (make-instance 'plant :location {base + 7919 * i}))"
             for i in range(objects)]
    lines.append("    (robot-1 (make-instance 'robot :id 1 :location 5774839202384754346))")
    return "(define-initial-state start-state ()\n  (:objects\n" + "\n".join(lines) + "))\n"


def sequence_text(calls: int) -> str:
    """A main program of ``calls`` move-and-water calls in one sequence."""
    steps = "\n".join(f"      (move-and-water robot-1 plant-{i})" for i in range(calls))
    return ("(define-control-program main (robot-1)\n"
            "  (with-temporal-constraint (simple-temporal :lower-bound 0 :upper-bound 3600)\n"
            "    (sequence (:slack t)\n" + steps + ")))\n")


def _case(text: str, what: str) -> Case:
    return Case(
        size=f"{len(text.encode()) / 1e6:.2f} MB, {what}",
        run=lambda: parse(text, "bench.rmpl"),
        baseline_name="regex tokenizer",
        baseline=lambda: _TOKENS.findall(text),
    )


@register("parse-initial-state")
def parse_initial_state() -> Case:
    return _case(initial_state_text(10_000), "10,000 objects")


@register("parse-sequence")
def parse_sequence() -> Case:
    return _case(sequence_text(5_000), "5,000 calls")

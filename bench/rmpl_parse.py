"""Parsing benchmarks: a large generated initial state and a long sequence of calls.

Three baselines for the same text. The regex tokenizer splits it with one regular expression: the
floor for any parser written in Python, so that ratio says how much the grammar and AST cost on
top of reading tokens. Stock Lark (LALR, ``lexer="contextual"``, the same grammar and lexer
settings) builds its own parse tree: that ratio says what groundplan's parse costs against Lark
used as it comes. The ``lex-`` rows build Lark's parse tree both ways, with grammar/lexer.py and
with Lark's contextual lexer, so that their ratio is the lexers' alone: grammar/lexer.py stays only
while it is at least 1.3x faster there (ratio 0.77 or less). The target is 1 MB/s on the initial
state (size over median).
"""

from __future__ import annotations

import re
from functools import lru_cache
from typing import Callable

from lark import Lark

from bench.harness import Case, register
from grammar.lexer import RMPLLexer
from grammar.parse import GRAMMAR, FormWordsAsNames, parse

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


@lru_cache(maxsize=2)
def _stock_lark(lexer: type[RMPLLexer] | str = "contextual") -> Lark:
    postlex = FormWordsAsNames() if lexer == "contextual" else None
    return Lark(GRAMMAR.read_text(encoding="utf-8"), parser="lalr", lexer=lexer, postlex=postlex,
                maybe_placeholders=False)


def _case(text: str, what: str, baseline_name: str, baseline: Callable[[], object]) -> Case:
    return Case(
        size=f"{len(text.encode()) / 1e6:.2f} MB, {what}",
        run=lambda: parse(text, "bench.rmpl"),
        baseline_name=baseline_name,
        baseline=baseline,
    )


def _floor(text: str, what: str) -> Case:
    return _case(text, what, "regex tokenizer", lambda: _TOKENS.findall(text))


def _against_lark(text: str, what: str) -> Case:
    lark = _stock_lark()
    return _case(text, what, "stock Lark, contextual lexer, parse tree", lambda: lark.parse(text))


@register("parse-initial-state")
def parse_initial_state() -> Case:
    return _floor(initial_state_text(10_000), "10,000 objects")


@register("parse-sequence")
def parse_sequence() -> Case:
    return _floor(sequence_text(5_000), "5,000 calls")


@register("parse-initial-state-vs-lark")
def parse_initial_state_vs_lark() -> Case:
    return _against_lark(initial_state_text(10_000), "10,000 objects")


@register("parse-sequence-vs-lark")
def parse_sequence_vs_lark() -> Case:
    return _against_lark(sequence_text(5_000), "5,000 calls")


def _lexers(text: str, what: str) -> Case:
    ours, lark = _stock_lark(RMPLLexer), _stock_lark()
    return Case(size=f"{len(text.encode()) / 1e6:.2f} MB, {what}, Lark's parse tree",
                run=lambda: ours.parse(text),
                baseline_name="the same with Lark's contextual lexer",
                baseline=lambda: lark.parse(text))


@register("lex-initial-state-vs-lark-lexer")
def lex_initial_state_vs_lark_lexer() -> Case:
    return _lexers(initial_state_text(10_000), "10,000 objects")


@register("lex-sequence-vs-lark-lexer")
def lex_sequence_vs_lark_lexer() -> Case:
    return _lexers(sequence_text(5_000), "5,000 calls")

"""The AST walkers against recursive oracles, and trees nested far deeper than Python's stack."""

from __future__ import annotations

import sys
from dataclasses import fields, is_dataclass
from importlib.resources import files
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from rmpl_strategies import programs

from grammar import ast
from grammar.emit import emit
from grammar.parse import parse, parse_file

OFFICE_DOMAIN = Path(str(files("engine.scene.worlds") / "office/domain.rmpl"))  # as installed


# ---------------------------------------------------------------- oracles: the plain recursive walks


def _oracle_nodes(node):
    yield node
    for f in fields(node):
        if f.name in ("span", "file"):
            continue
        value = getattr(node, f.name)
        for child in value if isinstance(value, tuple) else (value,):
            if is_dataclass(child):
                yield from _oracle_nodes(child)


def _oracle_bodies(body):
    yield body
    children = ()
    if isinstance(body, ast.Sequence):
        children = body.steps
    elif isinstance(body, ast.Parallel):
        children = body.branches
    elif isinstance(body, ast.Choose):
        children = tuple(a.body for a in body.alternatives)
    elif isinstance(body, ast.WithTemporalConstraint):
        children = (body.body,)
    for child in children:
        yield from _oracle_bodies(child)


def _oracle_calls(body):
    if isinstance(body, ast.Call):
        return [body]
    if isinstance(body, ast.Sequence):
        return [c for step in body.steps for c in _oracle_calls(step)]
    if isinstance(body, ast.Parallel):
        return [c for branch in body.branches for c in _oracle_calls(branch)]
    if isinstance(body, ast.Choose):
        return [c for alternative in body.alternatives for c in _oracle_calls(alternative.body)]
    if isinstance(body, ast.WithTemporalConstraint):
        return _oracle_calls(body.body)
    return []


def _oracle_expressions(node):
    if isinstance(node, (ast.Conjunction, ast.Disjunction)):
        for item in node.items:
            yield from _oracle_expressions(item)
    elif isinstance(node, ast.Negation):
        yield from _oracle_expressions(node.item)
    elif isinstance(node, ast.Timed):
        yield from _oracle_expressions(node.condition)
    elif isinstance(node, ast.Equality):
        yield from _oracle_expressions(node.left)
        yield from _oracle_expressions(node.right)
    elif isinstance(node, ast.Application):
        yield node
        for argument in node.arguments:
            yield from _oracle_expressions(argument)
    elif isinstance(node, ast.Call):
        for argument in node.arguments:
            yield from _oracle_expressions(argument)


def _oracle_equalities(node):
    if isinstance(node, ast.Equality):
        yield node
    elif isinstance(node, (ast.Conjunction, ast.Disjunction)):
        for item in node.items:
            yield from _oracle_equalities(item)
    elif isinstance(node, (ast.Negation, ast.Timed)):
        yield from _oracle_equalities(node.item if isinstance(node, ast.Negation)
                                      else node.condition)


def _ids(nodes):
    return [id(n) for n in nodes]


def _programs_to_check(program: ast.Program):
    for form in program.control_programs:
        body = form.body
        if isinstance(body, ast.Primitive):
            for condition in (body.requires, body.effect):
                if condition is not None:
                    yield "condition", condition
        else:
            yield "body", body


def _check_walkers(program: ast.Program) -> None:
    # Built ASTs carry no spans, so walk's order is the fields' order, the oracle's too.
    if all(n.span is ast.NO_SPAN for n in ast.walk(program) if hasattr(n, "span")):
        assert _ids(ast.walk(program)) == _ids(_oracle_nodes(program))
    else:
        assert sorted(_ids(ast.walk(program))) == sorted(_ids(_oracle_nodes(program)))
    for kind, node in _programs_to_check(program):
        if kind == "body":
            assert _ids(ast.bodies(node)) == _ids(_oracle_bodies(node))
            assert _ids(ast.calls(node)) == _ids(_oracle_calls(node))
            for call in ast.calls(node):
                assert _ids(ast.expressions(call)) == _ids(_oracle_expressions(call))
        else:
            assert _ids(ast.expressions(node)) == _ids(_oracle_expressions(node))
            assert _ids(ast.equalities(node)) == _ids(_oracle_equalities(node))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(programs)
def test_walkers_agree_with_the_recursive_oracles(program):
    _check_walkers(program)
    _check_walkers(parse(emit(program)))


def test_walkers_agree_on_the_office_domain():
    program = parse_file(OFFICE_DOMAIN)
    _check_walkers(program)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(programs)
def test_walk_of_parsed_text_is_in_source_order(program):
    parsed = parse(emit(program))
    starts = [(n.span.line, n.span.column) for n in ast.walk(parsed)
              if not isinstance(n, ast.Program)]
    assert starts == sorted(starts)


def test_walk_follows_the_text_where_options_come_before_the_body():
    text = ("(define-control-program go (r)\n"
            "  (choose (with-choice :guard (= (charged r) t) :reward 2 (move r))))")
    choice = parse(text).control_programs[0].body.alternatives[0]
    kinds = [type(n).__name__ for n in ast.walk(choice)]
    assert kinds == ["Alternative", "Equality", "Application", "Variable", "Boolean", "Call",
                     "Variable"]


def test_expressions_skips_bodies_and_bare_values():
    assert list(ast.expressions(ast.Sequence((ast.Call("a", (ast.Variable("x"),)),)))) == []
    assert list(ast.expressions(ast.Variable("x"))) == []


# ---------------------------------------------------------------- deep nesting


def _nested_sequences(depth: int) -> str:
    return ("(define-control-program deep (r)\n" + "(sequence " * depth + "(move r)"
            + ")" * depth + ")\n")


@pytest.mark.parametrize("depth", [500, pytest.param(5_000, marks=pytest.mark.slow)])
def test_deeply_nested_sequences_parse_emit_and_walk(depth):
    assert depth > sys.getrecursionlimit() // 3
    program = parse(_nested_sequences(depth))
    body = program.control_programs[0].body
    nested = list(ast.bodies(body))
    assert len(nested) == depth + 1
    assert all(isinstance(b, ast.Sequence) for b in nested[:-1])
    assert [c.program for c in ast.calls(body)] == ["move"]
    # Program, ControlProgram, the sequences, the call and its argument.
    assert sum(1 for _ in ast.walk(program)) == depth + 4
    text = emit(program)
    lines = text.splitlines()
    # Past column 100 even (move r) no longer fits on its line, so it breaks too.
    assert len(lines) == depth + 3
    assert [lines[-2].strip(), lines[-1].strip()] == ["(move", "r" + ")" * (depth + 2)]
    # Each level indents two more spaces: the layout, not only the parentheses, survived.
    assert all(line.startswith("  " * index + "(sequence")
               for index, line in enumerate(lines[1:-2], start=1))
    assert emit(parse(text)) == text


@pytest.mark.parametrize("depth", [500, pytest.param(5_000, marks=pytest.mark.slow)])
def test_deeply_nested_conditions_emit_and_walk(depth):
    condition: ast.Condition = ast.Equality(ast.Application("ready", (ast.Variable("r"),)),
                                            ast.Boolean(True))
    for _ in range(depth):
        condition = ast.Negation(condition)
    program = ast.Program((ast.ControlProgram("p", ("r",), ast.Primitive(requires=condition)),))
    assert [e.function for e in ast.expressions(condition)] == ["ready"]
    assert len(list(ast.equalities(condition))) == 1
    text = emit(program)
    assert text.count("(not") == depth
    assert emit(parse(text)) == text

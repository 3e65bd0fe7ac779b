"""Hypothesis strategies for well-formed RMPL ASTs, shared by the grammar property tests."""

from __future__ import annotations

from hypothesis import strategies as st

from grammar import ast
from grammar.symbols import Word

# Words a generated name must avoid: form words read back as forms, and a first step named
# "slack" is reported as the (slack :t) slip.
_RESERVED = {w.value for w in Word} | {"slack"}

names = st.from_regex(r"[a-z][a-z0-9?!*+<>=/-]{0,10}", fullmatch=True).filter(
    lambda n: n not in _RESERVED)
symbol_texts = st.from_regex(r"[a-z0-9][a-z0-9-]{0,10}", fullmatch=True)
numbers = st.integers() | st.floats(allow_nan=False, allow_infinity=False)
bounds = st.none() | st.integers(min_value=0, max_value=10**6) | st.floats(
    min_value=0, max_value=1e6, allow_nan=False)


def _distinct(items, key):
    return st.lists(items, max_size=4, unique_by=key).map(tuple)


atoms = st.one_of(
    st.builds(ast.Variable, names),
    st.builds(ast.Integer, st.integers()),
    st.builds(ast.Float, st.floats(allow_nan=False, allow_infinity=False)),
    st.builds(ast.String, st.text(max_size=12)),
    st.builds(ast.Keyword, symbol_texts),
    st.builds(ast.Quoted, symbol_texts),
    st.builds(ast.Uninterned, symbol_texts),
    st.builds(ast.Boolean, st.booleans()),
)

expressions = st.recursive(
    atoms,
    lambda inner: st.builds(ast.Application, names, st.lists(inner, max_size=3).map(tuple)),
    max_leaves=6,
)

conditions = st.recursive(
    st.builds(ast.Equality, expressions, expressions),
    lambda inner: st.one_of(
        st.builds(ast.Conjunction, st.lists(inner, max_size=3).map(tuple)),
        st.builds(ast.Disjunction, st.lists(inner, max_size=3).map(tuple)),
        st.builds(ast.Negation, inner),
        st.builds(ast.Timed, st.sampled_from(list(ast.When)), inner),
    ),
    max_leaves=5,
)

durations = st.builds(ast.Duration, bounds, bounds, bounds, bounds, st.booleans())

bodies = st.recursive(
    st.builds(ast.Call, names, st.lists(expressions, max_size=3).map(tuple))
    | st.builds(ast.Delay, durations),
    lambda inner: st.one_of(
        st.builds(ast.Sequence, st.lists(inner, max_size=4).map(tuple),
                  st.none() | st.booleans()),
        st.builds(ast.Parallel, st.lists(inner, max_size=4).map(tuple),
                  st.none() | st.booleans()),
        st.builds(ast.Choose, st.lists(
            st.builds(ast.Alternative, inner, st.none() | numbers, st.none() | conditions),
            min_size=1, max_size=3).map(tuple)),
        st.builds(ast.WithTemporalConstraint, inner, bounds, bounds),
    ),
    max_leaves=8,
)

primitives = st.builds(ast.Primitive, st.none() | conditions, st.none() | conditions,
                       st.none() | durations)

control_programs = st.builds(
    ast.ControlProgram,
    names,
    st.lists(names, max_size=4, unique=True).map(tuple),
    primitives | bodies,
    st.none() | st.text(max_size=20),
)

slot_types = st.builds(ast.SymbolType, names) | st.builds(
    ast.MemberType, st.lists(atoms, max_size=3).map(tuple))

slots = st.builds(
    ast.Slot,
    names,
    st.none() | expressions,
    st.none() | symbol_texts,
    st.none() | slot_types,
    st.none() | names,
    st.none() | st.text(max_size=20),
)

classes = st.builds(
    ast.DefClass,
    names,
    st.lists(names, max_size=2).map(tuple),
    _distinct(slots, key=lambda s: s.name),
    st.lists(st.builds(ast.ClassOption, symbol_texts, expressions), max_size=2).map(tuple),
)

packages = st.builds(
    ast.DefPackage,
    symbol_texts,
    st.lists(st.builds(ast.PackageOption, symbol_texts, st.lists(atoms, max_size=2).map(tuple)),
             max_size=2).map(tuple),
) | st.builds(ast.InPackage, symbol_texts)

objects = st.builds(
    ast.ObjectDefinition,
    names,
    symbol_texts,
    _distinct(st.builds(ast.InitArg, symbol_texts, expressions), key=lambda a: a.name),
)

initial_states = st.builds(
    ast.InitialState,
    names,
    st.lists(names, max_size=2, unique=True).map(tuple),
    _distinct(objects, key=lambda o: o.name),
)

programs = st.builds(
    ast.Program,
    st.lists(st.one_of(packages, classes, control_programs, initial_states), max_size=4)
    .map(tuple),
)

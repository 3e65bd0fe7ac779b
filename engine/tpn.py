"""Temporal plan networks: a control program expanded into events, episodes, constraints, choices.

Owns the expansion of RMPL bodies (calls with bound arguments, sequence, parallel, choose,
with-temporal-constraint, delay) and the grounding of conditions and effects. It does not decide
anything: causal links, threats and schedules belong to engine.planner and engine.stn.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from grammar import ast

from engine.domain import (Domain, DomainError, Problem, Symbol, Value, format_value,
                           literal_value, same_value, type_accepts)

__all__ = [
    "ConstraintKind",
    "Event",
    "Fluent",
    "Const",
    "Term",
    "Condition",
    "Effect",
    "Episode",
    "Constraint",
    "Alternative",
    "Choice",
    "TPN",
    "expand",
]

# A guard is the set of (choice id, alternative index) an element needs; empty: always there.
_ALWAYS: frozenset[tuple[int, int]] = frozenset()


class ConstraintKind(enum.Enum):
    """Where a temporal constraint comes from; the value is what JSON prints."""

    EPISODE = "episode"
    PROGRAM = "program"
    SEQUENCE = "sequence"
    PARALLEL = "parallel"
    CHOICE = "choice"
    DELAY = "delay"
    CAUSAL_LINK = "causal-link"
    THREAT = "threat"


@dataclass(frozen=True, slots=True)
class Event:
    """A point in time of the network; ``guard`` names the choices under which it exists."""

    id: int
    name: str
    guard: frozenset[tuple[int, int]] = _ALWAYS


@dataclass(frozen=True, slots=True)
class Fluent:
    """An attribute of an object, ``(location robot-1)``."""

    accessor: str
    obj: str

    def __str__(self) -> str:
        return f"({self.accessor} {self.obj})"


@dataclass(frozen=True, slots=True)
class Const:
    """A value in a condition."""

    value: Value

    def __str__(self) -> str:
        return format_value(self.value)


Term = Fluent | Const


@dataclass(frozen=True, slots=True)
class Condition:
    """A ground requirement ``(= left right)`` (or its negation) over part of an episode."""

    when: ast.When
    left: Term
    right: Term
    positive: bool
    span: ast.Span

    def __str__(self) -> str:
        text = f"(= {self.left} {self.right})"
        if not self.positive:
            text = f"(not {text})"
        return f"({self.when.value} {text})"


@dataclass(frozen=True, slots=True)
class Effect:
    """A ground effect: ``fluent`` takes ``value`` at the episode's start or end."""

    when: ast.When
    fluent: Fluent
    value: Value
    span: ast.Span

    def __str__(self) -> str:
        return f"({self.when.value} (= {self.fluent} {format_value(self.value)}))"


@dataclass(frozen=True, slots=True)
class Episode:
    """One call of a primitive: from ``start`` to ``end`` within ``[lb, ub]`` (``ub`` may be inf).

    ``span`` is the call in the program, ``definition`` the primitive's definition; ``path`` is
    the chain of calls that led here (``main/move-and-water/move``).
    """

    id: int
    activity: str
    args: tuple[Value, ...]
    start: int
    end: int
    lb: float
    ub: float
    contingent: bool
    conditions: tuple[Condition, ...]
    effects: tuple[Effect, ...]
    span: ast.Span
    definition: ast.Span
    path: str
    guard: frozenset[tuple[int, int]] = _ALWAYS

    @property
    def label(self) -> str:
        """``(water robot-1 plant-1)``."""
        return "(" + " ".join([self.activity, *(format_value(a) for a in self.args)]) + ")"


@dataclass(frozen=True, slots=True)
class Constraint:
    """``lb <= t_end - t_start <= ub`` with where it came from and a phrase for explanations."""

    id: int
    start: int
    end: int
    lb: float
    ub: float
    kind: ConstraintKind
    span: ast.Span
    text: str
    guard: frozenset[tuple[int, int]] = _ALWAYS
    episode: int | None = None


@dataclass(frozen=True, slots=True)
class Alternative:
    """One branch of a choice; ``allowed`` is False when its guard fails in the initial state."""

    index: int
    reward: float
    allowed: bool
    span: ast.Span


@dataclass(frozen=True, slots=True)
class Choice:
    """A ``choose``: a decision event, a merge event and the alternatives between them."""

    id: int
    decision: int
    merge: int
    alternatives: tuple[Alternative, ...]
    span: ast.Span
    guard: frozenset[tuple[int, int]] = _ALWAYS


@dataclass(frozen=True, slots=True)
class TPN:
    """The expanded program: ``start`` and ``end`` are the program's first and last events."""

    program: str
    span: ast.Span
    events: tuple[Event, ...]
    episodes: tuple[Episode, ...]
    constraints: tuple[Constraint, ...]
    choices: tuple[Choice, ...]
    start: int
    end: int
    initial: dict[Fluent, Value]


class _Builder:
    def __init__(self, domain: Domain) -> None:
        self.domain = domain
        self.events: list[Event] = []
        self.episodes: list[Episode] = []
        self.constraints: list[Constraint] = []
        self.choices: list[Choice] = []
        self.problems: list[Problem] = []

    def event(self, name: str, guard: frozenset) -> int:
        self.events.append(Event(len(self.events), name, guard))
        return len(self.events) - 1

    def constrain(self, start: int, end: int, lb: float | None, ub: float | None,
                  kind: ConstraintKind, span: ast.Span, text: str, guard: frozenset,
                  episode: int | None = None) -> None:
        self.constraints.append(Constraint(
            len(self.constraints), start, end, 0.0 if lb is None else float(lb),
            math.inf if ub is None else float(ub), kind, span, text, guard, episode))

    # -------------------------------------------------------- values

    def evaluate(self, expression: ast.Expression, env: dict[str, Value]) -> Value | None:
        """A call argument: parameters, literals, and attributes read in the initial state."""
        if isinstance(expression, ast.Variable) and expression.name in env:
            return env[expression.name]
        if isinstance(expression, ast.Application):
            fluent = self.fluent(expression, env)
            if fluent is None:
                return None
            _, value = self.domain.attribute(fluent.obj, fluent.accessor)
            if value is None:
                self.problems.append(Problem(expression.span, f"{fluent} has no value in the "
                                             "initial state", f"give {fluent.obj} a :"
                                             f"{fluent.accessor} or the slot an :initform"))
            return value
        return literal_value(expression)

    def fluent(self, expression: ast.Application, env: dict[str, Value]) -> Fluent | None:
        argument = self.evaluate(expression.arguments[0], env)
        if argument is None:
            return None
        if not isinstance(argument, Symbol) or argument.name not in self.domain.objects:
            self.problems.append(Problem(expression.span, f"({expression.function} "
                                         f"{format_value(argument)}): "
                                         f"{format_value(argument)} is not an object",
                                         "pass an object of the initial state"))
            return None
        slot, _ = self.domain.attribute(argument.name, expression.function)
        if slot is None:
            cls = self.domain.objects[argument.name].class_name
            self.problems.append(Problem(expression.span, f"{argument.name} is a {cls}, which "
                                         f"has no attribute '{expression.function}'",
                                         "call the program with an object of another class"))
            return None
        return Fluent(expression.function, argument.name)

    def term(self, expression: ast.Expression, env: dict[str, Value]) -> Term | None:
        if isinstance(expression, ast.Application):
            return self.fluent(expression, env)
        value = self.evaluate(expression, env)
        return None if value is None else Const(value)

    def check_type(self, fluent: Fluent, value: Value, span: ast.Span) -> None:
        slot, _ = self.domain.attribute(fluent.obj, fluent.accessor)
        if slot is not None and not type_accepts(slot.type, value, self.domain.objects,
                                                 self.domain.classes):
            self.problems.append(Problem(span, f"{fluent} would be {format_value(value)}, not of "
                                         f"type {slot.type_text}",
                                         "pass a value of the slot's :type"))

    # -------------------------------------------------------- conditions and effects

    def ground(self, condition: ast.Condition | None, env: dict[str, Value], when: ast.When,
               effect: bool, into: list) -> None:
        if condition is None:
            return
        if isinstance(condition, ast.Conjunction):
            for item in condition.items:
                self.ground(item, env, when, effect, into)
        elif isinstance(condition, ast.Timed):
            self.ground(condition.condition, env, condition.when, effect, into)
        elif isinstance(condition, ast.Negation) and isinstance(condition.item, ast.Equality):
            left, right = self.term(condition.item.left, env), self.term(condition.item.right, env)
            if left is not None and right is not None:
                into.append(Condition(when, left, right, False, condition.span))
        elif isinstance(condition, ast.Equality):
            left, right = self.term(condition.left, env), self.term(condition.right, env)
            if left is None or right is None:
                return
            if effect:
                if isinstance(left, Fluent) and isinstance(right, Const):
                    self.check_type(left, right.value, condition.span)
                    into.append(Effect(when, left, right.value, condition.span))
                return
            for side, other in ((left, right), (right, left)):
                if isinstance(side, Fluent) and isinstance(other, Const):
                    self.check_type(side, other.value, condition.span)
            into.append(Condition(when, left, right, True, condition.span))

    # -------------------------------------------------------- bodies

    def call(self, body: ast.Call, env: dict[str, Value], guard: frozenset,
             path: str) -> tuple[int, int] | None:
        before = len(self.problems)
        result = self._call(body, env, guard, path)
        # A problem inside a program is reported where it is written, with the chain of calls
        # that led there, innermost first.
        where = f"called from {body.span.file}:{body.span.line}"
        for index in range(before, len(self.problems)):
            p = self.problems[index]
            self.problems[index] = Problem(p.span, p.message, f"{p.hint}; {where}" if p.hint
                                           else where)
        return result

    def _call(self, body: ast.Call, env: dict[str, Value], guard: frozenset,
              path: str) -> tuple[int, int] | None:
        program = self.domain.programs[body.program]
        values = [self.evaluate(argument, env) for argument in body.arguments]
        if any(v is None for v in values):
            return None
        bound = dict(zip(program.parameters, values))
        here = f"{path}/{body.program}"
        if not isinstance(program.body, ast.Primitive):
            return self.body(program.body, bound, guard, here)
        primitive = program.body
        duration = primitive.duration or ast.Duration()
        label = "(" + " ".join([program.name, *(format_value(v) for v in values)]) + ")"
        start = self.event(f"start {label}", guard)
        end = self.event(f"end {label}", guard)
        conditions: list[Condition] = []
        effects: list[Effect] = []
        # Untimed requirements hold over the whole episode; untimed effects happen at its end.
        self.ground(primitive.requires, bound, ast.When.OVER_ALL, False, conditions)
        self.ground(primitive.effect, bound, ast.When.AT_END, True, effects)
        lb = 0.0 if duration.lower is None else float(duration.lower)
        ub = math.inf if duration.upper is None else float(duration.upper)
        episode = Episode(len(self.episodes), program.name, tuple(values), start, end, lb, ub,
                          duration.contingent, tuple(conditions), tuple(effects), body.span,
                          program.span, here, guard)
        self.episodes.append(episode)
        self.constrain(start, end, lb, ub, ConstraintKind.EPISODE,
                       duration.span if duration.span is not ast.NO_SPAN else program.span,
                       program.name, guard, episode.id)
        return start, end

    def body(self, body: ast.Body, env: dict[str, Value], guard: frozenset,
             path: str) -> tuple[int, int] | None:
        if isinstance(body, ast.Call):
            return self.call(body, env, guard, path)
        if isinstance(body, ast.Sequence):
            slack = body.slack is not False
            parts = [self.body(step, env, guard, path) for step in body.steps]
            if any(p is None for p in parts) or not parts:
                return None
            for (_, end), (start, _) in zip(parts, parts[1:]):
                self.constrain(end, start, 0.0, None if slack else 0.0, ConstraintKind.SEQUENCE,
                               body.span, "the sequence" + ("" if slack else " (no slack)"), guard)
            return parts[0][0], parts[-1][1]
        if isinstance(body, ast.Parallel):
            slack = body.slack is not False
            fork = self.event(f"fork {path}", guard)
            join = self.event(f"join {path}", guard)
            for branch in body.branches:
                part = self.body(branch, env, guard, path)
                if part is None:
                    return None
                gap = None if slack else 0.0
                self.constrain(fork, part[0], 0.0, gap, ConstraintKind.PARALLEL, body.span,
                               "the parallel fork", guard)
                self.constrain(part[1], join, 0.0, gap, ConstraintKind.PARALLEL, body.span,
                               "the parallel join", guard)
            return fork, join
        if isinstance(body, ast.Choose):
            choice_id = len(self.choices)
            decision = self.event(f"choose {path}", guard)
            merge = self.event(f"merge {path}", guard)
            alternatives = []
            # Reserve the id so that nested choices number after this one.
            self.choices.append(Choice(choice_id, decision, merge, (), body.span, guard))
            for index, alternative in enumerate(body.alternatives):
                inner = guard | {(choice_id, index)}
                allowed = self.guard_holds(alternative.guard, env)
                part = self.body(alternative.body, env, inner, f"{path}/choice{choice_id}.{index}")
                if part is None:
                    return None
                self.constrain(decision, part[0], 0.0, 0.0, ConstraintKind.CHOICE, alternative.span,
                               f"alternative {index + 1} of the choice", inner)
                self.constrain(part[1], merge, 0.0, 0.0, ConstraintKind.CHOICE, alternative.span,
                               f"alternative {index + 1} of the choice", inner)
                alternatives.append(Alternative(index, float(alternative.reward or 0.0), allowed,
                                                alternative.span))
            self.choices[choice_id] = Choice(choice_id, decision, merge, tuple(alternatives),
                                             body.span, guard)
            # Whatever is chosen, the merge cannot precede the decision (durations are >= 0).
            # Stated without a guard on the alternatives, it lets a conflict elsewhere hold for
            # every alternative of this choice, so the planner can learn it without them.
            self.constrain(decision, merge, 0.0, None, ConstraintKind.CHOICE, body.span,
                           "the choice", guard)
            return decision, merge
        if isinstance(body, ast.WithTemporalConstraint):
            part = self.body(body.body, env, guard, path)
            if part is None:
                return None
            owner = path.rsplit("/", 1)[-1]
            self.constrain(part[0], part[1], body.lower, body.upper, ConstraintKind.PROGRAM,
                           body.span, owner, guard)
            return part
        if isinstance(body, ast.Delay):
            start = self.event(f"delay start {path}", guard)
            end = self.event(f"delay end {path}", guard)
            self.constrain(start, end, body.duration.lower, body.duration.upper,
                           ConstraintKind.DELAY, body.span, "the delay", guard)
            return start, end
        raise TypeError(f"not an RMPL body: {body!r}")

    def guard_holds(self, condition: ast.Condition | None, env: dict[str, Value]) -> bool:
        if condition is None:
            return True
        ground: list[Condition] = []
        self.ground(condition, env, ast.When.AT_START, False, ground)
        for item in ground:
            values = []
            for term in (item.left, item.right):
                if isinstance(term, Fluent):
                    values.append(self.domain.attribute(term.obj, term.accessor)[1])
                else:
                    values.append(term.value)
            if (values[0] is not None and values[1] is not None
                    and same_value(values[0], values[1])) != item.positive:
                return False
        return True


def expand(domain: Domain, program: str = "main") -> TPN:
    """Expand a control program of the domain into its temporal plan network.

    The program's parameters are bound to the objects of the same name (as ``main`` is written).
    Sequences chain their steps with ``[0, inf]`` (``(:slack t)`` or no option) or ``[0, 0]``
    (``(:slack nil)``); parallel branches hang between a fork and a join the same way; a choose
    puts each alternative between a decision and a merge event, ``[0, 0]`` on either side.
    Attribute arguments such as ``(location plant)`` are read in the initial state.

    Raises
    ------
    DomainError
        Unknown program, parameters that are not objects, attributes an object lacks, values of
        the wrong type, attributes without an initial value used as arguments.

    Examples
    --------
    >>> from grammar.parse import parse
    >>> from engine.domain import build_domain
    >>> d = build_domain([parse('''(define-control-program go () (declare (primitive)
    ...   (duration (simple :lower-bound 1 :upper-bound 2))))
    ... (define-control-program main () (sequence (go) (go)))''')])
    >>> tpn = expand(d)
    >>> [(e.activity, e.lb, e.ub) for e in tpn.episodes], len(tpn.events)
    ([('go', 1.0, 2.0), ('go', 1.0, 2.0)], 4)
    """
    if program not in domain.programs:
        known = ", ".join(sorted(domain.programs)) or "none"
        raise DomainError([Problem(ast.Span("<command line>", 0, 0, 0, 0),
                                   f"no control program named '{program}'",
                                   f"defined programs: {known}")])
    definition = domain.programs[program]
    builder = _Builder(domain)
    env: dict[str, Value] = {}
    for parameter in definition.parameters:
        if parameter not in domain.objects:
            builder.problems.append(Problem(definition.span, f"parameter '{parameter}' of "
                                            f"'{program}' is not an object of the initial state",
                                            "name an object defined by define-initial-state"))
        env[parameter] = Symbol(parameter)
    if builder.problems:
        raise DomainError(builder.problems)
    call = ast.Call(program, tuple(ast.Variable(p) for p in definition.parameters),
                    definition.span)
    if isinstance(definition.body, ast.Primitive):
        part = builder.call(call, env, _ALWAYS, "")
    else:
        part = builder.body(definition.body, env, _ALWAYS, program)
    if builder.problems or part is None:
        raise DomainError(builder.problems)
    start, end = part
    initial = {Fluent(slot.accessor, obj.name): obj.values[slot.name]
               for obj in domain.objects.values()
               for slot in domain.classes[obj.class_name].slots.values()
               if slot.accessor is not None and slot.name in obj.values}
    return TPN(program, definition.span, tuple(builder.events), tuple(builder.episodes),
               tuple(builder.constraints), tuple(builder.choices), start, end, initial)

"""Temporal plan networks: a control program expanded into events, episodes, constraints, choices.

Owns the expansion of RMPL bodies (calls with bound arguments, sequence, parallel, choose,
with-temporal-constraint, delay; iterative, so nesting depth is not limited by Python's stack), the
grounding of requirements and effects, and the exact value of every bound (``Fraction`` seconds).
It does not decide anything: causal links, threats and schedules belong to engine.planning.planner.
About 640 lines: the expansion is one walk over the body forms, kept whole.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator
from dataclasses import dataclass, replace
from fractions import Fraction

from grammar import ast

from engine.planning.domain import Domain, DomainError, DomainIssue, instance_test
from engine.planning.values import (Seconds, Symbol, Value, exact_seconds, format_value, literal_value,
                           same_value, type_accepts)
from engine.planning.kinds import ConstraintKind

__all__ = [
    "Event",
    "Fluent",
    "Const",
    "Term",
    "Requirement",
    "Effect",
    "Episode",
    "EpisodeBounds",
    "Constraint",
    "Alternative",
    "Choice",
    "TPN",
    "expand",
]

# A guard is the set of (choice id, alternative index) an element needs; empty: always there.
_ALWAYS: frozenset[tuple[int, int]] = frozenset()

@dataclass(frozen=True, slots=True)
class Event:
    """A point in time of the network; ``guard`` names the choices under which it exists."""

    id: int
    name: str
    guard: frozenset[tuple[int, int]] = _ALWAYS

    @property
    def label(self) -> str:
        """``e12``: how the event is named in JSON and in text."""
        return f"e{self.id}"


@dataclass(frozen=True, slots=True)
class Fluent:
    """An attribute of an object, ``(location robot-1)``."""

    accessor: str
    obj: str

    def __str__(self) -> str:
        return f"({self.accessor} {self.obj})"


@dataclass(frozen=True, slots=True)
class Const:
    """A value in a requirement."""

    value: Value

    def __str__(self) -> str:
        return format_value(self.value)


Term = Fluent | Const


@dataclass(frozen=True, slots=True)
class Requirement:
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
    lb: Fraction
    ub: Seconds
    contingent: bool
    requirements: tuple[Requirement, ...]
    effects: tuple[Effect, ...]
    span: ast.Span
    definition: ast.Span
    path: str
    guard: frozenset[tuple[int, int]] = _ALWAYS
    shown: tuple[str, ...] = ()

    @property
    def text(self) -> str:
        """``(water robot-1 plant-1)``, ``(move robot-1 (location plant-1))``: the arguments as
        ``shown`` names them, else their values."""
        names = self.shown or tuple(format_value(a) for a in self.args)
        return "(" + " ".join([self.activity, *names]) + ")"

    @property
    def label(self) -> str:
        """``ep3``: how the episode is named in JSON."""
        return f"ep{self.id}"

    @property
    def source(self) -> str:
        """``file:line`` of the call, as JSON and explanations name it."""
        return f"{self.span.file}:{self.span.line}"


@dataclass(frozen=True, slots=True)
class EpisodeBounds:
    """Duration bounds from outside the domain (e.g. geometry), intersected with the domain's.

    ``reason`` names them where a conflict or relaxation would otherwise name file:line: "the
    12.4 m free path from p(1) to p(7) at 1.0 m/s".
    """

    lower: float
    upper: float | None
    reason: str


@dataclass(frozen=True, slots=True)
class Constraint:
    """``lb <= t_end - t_start <= ub`` with where it came from and a phrase for explanations.

    ``lower_reason``/``upper_reason`` are set when that side came from an ``EpisodeBounds`` hook:
    they then replace the file:line of ``span`` in conflicts and relaxations.
    """

    id: int
    start: int
    end: int
    lb: Fraction
    ub: Seconds
    kind: ConstraintKind
    span: ast.Span
    text: str
    guard: frozenset[tuple[int, int]] = _ALWAYS
    episode: int | None = None
    lower_reason: str = ""
    upper_reason: str = ""

    def source(self, upper: bool) -> str:
        """Where the bound on that side comes from: file:line, or the hook's reason."""
        reason = self.upper_reason if upper else self.lower_reason
        return reason or f"{self.span.file}:{self.span.line}"


@dataclass(frozen=True, slots=True)
class Alternative:
    """One branch of a choice; ``allowed`` is False when its guard fails in the initial state."""

    index: int
    reward: Fraction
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


_Part = tuple[int, int] | None
# A body being expanded: it yields the sub-bodies it needs (body, env, guard, path) and is sent
# back each one's (start, end) events; its return value is its own.
_Expansion = Generator[tuple, _Part, _Part]


def _bound(value: int | float | None, default: Seconds) -> Seconds:
    return default if value is None else exact_seconds(value)


class _Builder:
    def __init__(self, domain: Domain) -> None:
        self.domain = domain
        self.events: list[Event] = []
        self.episodes: list[Episode] = []
        self.constraints: list[Constraint] = []
        self.choices: list[Choice] = []
        self.problems: list[DomainIssue] = []

    def event(self, name: str, guard: frozenset) -> int:
        self.events.append(Event(len(self.events), name, guard))
        return len(self.events) - 1

    def constrain(self, start: int, end: int, lb: Fraction, ub: Seconds, kind: ConstraintKind,
                  span: ast.Span, text: str, guard: frozenset,
                  episode: int | None = None) -> None:
        self.constraints.append(Constraint(len(self.constraints), start, end, lb, ub, kind,
                                           span, text, guard, episode))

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
                self.problems.append(DomainIssue(
                    expression.span, f"{fluent} has no value in the initial state",
                    f"give {fluent.obj} a :{fluent.accessor} or the slot an :initform"))
            return value
        return literal_value(expression)

    def fluent(self, expression: ast.Application, env: dict[str, Value]) -> Fluent | None:
        argument = self.evaluate(expression.arguments[0], env)
        if argument is None:
            return None
        if not isinstance(argument, Symbol) or argument.name not in self.domain.objects:
            self.problems.append(DomainIssue(expression.span, f"({expression.function} "
                                             f"{format_value(argument)}): "
                                             f"{format_value(argument)} is not an object",
                                             "pass an object of the initial state"))
            return None
        slot, _ = self.domain.attribute(argument.name, expression.function)
        if slot is None:
            cls = self.domain.objects[argument.name].class_name
            self.problems.append(DomainIssue(expression.span, f"{argument.name} is a {cls}, "
                                             f"which has no attribute '{expression.function}'",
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
        if slot is not None and not type_accepts(slot.type, value, instance_test(
                self.domain.objects, self.domain.classes)):
            self.problems.append(DomainIssue(span, f"{fluent} would be {format_value(value)}, "
                                             f"not of type {slot.type_text}",
                                             "pass a value of the slot's :type"))

    # -------------------------------------------------------- requirements and effects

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
                into.append(Requirement(when, left, right, False, condition.span))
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
            into.append(Requirement(when, left, right, True, condition.span))

    def check_single_writes(self, label: str, effects: list[Effect]) -> None:
        """One activity cannot give one attribute two values at one instant."""
        seen: dict[tuple[Fluent, ast.When], Effect] = {}
        for effect in effects:
            first = seen.setdefault((effect.fluent, effect.when), effect)
            if not same_value(first.value, effect.value):
                self.problems.append(DomainIssue(
                    effect.span, f"{label} sets {effect.fluent} to both "
                    f"{format_value(first.value)} and {format_value(effect.value)} "
                    f"{effect.when.value}", f"the first is at {first.span.file}:"
                    f"{first.span.line}; an attribute has one value at a time"))

    # -------------------------------------------------------- bodies

    def call(self, body: ast.Call, env: dict[str, Value], guard: frozenset,
             path: str) -> _Expansion:
        before = len(self.problems)
        program = self.domain.programs[body.program]
        values = [self.evaluate(argument, env) for argument in body.arguments]
        result: _Part = None
        if all(v is not None for v in values):
            bound = dict(zip(program.parameters, values))
            if isinstance(program.body, ast.Primitive):
                shown = tuple(self.argument_text(a, v, env) for a, v in zip(body.arguments, values))
                result = self.primitive(program, body, values, bound, guard, path, shown)
            else:
                result = yield (program.body, bound, guard, f"{path}/{body.program}")
        # A problem inside a program is reported where it is written, with the chain of calls
        # that led there, innermost first.
        where = f"called from {body.span.file}:{body.span.line}"
        for index in range(before, len(self.problems)):
            p = self.problems[index]
            self.problems[index] = DomainIssue(p.span, p.message, f"{p.hint}; {where}"
                                               if p.hint else where)
        return result

    def primitive(self, program: ast.ControlProgram, body: ast.Call, values: list[Value],
                  bound: dict[str, Value], guard: frozenset, path: str,
                  shown: tuple[str, ...]) -> _Part:
        primitive = program.body
        label = "(" + " ".join([program.name, *shown]) + ")"
        duration = primitive.duration or ast.Duration()
        start = self.event(f"start {label}", guard)
        end = self.event(f"end {label}", guard)
        requirements: list[Requirement] = []
        effects: list[Effect] = []
        # Untimed requirements hold over the whole episode; untimed effects happen at its end.
        self.ground(primitive.requires, bound, ast.When.OVER_ALL, False, requirements)
        self.ground(primitive.effect, bound, ast.When.AT_END, True, effects)
        self.check_single_writes(label, effects)
        lb = _bound(duration.lower, Fraction(0))
        ub = _bound(duration.upper, math.inf)
        episode = Episode(len(self.episodes), program.name, tuple(values), start, end, lb, ub,
                          duration.contingent, tuple(requirements), tuple(effects), body.span,
                          program.span, f"{path}/{body.program}", guard, shown)
        self.episodes.append(episode)
        self.constrain(start, end, lb, ub, ConstraintKind.EPISODE,
                       duration.span if duration.span is not ast.NO_SPAN else program.span,
                       program.name, guard, episode.id)
        return start, end

    def argument_text(self, argument: ast.Expression, value: Value, env: dict[str, Value]
                      ) -> str:
        """An argument as the plan names it: an accessor of an object as written with the
        object's name, ``(location plant-1)``, since its value (a place's id) says nothing to an
        operator; anything else as its value."""
        if isinstance(argument, ast.Application) and len(argument.arguments) == 1:
            inner = self.evaluate(argument.arguments[0], env)
            if isinstance(inner, Symbol):
                return f"({argument.function} {format_value(inner)})"
        return format_value(value)

    def instant(self, span: ast.Span, text: str, guard: frozenset, path: str) -> _Part:
        """An empty ``(sequence)`` or ``(parallel)``: two events at one instant."""
        first = self.event(f"begin {path}", guard)
        last = self.event(f"finish {path}", guard)
        self.constrain(first, last, Fraction(0), Fraction(0), ConstraintKind.SEQUENCE, span, text,
                       guard)
        return first, last

    def body(self, body: ast.Body, env: dict[str, Value], guard: frozenset,
             path: str) -> _Expansion:
        if isinstance(body, ast.Call):
            return (yield from self.call(body, env, guard, path))
        zero = Fraction(0)
        if isinstance(body, ast.Sequence):
            slack = body.slack is not False
            if not body.steps:
                return self.instant(body.span, "the empty sequence", guard, path)
            parts = []
            for step in body.steps:
                parts.append((yield (step, env, guard, path)))
            if any(p is None for p in parts):
                return None
            for (_, end), (start, _) in zip(parts, parts[1:]):
                self.constrain(end, start, zero, math.inf if slack else zero,
                               ConstraintKind.SEQUENCE, body.span,
                               "the sequence" + ("" if slack else " (no slack)"), guard)
            return parts[0][0], parts[-1][1]
        if isinstance(body, ast.Parallel):
            if not body.branches:
                return self.instant(body.span, "the empty parallel", guard, path)
            gap = math.inf if body.slack is not False else zero
            fork = self.event(f"fork {path}", guard)
            join = self.event(f"join {path}", guard)
            for branch in body.branches:
                part = yield (branch, env, guard, path)
                if part is None:
                    return None
                self.constrain(fork, part[0], zero, gap, ConstraintKind.PARALLEL, body.span,
                               "the parallel fork", guard)
                self.constrain(part[1], join, zero, gap, ConstraintKind.PARALLEL, body.span,
                               "the parallel join", guard)
            return fork, join
        if isinstance(body, ast.Choose):
            return (yield from self.choose(body, env, guard, path))
        if isinstance(body, ast.WithTemporalConstraint):
            part = yield (body.body, env, guard, path)
            if part is None:
                return None
            owner = path.rsplit("/", 1)[-1]
            self.constrain(part[0], part[1], _bound(body.lower, zero), _bound(body.upper, math.inf),
                           ConstraintKind.PROGRAM, body.span, owner, guard)
            return part
        if isinstance(body, ast.Delay):
            start = self.event(f"delay start {path}", guard)
            end = self.event(f"delay end {path}", guard)
            self.constrain(start, end, _bound(body.duration.lower, zero),
                           _bound(body.duration.upper, math.inf), ConstraintKind.DELAY,
                           body.span, "the delay", guard)
            return start, end
        raise TypeError(f"not an RMPL body: {body!r}")

    def choose(self, body: ast.Choose, env: dict[str, Value], guard: frozenset,
               path: str) -> _Expansion:
        zero = Fraction(0)
        choice_id = len(self.choices)
        decision = self.event(f"choose {path}", guard)
        merge = self.event(f"merge {path}", guard)
        alternatives = []
        # Reserve the id so that nested choices number after this one.
        self.choices.append(Choice(choice_id, decision, merge, (), body.span, guard))
        for index, alternative in enumerate(body.alternatives):
            inner = guard | {(choice_id, index)}
            allowed = self.guard_holds(alternative.guard, env)
            part = yield (alternative.body, env, inner, f"{path}/choice{choice_id}.{index}")
            if part is None:
                return None
            self.constrain(decision, part[0], zero, zero, ConstraintKind.CHOICE, alternative.span,
                           f"alternative {index + 1} of the choice", inner)
            self.constrain(part[1], merge, zero, zero, ConstraintKind.CHOICE, alternative.span,
                           f"alternative {index + 1} of the choice", inner)
            alternatives.append(Alternative(index, _bound(alternative.reward, zero), allowed,
                                            alternative.span))
        self.choices[choice_id] = Choice(choice_id, decision, merge, tuple(alternatives),
                                         body.span, guard)
        # Whatever is chosen, the merge cannot precede the decision (durations are >= 0).
        # Stated without a guard on the alternatives, it lets a conflict elsewhere hold for
        # every alternative of this choice, so the planner can learn it without them.
        self.constrain(decision, merge, zero, math.inf, ConstraintKind.CHOICE, body.span,
                       "the choice", guard)
        return decision, merge

    def run(self, body: ast.Body, env: dict[str, Value], guard: frozenset, path: str,
            call: ast.Call | None = None) -> _Part:
        """Expand ``body`` (or ``call``) with an explicit stack of expansions, not recursion."""
        first = self.call(call, env, guard, path) if call is not None else \
            self.body(body, env, guard, path)
        stack: list[_Expansion] = [first]
        result: _Part = None
        while stack:
            try:
                request = stack[-1].send(result)
            except StopIteration as done:
                stack.pop()
                result = done.value
                continue
            stack.append(self.body(*request))
            result = None
        return result

    def guard_holds(self, condition: ast.Condition | None, env: dict[str, Value]) -> bool:
        if condition is None:
            return True
        ground: list[Requirement] = []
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


def _apply_bounds(tpn: TPN, hook: Callable[[TPN, Episode], EpisodeBounds | None]) -> TPN:
    """Intersect every primitive episode's duration with what ``hook`` says about it."""
    episodes = list(tpn.episodes)
    constraints = list(tpn.constraints)
    by_episode = {c.episode: c for c in tpn.constraints if c.kind is ConstraintKind.EPISODE}
    for episode in tpn.episodes:
        bounds = hook(tpn, episode)
        if bounds is None:
            continue
        constraint = by_episode[episode.id]
        lb, ub = episode.lb, episode.ub
        lower_reason = upper_reason = ""
        lower = exact_seconds(bounds.lower)
        if lower > lb:
            lb, lower_reason = lower, bounds.reason
        if bounds.upper is not None and exact_seconds(bounds.upper) < ub:
            ub, upper_reason = exact_seconds(bounds.upper), bounds.reason
        episodes[episode.id] = replace(episode, lb=lb, ub=ub)
        constraints[constraint.id] = replace(constraint, lb=lb, ub=ub, lower_reason=lower_reason,
                                             upper_reason=upper_reason)
    return replace(tpn, episodes=tuple(episodes), constraints=tuple(constraints))


def expand(domain: Domain, program: str = "main", *,
           episode_bounds: Callable[[TPN, Episode], EpisodeBounds | None] | None = None) -> TPN:
    """Expand a control program of the domain into its temporal plan network.

    The program's parameters are bound to the objects of the same name (as ``main`` is written).
    Sequences chain their steps with ``[0, inf]`` (``(:slack t)`` or no option) or ``[0, 0]``
    (``(:slack nil)``); parallel branches hang between a fork and a join the same way; a choose
    puts each alternative between a decision and a merge event, ``[0, 0]`` on either side; an
    empty sequence or parallel is one instant. Attribute arguments such as ``(location plant)``
    are read in the initial state. Every bound is exact (``Fraction`` seconds).

    Parameters
    ----------
    domain
        The checked domain (engine.planning.domain.build_domain).
    program
        The control program to expand.
    episode_bounds
        Called once per primitive episode after the whole network is built (so it can look at
        the constraints around the episode); the bounds it returns are intersected with the
        domain's, and conflicts name its ``reason`` for each side it tightened.

    Raises
    ------
    DomainError
        Unknown program, parameters that are not objects, attributes an object lacks, values of
        the wrong type, attributes without an initial value used as arguments, an activity that
        writes two values to one attribute at one instant.

    Examples
    --------
    >>> from grammar.parse import parse
    >>> from engine.planning.domain import build_domain
    >>> d = build_domain([parse('''(define-control-program go () (declare (primitive)
    ...   (duration (simple :lower-bound 1 :upper-bound 2.5))))
    ... (define-control-program main () (sequence (go) (go)))''')])
    >>> tpn = expand(d)
    >>> [(e.activity, str(e.lb), str(e.ub)) for e in tpn.episodes], len(tpn.events)
    ([('go', '1', '5/2'), ('go', '1', '5/2')], 4)
    """
    if program not in domain.programs:
        known = ", ".join(sorted(domain.programs)) or "none"
        raise DomainError([DomainIssue(ast.Span("<command line>", 0, 0, 0, 0),
                                       f"no control program named '{program}'",
                                       f"defined programs: {known}")])
    definition = domain.programs[program]
    builder = _Builder(domain)
    env: dict[str, Value] = {}
    for parameter in definition.parameters:
        if parameter not in domain.objects:
            builder.problems.append(DomainIssue(
                definition.span, f"parameter '{parameter}' of '{program}' is not an object of "
                "the initial state", "name an object defined by define-initial-state"))
        env[parameter] = Symbol(parameter)
    if builder.problems:
        raise DomainError(builder.problems)
    if isinstance(definition.body, ast.Primitive):
        call = ast.Call(program, tuple(ast.Variable(p) for p in definition.parameters),
                        definition.span)
        part = builder.run(definition.body, env, _ALWAYS, "", call)
    else:
        part = builder.run(definition.body, env, _ALWAYS, program)
    if builder.problems or part is None:
        raise DomainError(builder.problems)
    start, end = part
    initial = {Fluent(slot.accessor, obj.name): obj.values[slot.name]
               for obj in domain.objects.values()
               for slot in domain.classes[obj.class_name].slots.values()
               if slot.accessor is not None and slot.name in obj.values}
    tpn = TPN(program, definition.span, tuple(builder.events), tuple(builder.episodes),
              tuple(builder.constraints), tuple(builder.choices), start, end, initial)
    return tpn if episode_bounds is None else _apply_bounds(tpn, episode_bounds)

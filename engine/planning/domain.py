"""The planner's prior and situated knowledge built from RMPL: classes, programs, objects, values.

Owns the checks a planner relies on (names, arities, accessors, types), each reported with the
source span and a hint. It does not expand programs into networks (engine.planning.tpn) and never plans.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field

from grammar import ast
from grammar.errors import GroundplanError
from grammar.words import suggest

from engine.planning.values import (BUILTIN_TYPES, Symbol, Value, format_value, literal_value,
                                    type_accepts, type_text)

__all__ = [
    "DomainIssue",
    "DomainError",
    "SlotInfo",
    "ClassInfo",
    "ObjectInfo",
    "Domain",
    "build_domain",
    "instance_test",
]


@dataclass(frozen=True, slots=True)
class DomainIssue:
    """One thing wrong with the domain (an error message): where, what, and how to fix it."""

    span: ast.Span
    message: str
    hint: str = ""

    def __str__(self) -> str:
        where = f"{self.span.file}:{self.span.line}:{self.span.column}"
        text = f"{where}: error: {self.message}"
        return text + (f"\n  hint: {self.hint}" if self.hint else "")


class DomainError(GroundplanError, ValueError):
    """RMPL that parses but that a planner cannot use; lists every problem found, in file order.

    >>> print(DomainError([DomainIssue(ast.Span("d.rmpl", 3, 5, 3, 9), "unknown class 'plnt'",
    ...                            "did you mean 'plant'?")]))
    d.rmpl:3:5: error: unknown class 'plnt'
      hint: did you mean 'plant'?
    """

    def __init__(self, problems: Iterable[DomainIssue]) -> None:
        self.problems = tuple(problems)
        super().__init__("\n".join(str(p) for p in self.problems))


@dataclass(frozen=True, slots=True)
class SlotInfo:
    """A slot as a class sees it (possibly inherited from ``owner``)."""

    name: str
    owner: str
    accessor: str | None
    initarg: str | None
    type: ast.SlotType | None
    initform: Value | None
    span: ast.Span

    @property
    def type_text(self) -> str:
        return type_text(self.type)


@dataclass(frozen=True, slots=True)
class ClassInfo:
    """A class with every slot it has, inherited ones first (a subclass slot overrides)."""

    name: str
    superclasses: tuple[str, ...]
    slots: Mapping[str, SlotInfo]
    span: ast.Span

    def slot_for_accessor(self, accessor: str) -> SlotInfo | None:
        """The slot read by ``accessor``, None when the class has none."""
        for slot in self.slots.values():
            if slot.accessor == accessor:
                return slot
        return None

    def slot_for_initarg(self, initarg: str) -> SlotInfo | None:
        for slot in self.slots.values():
            if slot.initarg == initarg:
                return slot
        return None

    def is_a(self, name: str, classes: Mapping[str, ClassInfo]) -> bool:
        """Whether this class is ``name`` or inherits from it."""
        if self.name == name:
            return True
        return any(s in classes and classes[s].is_a(name, classes) for s in self.superclasses)


def instance_test(objects: Mapping[str, ObjectInfo], classes: Mapping[str, ClassInfo]
                  ) -> Callable[[Value, str], bool | None]:
    """Whether a value names an object of a class (or a subclass); None when the name is no class."""
    def instance_of(value: Value, class_name: str) -> bool | None:
        if class_name not in classes:
            return None
        return (isinstance(value, Symbol) and value.name in objects
                and classes[objects[value.name].class_name].is_a(class_name, classes))
    return instance_of


@dataclass(frozen=True, slots=True)
class ObjectInfo:
    """An object of the initial state with the value of each slot (given, or the initform)."""

    name: str
    class_name: str
    values: Mapping[str, Value]
    span: ast.Span


@dataclass(frozen=True, slots=True)
class Domain:
    """Classes, control programs and objects of one planning problem (possibly several files)."""

    classes: Mapping[str, ClassInfo]
    programs: Mapping[str, ast.ControlProgram]
    objects: Mapping[str, ObjectInfo]
    accessors: Mapping[str, tuple[str, ...]] = field(default_factory=dict)

    def attribute(self, obj: str, accessor: str) -> tuple[SlotInfo | None, Value | None]:
        """The slot that ``(accessor obj)`` reads and its initial value (None when unset)."""
        info = self.objects[obj]
        slot = self.classes[info.class_name].slot_for_accessor(accessor)
        if slot is None:
            return None, None
        return slot, info.values.get(slot.name)

    def parameter_class(self, parameter: str) -> ClassInfo | None:
        """The class a parameter stands for, by the RMPL custom of naming it after its class."""
        return self.classes.get(parameter)


# ------------------------------------------------------------------ building and checking


class _Checker:
    def __init__(self) -> None:
        self.problems: list[DomainIssue] = []

    def add(self, span: ast.Span, message: str, hint: str = "") -> None:
        self.problems.append(DomainIssue(span, message, hint))


def _build_classes(defs: Sequence[ast.DefClass], check: _Checker) -> dict[str, ClassInfo]:
    by_name: dict[str, ast.DefClass] = {}
    for d in defs:
        if d.name in by_name:
            first = by_name[d.name].span
            check.add(d.span, f"class '{d.name}' is defined twice",
                      f"the first definition is at {first.file}:{first.line}")
            continue
        by_name[d.name] = d
    resolved: dict[str, ClassInfo] = {}

    def resolve(name: str, trail: tuple[str, ...]) -> ClassInfo | None:
        if name in resolved:
            return resolved[name]
        d = by_name[name]
        if name in trail:
            check.add(d.span, f"class '{name}' inherits from itself through "
                      + " -> ".join(trail + (name,)), "remove one of the superclasses")
            return None
        slots: dict[str, SlotInfo] = {}
        for superclass in d.superclasses:
            if superclass not in by_name:
                check.add(d.span, f"class '{name}' names unknown superclass '{superclass}'",
                          suggest(superclass, by_name, what="class"))
                continue
            parent = resolve(superclass, trail + (name,))
            if parent is not None:
                slots.update(parent.slots)
        own: set[str] = set()
        accessors: dict[str, str] = {}
        for slot in d.slots:
            if slot.name in own:
                check.add(slot.span, f"slot '{slot.name}' appears twice in class '{name}'",
                          "remove or rename one of them")
                continue
            own.add(slot.name)
            if slot.accessor is not None:
                if slot.accessor in accessors:
                    check.add(slot.span, f"accessor '{slot.accessor}' reads two slots of class "
                              f"'{name}' ('{accessors[slot.accessor]}' and '{slot.name}')",
                              "give each slot its own accessor")
                accessors[slot.accessor] = slot.name
            if isinstance(slot.type, ast.SymbolType) and slot.type.name.lower() not in \
                    BUILTIN_TYPES and slot.type.name not in by_name:
                check.add(slot.type.span if slot.type.span is not ast.NO_SPAN else slot.span,
                          f"unknown type '{slot.type.name}' for slot '{slot.name}'",
                          "use integer, float, boolean, string, symbol, (member ...) or a class")
            initform = None
            if slot.initform is not None:
                initform = literal_value(slot.initform)
                if initform is None:
                    check.add(slot.span, f"the initform of slot '{slot.name}' is not a constant",
                              "write a literal value")
                elif not type_accepts(slot.type, initform):
                    check.add(slot.initform.span, f"initform {format_value(initform)} of slot "
                              f"'{slot.name}' is not of type {type_text(slot.type)}",
                              "change the initform or the :type")
            slots[slot.name] = SlotInfo(slot.name, name, slot.accessor, slot.initarg, slot.type,
                                        initform, slot.span)
        info = ClassInfo(name, d.superclasses, slots, d.span)
        resolved[name] = info
        return info

    for name in by_name:
        resolve(name, ())
    return resolved


def _build_objects(states: Sequence[ast.InitialState], classes: Mapping[str, ClassInfo],
                   check: _Checker) -> dict[str, ObjectInfo]:
    objects: dict[str, ObjectInfo] = {}
    pending: list[tuple[ast.ObjectDefinition, ClassInfo]] = []
    for state in states:
        for definition in state.objects:
            if definition.name in objects:
                first = objects[definition.name].span
                check.add(definition.span, f"object '{definition.name}' is defined twice",
                          f"the first definition is at {first.file}:{first.line}")
                continue
            cls = classes.get(definition.class_name)
            if cls is None:
                check.add(definition.span, f"object '{definition.name}' is of unknown class "
                          f"'{definition.class_name}'",
                          suggest(definition.class_name, classes, what="class"))
                continue
            values: dict[str, Value] = {name: slot.initform for name, slot in cls.slots.items()
                                        if slot.initform is not None}
            objects[definition.name] = ObjectInfo(definition.name, cls.name, values,
                                                  definition.span)
            pending.append((definition, cls))
    for definition, cls in pending:
        values = dict(objects[definition.name].values)
        for arg in definition.initargs:
            slot = cls.slot_for_initarg(arg.name)
            if slot is None:
                initargs = [s.initarg for s in cls.slots.values() if s.initarg]
                check.add(arg.span, f"class '{cls.name}' has no initarg :{arg.name}",
                          suggest(arg.name, initargs, what="initarg"))
                continue
            value = literal_value(arg.value)
            if value is None:
                check.add(arg.span, f"the value of :{arg.name} is not a constant",
                          "write a literal value")
                continue
            if not type_accepts(slot.type, value, instance_test(objects, classes)):
                check.add(arg.value.span if arg.value.span is not ast.NO_SPAN else arg.span,
                          f"{format_value(value)} is not of type {slot.type_text} "
                          f"(slot '{slot.name}' of class '{cls.name}')",
                          "change the value or the slot's :type")
                continue
            values[slot.name] = value
        objects[definition.name] = ObjectInfo(definition.name, cls.name, values,
                                              definition.span)
    return objects


def _check_condition(condition: ast.Condition, program: ast.ControlProgram, domain: Domain,
                     check: _Checker, *, effect: bool, timed: bool = False) -> None:
    if isinstance(condition, ast.Conjunction):
        for item in condition.items:
            _check_condition(item, program, domain, check, effect=effect, timed=timed)
    elif isinstance(condition, ast.Timed):
        if timed:
            check.add(condition.span, "a timed condition inside another timed condition",
                      "write (over :all C), (at :start C) or (at :end C) once, outermost")
        if effect and condition.when is ast.When.OVER_ALL:
            check.add(condition.span, "an effect cannot hold (over :all ...)",
                      "effects happen (at :start ...) or (at :end ...)")
        _check_condition(condition.condition, program, domain, check, effect=effect, timed=True)
    elif isinstance(condition, ast.Disjunction):
        check.add(condition.span, "the planner does not support (or ...) in "
                  + ("effects" if effect else "requirements"),
                  "split the program into a (choose ...) over its alternatives")
    elif isinstance(condition, ast.Negation):
        if effect:
            check.add(condition.span, "an effect cannot assert a negation",
                      "set the attribute to its new value with (= (accessor object) value)")
        elif not isinstance(condition.item, ast.Equality):
            check.add(condition.span, "only (not (= a b)) is supported",
                      "negate a single equality")
        else:
            _check_condition(condition.item, program, domain, check, effect=False, timed=timed)
    elif isinstance(condition, ast.Equality):
        if effect and not isinstance(condition.left, ast.Application):
            check.add(condition.span,
                      "an effect must set an attribute: (= (accessor object) value)",
                      "put the attribute on the left")
        if effect and isinstance(condition.right, ast.Application):
            check.add(condition.right.span, "an effect must set an attribute to a value, "
                      "not to another attribute", "pass the value as a parameter")
        slots = [_check_expression(side, program, domain, check)
                 for side in (condition.left, condition.right)]
        for slot, other in ((slots[0], condition.right), (slots[1], condition.left)):
            value = literal_value(other) if not isinstance(other, ast.Variable) else None
            if slot is not None and value is not None and not type_accepts(slot.type, value):
                check.add(other.span, f"{format_value(value)} is not of type {slot.type_text} "
                          f"(slot '{slot.name}' of class '{slot.owner}')",
                          "compare with a value of the slot's :type")


def _check_expression(expression: ast.Expression, program: ast.ControlProgram, domain: Domain,
                      check: _Checker) -> SlotInfo | None:
    """Check an expression; the slot it reads when that is known (for type checks)."""
    if isinstance(expression, ast.Application):
        owners = domain.accessors.get(expression.function)
        if owners is None:
            check.add(expression.span, f"unknown accessor '{expression.function}'",
                      suggest(expression.function, domain.accessors, what="accessor"))
            return None
        if len(expression.arguments) != 1:
            check.add(expression.span, f"accessor '{expression.function}' takes 1 argument, "
                      f"not {len(expression.arguments)}", f"write ({expression.function} OBJECT)")
            return None
        argument = expression.arguments[0]
        if isinstance(argument, ast.Variable):
            cls = None
            if argument.name in program.parameters and argument.name not in domain.objects:
                cls = domain.parameter_class(argument.name)
            elif argument.name in domain.objects:
                cls = domain.classes[domain.objects[argument.name].class_name]
            else:
                check.add(argument.span, f"'{argument.name}' is neither a parameter of "
                          f"'{program.name}' nor an object",
                          suggest(argument.name, program.parameters, what="parameter"))
            if cls is not None:
                slot = cls.slot_for_accessor(expression.function)
                if slot is None:
                    check.add(expression.span, f"class '{cls.name}' has no attribute "
                              f"'{expression.function}'",
                              "classes with it: " + ", ".join(owners))
                return slot
        elif isinstance(argument, ast.Application):
            _check_expression(argument, program, domain, check)
        return None
    if isinstance(expression, ast.Variable) and expression.name not in program.parameters \
            and expression.name not in domain.objects and not _is_member_value(expression.name,
                                                                                 domain):
        check.add(expression.span, f"'{expression.name}' is neither a parameter of "
                  f"'{program.name}' nor an object",
                  suggest(expression.name, program.parameters, what="parameter"))
    return None


def _is_member_value(name: str, domain: Domain) -> bool:
    for cls in domain.classes.values():
        for slot in cls.slots.values():
            if isinstance(slot.type, ast.MemberType) and any(
                    isinstance(v, ast.Variable) and v.name == name for v in slot.type.values):
                return True
    return False


def _check_number(value: int | float | None, span: ast.Span, what: str,
                  check: _Checker) -> bool:
    """A bound or reward must be a finite number that a float can hold: 1e400 (read as
    infinity), an integer written out past 1.8e308, ``inf`` or ``nan`` are bad input."""
    if value is None:
        return True
    if isinstance(value, float) and not math.isfinite(value) or \
            isinstance(value, int) and abs(value) > sys.float_info.max:
        text = f"an integer of {len(str(abs(value)))} digits" if isinstance(value, int) else \
            str(value)
        check.add(span, f"{what} is {text}, not a finite number",
                  f"write a number of magnitude below {sys.float_info.max:.3g}")
        return False
    return True


def _check_duration(duration: ast.Duration, what: str, check: _Checker) -> None:
    lower, upper = duration.lower, duration.upper
    finite = [_check_number(value, duration.span, f"{name} of {what}", check)
              for name, value in (("the lower bound", lower), ("the upper bound", upper),
                                  ("the min observation delay", duration.min_observation_delay),
                                  ("the max observation delay", duration.max_observation_delay))]
    if not all(finite):
        return
    if lower is not None and lower < 0:
        check.add(duration.span, f"{what} has a negative lower bound {lower}",
                  "durations are at least 0")
    if lower is not None and upper is not None and lower > upper:
        check.add(duration.span, f"{what} has lower bound {lower} above upper bound {upper}",
                  "swap or correct the bounds")
    if duration.contingent and upper is None:
        check.add(duration.span, f"{what} is contingent but has no upper bound",
                  "a contingent duration needs a finite :upper-bound")


def _check_body(root: ast.Body, program: ast.ControlProgram, domain: Domain,
                check: _Checker) -> None:
    # An explicit stack, not recursion: sketches may nest hundreds of forms deep.
    pending = [root]
    while pending:
        body = pending.pop()
        if isinstance(body, ast.Call):
            callee = domain.programs.get(body.program)
            if callee is None:
                check.add(body.span, f"unknown control program '{body.program}'",
                          suggest(body.program, domain.programs, what="control program"))
            elif len(callee.parameters) != len(body.arguments):
                check.add(body.span, f"'{body.program}' takes {len(callee.parameters)} argument"
                          f"{'s' if len(callee.parameters) != 1 else ''} "
                          f"({' '.join(callee.parameters)}), given {len(body.arguments)}",
                          f"write ({body.program} {' '.join(callee.parameters)})")
            for argument in body.arguments:
                _check_expression(argument, program, domain, check)
        elif isinstance(body, ast.Sequence):
            pending.extend(reversed(body.steps))
        elif isinstance(body, ast.Parallel):
            pending.extend(reversed(body.branches))
        elif isinstance(body, ast.Choose):
            for alternative in body.alternatives:
                _check_number(alternative.reward, alternative.span, "the reward", check)
                if alternative.guard is not None:
                    _check_condition(alternative.guard, program, domain, check, effect=False)
            pending.extend(reversed([alternative.body for alternative in body.alternatives]))
        elif isinstance(body, ast.WithTemporalConstraint):
            lower, upper = body.lower, body.upper
            finite = [_check_number(value, body.span, f"the {name} bound of the temporal "
                                    "constraint", check)
                      for name, value in (("lower", lower), ("upper", upper))]
            if all(finite) and lower is not None and upper is not None and lower > upper:
                check.add(body.span, f"temporal constraint has lower bound {lower} above upper "
                          f"bound {upper}", "swap or correct the bounds")
            if finite[0] and lower is not None and lower < 0:
                check.add(body.span, f"temporal constraint has a negative lower bound {lower}",
                          "the end of a form cannot precede its start")
            pending.append(body.body)
        elif isinstance(body, ast.Delay):
            _check_duration(body.duration, "delay", check)


def _check_recursion(programs: Mapping[str, ast.ControlProgram], check: _Checker) -> None:
    # A sketch is expanded in full before planning, so a program that calls itself (directly or
    # through others) would never finish expanding.
    state: dict[str, int] = {}

    def visit(name: str, trail: tuple[str, ...]) -> None:
        state[name] = 1
        program = programs[name]
        if not isinstance(program.body, ast.Primitive):
            for call in ast.calls(program.body):
                if call.program not in programs:
                    continue
                if state.get(call.program) == 1:
                    cycle = trail[trail.index(call.program):] + (name, call.program) \
                        if call.program in trail else (name, call.program)
                    check.add(call.span, f"'{call.program}' calls itself through "
                              + " -> ".join(cycle), "RMPL sketches must not recurse")
                elif call.program not in state:
                    visit(call.program, trail + (name,))
        state[name] = 2

    for name in programs:
        if name not in state:
            visit(name, ())


def build_domain(programs: Sequence[ast.Program]) -> Domain:
    """Build and check the Domain of parsed RMPL files taken together.

    Parameters
    ----------
    programs
        Parsed files: classes, control programs and initial states may be spread over them.

    Returns
    -------
    Domain
        Every class with inherited slots, every control program by name, every object.

    Raises
    ------
    DomainError
        Listing every problem with its span: duplicate names, unknown classes, superclasses,
        accessors, programs or initargs, wrong arity, attributes a class lacks, type mismatches,
        unsupported conditions, bad bounds and programs that call themselves.

    Examples
    --------
    >>> from grammar.parse import parse
    >>> d = build_domain([parse("(defclass robot () ((location :initarg :location "
    ...     ":type integer :accessor location)))"
    ...     "(define-initial-state s () (:objects (r1 (make-instance 'robot :location 4))))")])
    >>> d.objects["r1"].values["location"]
    4
    >>> build_domain([parse("(define-control-program main () (mvoe))")])
    Traceback (most recent call last):
    engine.planning.domain.DomainError: <string>:1:33: error: unknown control program 'mvoe'
      hint: known control programs: main
    """
    check = _Checker()
    classes = _build_classes([c for p in programs for c in p.classes], check)
    objects = _build_objects([s for p in programs for s in p.initial_states], classes, check)
    by_name: dict[str, ast.ControlProgram] = {}
    for program in (cp for p in programs for cp in p.control_programs):
        if program.name in by_name:
            first = by_name[program.name].span
            check.add(program.span, f"control program '{program.name}' is defined twice",
                      f"the first definition is at {first.file}:{first.line}")
            continue
        by_name[program.name] = program
        seen: set[str] = set()
        for parameter in program.parameters:
            if parameter in seen:
                check.add(program.span, f"parameter '{parameter}' appears twice in "
                          f"'{program.name}'", "rename one of them")
            seen.add(parameter)
    accessors: dict[str, list[str]] = {}
    for cls in classes.values():
        for slot in cls.slots.values():
            owners = accessors.setdefault(slot.accessor, []) if slot.accessor else None
            if owners is not None and cls.name not in owners:
                owners.append(cls.name)
    domain = Domain(classes, by_name, objects, {k: tuple(v) for k, v in accessors.items()})
    for program in by_name.values():
        if isinstance(program.body, ast.Primitive):
            primitive = program.body
            if primitive.requires is not None:
                _check_condition(primitive.requires, program, domain, check, effect=False)
            if primitive.effect is not None:
                _check_condition(primitive.effect, program, domain, check, effect=True)
            if primitive.duration is not None:
                _check_duration(primitive.duration, f"the duration of '{program.name}'", check)
        else:
            _check_body(program.body, program, domain, check)
    _check_recursion(by_name, check)
    if check.problems:
        raise DomainError(sorted(check.problems, key=lambda p: (p.span.file, p.span.line,
                                                                 p.span.column)))
    return domain

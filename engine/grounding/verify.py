"""Algorithm 1 of the thesis: check a mission command against the RMPL domain.

Owns the typed failures of a mission (each pointing at the element of the command at fault), the
rules that decide which class a program's parameter takes, and the VerifiedMission. It reads the
parsed Domain, never text, and knows nothing of scene graphs, plans or files.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from grammar import ast
from grammar.command import CommandError, MissionCommand, Words
from grammar.words import DEFAULT, Lexicon, article, singular, suggest

from engine.planning.domain import ClassInfo, Domain

__all__ = [
    "MissionError",
    "UnknownActionError",
    "UnknownAgentTypeError",
    "UnknownObjectTypeError",
    "AgentCannotActError",
    "ActionNotApplicableError",
    "NoTargetsError",
    "mission_error",
    "TypingRule",
    "ParameterType",
    "VerifiedMission",
    "parameter_types",
    "verify",
]


class MissionError(CommandError):
    """A mission that cannot be carried out, pointing at the element of the command at fault."""


class UnknownActionError(MissionError):
    """The action is not a control program of the domain."""


class UnknownAgentTypeError(MissionError):
    """The agent type is not a class of the domain."""


class UnknownObjectTypeError(MissionError):
    """The target type is not a class of the domain."""


class AgentCannotActError(MissionError):
    """The action has no parameter an agent of this type can stand for."""


class ActionNotApplicableError(MissionError):
    """The action has no parameter an object of the target type can stand for."""


class NoTargetsError(MissionError):
    """The scene graph has no object of the target type in rooms of the room type."""



def mission_error(kind: type[MissionError], command: MissionCommand, words: Words, message: str,
                  hint: str = "") -> MissionError:
    """A ``kind`` of failure placed under the words of ``command`` it is about."""
    return kind(message, command.source, words.column, words.end_column - words.column,
                hint=hint)


class TypingRule(enum.Enum):
    """How the class a parameter takes was decided; the value is said when reporting."""

    NAMED = "its name is the class (the RMPL convention)"
    PASSED = "it is passed on to a parameter named after a class"
    VALUE = "it is compared with an attribute that holds a value, not an object"
    ACCESSORS = "only these classes define every accessor applied to it"
    UNCONSTRAINED = "nothing in the program constrains it"


@dataclass(frozen=True, slots=True)
class ParameterType:
    """The classes a program's parameter may stand for, and the rule that decided it."""

    parameter: str
    classes: tuple[str, ...]
    rule: TypingRule
    detail: str

    def accepts(self, cls: ClassInfo, domain: Domain) -> bool:
        return any(cls.is_a(name, domain.classes) for name in self.classes)

    @property
    def reason(self) -> str:
        return f"{self.parameter}: {self.rule.value}" + (f" ({self.detail})" if self.detail else "")


def _holds_value(domain: Domain, accessor: str) -> str | None:
    """The type of the attribute ``accessor`` reads when it is a value type (not a class)."""
    for cls in domain.classes.values():
        slot = cls.slot_for_accessor(accessor)
        if slot is not None and slot.type is not None and not (
                isinstance(slot.type, ast.SymbolType) and slot.type.name in domain.classes):
            return slot.type_text
    return None


def _uses(domain: Domain, program: ast.ControlProgram, parameter: str,
          seen: frozenset[tuple[str, str]]) -> tuple[set[str], set[tuple[str, str]], str]:
    """Accessors applied to ``parameter`` (through calls too), the class-named parameters it
    reaches as (program, parameter), and the attribute it is compared with if that holds a
    value (so the parameter is a value, not an object)."""
    accessors: set[str] = set()
    named: set[tuple[str, str]] = set()
    value = ""
    is_it = ast.Variable(parameter)
    if isinstance(program.body, ast.Primitive):
        parts = [p for p in (program.body.requires, program.body.effect) if p is not None]
        for part in parts:
            for expression in ast.expressions(part):
                if isinstance(expression, ast.Application) and is_it in expression.arguments:
                    accessors.add(expression.function)
            for equality in ast.equalities(part):
                sides = (equality.left, equality.right)
                for this, other in (sides, sides[::-1]):
                    if this == is_it and isinstance(other, ast.Application):
                        kind = _holds_value(domain, other.function)
                        if kind is not None:
                            value = f"({other.function} ...) holds {kind}"
        return accessors, named, value
    for body in ast.bodies(program.body):
        if not isinstance(body, ast.Call):
            continue
        for expression in ast.expressions(body):
            if isinstance(expression, ast.Application) and is_it in expression.arguments:
                accessors.add(expression.function)
        callee = domain.programs.get(body.program)
        if callee is None:
            continue
        for argument, callee_parameter in zip(body.arguments, callee.parameters):
            key = (callee.name, callee_parameter)
            if argument != is_it or key in seen:
                continue
            if callee_parameter in domain.classes:
                named.add(key)
            more_accessors, more_named, more_value = _uses(domain, callee, callee_parameter,
                                                           seen | {key})
            accessors |= more_accessors
            named |= more_named
            value = value or (more_value and f"{more_value}, in {callee.name}")
    return accessors, named, value


def parameter_types(domain: Domain, program: ast.ControlProgram) -> tuple[ParameterType, ...]:
    """The classes each parameter of ``program`` may stand for.

    A parameter named after a class takes that class (``water (robot plant)``); otherwise the
    class-named parameters it is passed on to decide; otherwise the classes that define every
    accessor the program (and the programs it calls) applies to it; otherwise any class.
    Subclasses of a class it takes are accepted too.
    """
    types = []
    every = tuple(sorted(domain.classes))
    for parameter in program.parameters:
        if parameter in domain.classes:
            types.append(ParameterType(parameter, (parameter,), TypingRule.NAMED, ""))
            continue
        accessors, named, value = _uses(domain, program, parameter, frozenset())
        if value and not named and not accessors:
            types.append(ParameterType(parameter, (), TypingRule.VALUE, value))
        elif named:
            classes = tuple(sorted({p for _, p in named}))
            detail = ", ".join(f"{p} of {prog}" for prog, p in sorted(named))
            types.append(ParameterType(parameter, classes, TypingRule.PASSED, detail))
        elif accessors:
            classes = tuple(name for name in every if all(
                domain.classes[name].slot_for_accessor(a) is not None for a in accessors))
            types.append(ParameterType(parameter, classes, TypingRule.ACCESSORS,
                                       ", ".join(sorted(accessors))))
        else:
            types.append(ParameterType(parameter, every, TypingRule.UNCONSTRAINED, ""))
    return tuple(types)


@dataclass(frozen=True, slots=True)
class VerifiedMission:
    """A mission the domain can carry out: which program, and which parameter is which.

    ``by_location`` says the target parameter takes the target's location (a move action
    proper), not the target itself.
    """

    command: MissionCommand
    program: ast.ControlProgram
    agent_class: str
    target_class: str
    agent_parameter: int
    target_parameter: int
    typing: tuple[ParameterType, ...]
    by_location: bool = False


def _resolve_class(domain: Domain, words: Words, lexicon: Lexicon) -> str | None:
    """The domain class the words name: the lexicon's class, or the words hyphenated."""
    name = lexicon.canonical(words.text, known=domain.classes)
    if name in domain.classes:
        return name
    for form in singular(words.text):
        if form.replace(" ", "-") in domain.classes:
            return form.replace(" ", "-")
    return None


def _participle(action: str) -> str:
    verb = action.split("-")[-1]
    if verb.endswith("y") and verb[-2:-1] not in "aeiou":
        return verb[:-1] + "ied"
    return verb + ("d" if verb.endswith("e") else "ed")


def _a(noun: str) -> str:
    return f"{article(noun)} {noun}"


def _destination(program: ast.ControlProgram, agent_parameter: int) -> int | None:
    """For a move action proper, the parameter it takes the agent to: a primitive whose effect
    sets ``(location AGENT)`` to another of its parameters. None for any other program."""
    if not isinstance(program.body, ast.Primitive) or program.body.effect is None:
        return None
    agent = ast.Variable(program.parameters[agent_parameter])
    for equality in ast.equalities(program.body.effect):
        for this, other in ((equality.left, equality.right), (equality.right, equality.left)):
            if (isinstance(this, ast.Application) and this.function == "location"
                    and this.arguments == (agent,) and isinstance(other, ast.Variable)
                    and other.name in program.parameters and other != agent):
                return program.parameters.index(other.name)
    return None


def verify(command: MissionCommand, domain: Domain, lexicon: Lexicon = DEFAULT
           ) -> VerifiedMission:
    """Algorithm 1: check a mission against the domain, on the parsed Domain, not on text.

    Class words are read through ``lexicon`` (the scene's words: "trash" is a trashcan). As in
    the thesis, the object test is skipped for a move action proper (``move (robot
    destination)``, whose effect puts the agent at its destination): the target is then a place
    to go, taken from each object's location; a program that merely has "move" in its name is
    tested like any other.

    Raises
    ------
    UnknownActionError, UnknownAgentTypeError, UnknownObjectTypeError
        A name the domain does not define, with a did-you-mean.
    AgentCannotActError
        The action has no parameter for an agent of this type.
    ActionNotApplicableError
        The action has no parameter for objects of the target type ("a trashcan cannot be
        watered: move-and-water takes a plant").
    """
    action = command.action.text
    program = domain.programs.get(action)
    if program is None:
        raise mission_error(
            UnknownActionError, command, command.action,
            f"the action {action} is not defined in the domain",
            suggest(action, domain.programs, shown="{}", what="control program", listed=10))
    agent_class = _class_named(domain, command, command.agent, lexicon, UnknownAgentTypeError,
                               "agent")
    target_class = _class_named(domain, command, command.target, lexicon,
                                UnknownObjectTypeError, "object")
    typing = parameter_types(domain, program)
    signature = f"{action} ({' '.join(program.parameters)})"
    if len(program.parameters) != 2:
        raise mission_error(
            AgentCannotActError, command, command.action,
            f"{signature} takes {len(program.parameters)} parameters; a mission binds "
            f"two, the agent and the target",
            "choose a program of an agent and one object, such as move-and-water")
    agent_info, target_info = domain.classes[agent_class], domain.classes[target_class]
    agent_slots = [i for i, t in enumerate(typing) if t.accepts(agent_info, domain)]
    target_slots = [i for i, t in enumerate(typing) if t.accepts(target_info, domain)]
    for agent_parameter in agent_slots:
        for target_parameter in target_slots:
            if agent_parameter != target_parameter:
                return VerifiedMission(command, program, agent_class, target_class,
                                       agent_parameter, target_parameter, typing)
    for agent_parameter in agent_slots:
        destination = _destination(program, agent_parameter)
        if destination is not None and target_info.slot_for_accessor("location") is not None:
            return VerifiedMission(command, program, agent_class, target_class,
                                   agent_parameter, destination, typing, by_location=True)
    raise _no_fit(command, agent_class, target_class, typing, agent_slots, target_slots,
                  signature)


def _class_named(domain: Domain, command: MissionCommand, words: Words, lexicon: Lexicon,
                 kind: type[MissionError], role: str) -> str:
    """The domain class ``words`` name; a ``kind`` of failure, with a did-you-mean, if none."""
    name = _resolve_class(domain, words, lexicon)
    if name is None:
        raise mission_error(
            kind, command, words, f"the {role} type {words.text} does not exist in the domain",
            suggest(words.text, domain.classes, shown="{}", what="class", listed=10))
    return name


def _takes(t: ParameterType) -> str:
    return " or ".join(_a(c) for c in t.classes) or "a value, not an object"


def _no_fit(command: MissionCommand, agent_class: str, target_class: str,
            typing: tuple[ParameterType, ...], agent_slots: list[int], target_slots: list[int],
            signature: str) -> MissionError:
    """Why no two parameters of the action take the agent and the target: the agent fits none,
    or only the parameter the target needs, or the target fits none."""
    action = command.action.text
    if not agent_slots:
        return mission_error(
            AgentCannotActError, command, command.agent,
            f"{_a(agent_class)} cannot carry out {action}: {signature} takes "
            f"{' and '.join(_takes(t) for t in typing)}",
            "decided because " + "; ".join(t.reason for t in typing))
    # Both fit only one and the same parameter: by convention the first is the agent's.
    shared = agent_slots[0] if agent_slots == target_slots else None
    if shared == 1:
        return mission_error(
            AgentCannotActError, command, command.agent,
            f"{_a(agent_class)} cannot carry out {action}: its agent parameter "
            f"{typing[0].parameter} takes {_takes(typing[0])}",
            f"decided because {typing[0].reason}")
    target_typing = typing[1 - agent_slots[0]]
    return mission_error(
        ActionNotApplicableError, command, command.target,
        f"{_a(target_class)} cannot be {_participle(action)}: {action} takes "
        f"{_takes(target_typing)}", f"decided because {target_typing.reason}")

"""An independent check of a plan against the semantics of docs/rmpl.md ("What a plan means").

Reads only the TPN (with its initial state) and the QSP, and shares no code with the planner's
search: it rebuilds the plan's network exactly (rational seconds, all-pairs bounds), then checks
that every constraint holds at the earliest and the latest schedule, that no two writes of
different values can share an instant, and that every requirement holds in every schedule the
QSP allows. Dense: meant for plans of up to a few hundred events (tests, small missions).
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np

from grammar import ast

from engine.planning.values import Value, same_value
from engine.planning.qsp import QSP
from engine.planning.tpn import TPN, Const, Episode, Fluent, Requirement

__all__ = ["validate"]


def _closure(size: int, edges: list[tuple[int, int, Fraction]]) -> np.ndarray:
    """``D[a, b]``: the largest ``t_b - t_a`` any schedule allows (exact; inf when open)."""
    scale = 1
    for _, _, weight in edges:
        scale = math.lcm(scale, weight.denominator)
    matrix = np.full((size, size), math.inf, dtype=object)
    for i in range(size):
        matrix[i, i] = 0
    for a, b, weight in edges:
        value = int(weight * scale)
        if value < matrix[a, b]:
            matrix[a, b] = value
    for k in range(size):
        matrix = np.minimum(matrix, matrix[:, k, None] + matrix[None, k, :])
    return np.vectorize(lambda v: v if v == math.inf else Fraction(v, scale),
                        otypes=[object])(matrix)


class _Check:
    def __init__(self, tpn: TPN, qsp: QSP) -> None:
        self.tpn = tpn
        self.qsp = qsp
        self.problems: list[str] = []
        self.chosen = frozenset((c.choice, c.alternative) for c in qsp.choices)
        self.episodes = [e for e in tpn.episodes if e.guard <= self.chosen]
        edges = []
        for c in qsp.constraints:
            if c.ub != math.inf:
                edges.append((c.source_event, c.target_event, Fraction(c.ub)))
            edges.append((c.target_event, c.source_event, -Fraction(c.lb)))
        self.d = _closure(len(tpn.events), edges)

    def always_before(self, a: int, b: int, strict: bool) -> bool:
        """Whether every schedule has ``t_a < t_b`` (``strict``) or ``t_a <= t_b``."""
        most = self.d[b, a]  # the largest t_a - t_b
        return most < 0 if strict else most <= 0

    def structure(self) -> None:
        picked = {}
        for choice, alternative in self.chosen:
            picked.setdefault(choice, []).append(alternative)
        for choice in self.tpn.choices:
            active = choice.guard <= self.chosen
            count = len(picked.get(choice.id, []))
            if active and count != 1 or not active and count:
                self.problems.append(f"choice {choice.id} has {count} alternatives chosen, "
                                     f"but is {'active' if active else 'not taken'}")
        planned = sorted(e.id for e in self.qsp.episodes)
        if planned != [e.id for e in self.episodes]:
            self.problems.append(f"the plan's episodes {planned} are not those of the chosen "
                                 f"branches {[e.id for e in self.episodes]}")
        listed = {(c.source_event, c.target_event, Fraction(c.lb), c.ub) for c in
                  self.qsp.constraints}
        for c in self.tpn.constraints:
            if c.guard <= self.chosen and (c.start, c.end, Fraction(c.lb), c.ub) not in listed:
                self.problems.append(f"constraint {c.id} ({c.text}) of the sketch is missing")

    def schedules(self) -> None:
        start = self.tpn.start
        if any(self.d[i, i] < 0 for i in range(len(self.tpn.events))):
            self.problems.append("the plan's constraints are inconsistent")
            return
        window = {e.id: e for e in self.qsp.events}
        earliest = {e: -self.d[e, start] for e in window}
        latest = {e: self.d[start, e] for e in window}
        for e, shown in window.items():
            if float(earliest[e]) != shown.earliest or (latest[e] == math.inf) != \
                    (shown.latest == math.inf) or latest[e] != math.inf and \
                    float(latest[e]) != shown.latest:
                self.problems.append(f"e{e}'s window [{shown.earliest}, {shown.latest}] is not "
                                     f"[{float(earliest[e])}, {float(latest[e])}]")
        for times, name in ((earliest, "earliest"), (latest, "latest")):
            if any(t == math.inf for t in times.values()):
                continue
            for c in self.qsp.constraints:
                gap = times[c.target_event] - times[c.source_event]
                if not c.lb <= gap <= c.ub:
                    self.problems.append(f"the {name} schedule breaks {c.text} "
                                         f"(e{c.source_event} -> e{c.target_event})")

    def writes(self, fluent: Fluent) -> list[tuple[Episode, int, Value]]:
        return [(e, e.start if x.when is ast.When.AT_START else e.end, x.value)
                for e in self.episodes for x in e.effects if x.fluent == fluent]

    def state(self) -> None:
        fluents = {x.fluent for e in self.episodes for x in e.effects}
        for fluent in fluents:
            writes = self.writes(fluent)
            for i, (a, ta, va) in enumerate(writes):
                for b, tb, vb in writes[i + 1:]:
                    if a.id != b.id and not same_value(va, vb) and not (
                            self.always_before(ta, tb, True) or self.always_before(tb, ta, True)):
                        self.problems.append(f"{a.text} and {b.text} may set {fluent} to "
                                             "different values at one instant")

    def stable(self, fluent: Fluent, consumer: Episode, begin: int, finish: int, good) -> bool:
        """Whether one write accepted by ``good`` (or the initial value) comes before ``begin``
        in every schedule and every write that ``good`` rejects comes, in every schedule,
        before it or after the check ends at ``finish``."""
        writes = self.writes(fluent)
        bad = [(e, t) for e, t, v in writes if not good(v)]
        candidates = [(e, t) for e, t, v in writes if good(v)]
        for producer, at in candidates + [(None, None)]:
            if producer is None:
                if fluent not in self.tpn.initial or not good(self.tpn.initial[fluent]):
                    continue
            elif not self.always_before(at, begin, strict=producer.id == consumer.id):
                continue
            if all((producer is not None and self.always_before(t, at, True))
                   or self.always_before(finish, t, strict=e.id != consumer.id)
                   for e, t in bad):
                return True
        return False

    def requirement(self, episode: Episode, r: Requirement) -> None:
        begin = episode.end if r.when is ast.When.AT_END else episode.start
        finish = episode.start if r.when is ast.When.AT_START else episode.end
        written = {x.fluent for e in self.episodes for x in e.effects}

        def value_of(term) -> Value | None:
            if isinstance(term, Const):
                return term.value
            return self.tpn.initial.get(term) if term not in written else None

        left, right = value_of(r.left), value_of(r.right)
        if left is not None and right is not None:
            holds = same_value(left, right) == r.positive
        elif isinstance(r.left, Fluent) and isinstance(r.right, Fluent) and \
                left is None and right is None:
            holds = any(
                self.stable(r.left, episode, begin, finish, lambda v, a=a: same_value(v, a))
                and self.stable(r.right, episode, begin, finish, lambda v, b=b: same_value(v, b))
                for a in self.values(r.left) for b in self.values(r.right)
                if same_value(a, b) == r.positive)
        else:
            fluent = r.left if left is None else r.right
            known = right if left is None else left
            holds = self.stable(fluent, episode, begin, finish,
                                lambda v: same_value(v, known) == r.positive)
        if not holds:
            self.problems.append(f"{episode.text} requires {r}, which some schedule of the plan "
                                 "breaks")

    def values(self, fluent: Fluent) -> list[Value]:
        found = [v for _, _, v in self.writes(fluent)]
        if fluent in self.tpn.initial:
            found.append(self.tpn.initial[fluent])
        return found


def validate(tpn: TPN, qsp: QSP) -> list[str]:
    """What is wrong with ``qsp`` as a plan of ``tpn`` (empty: it is a valid plan).

    Every requirement must hold in every schedule that the QSP's constraints allow (proved by a
    single write before the check that no write of a breaking value can follow before the check
    ends), no two writes of different values may share an instant, every constraint holds at the
    earliest and the latest schedule, and the windows are those of the constraints.
    """
    check = _Check(tpn, qsp)
    check.structure()
    check.schedules()
    check.state()
    for episode in check.episodes:
        for requirement in episode.requirements:
            check.requirement(episode, requirement)
    return check.problems

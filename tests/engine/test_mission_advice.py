"""Advice that makes the mission run (issue 18, section 2), checked by acting on it: every
relaxation the explanation suggests, applied as the user would (the deadline rewritten in the
mission command), runs the mission through a nominal execution, and 1% less does not; and the
rounds of engine.advice against a hand-made mission whose needs are known."""

from __future__ import annotations

from fractions import Fraction

import pytest

from grammar.command import parse_mission
from grammar.parse import parse, parse_file
from engine.advice import MAX_ROUNDS, Floor, Setter, Trial, advise
from engine.mission import MissionSetup, Stage, run_mission
from engine.motion.vehicles import load_vehicles
from engine.planning.explain import bound_text
from engine.planning.qsp import Relaxation
from engine.scene import worlds

DOMAIN = (parse_file(worlds.domain_path()),)
(ROBOT,) = load_vehicles(worlds.vehicles_path())

# A control program typed into the console, as sessions/typed-control-program.session types it.
TYPED = parse("(define-control-program move-and-water-twice (robot plant)\n"
              "  (sequence (:slack t)\n"
              "    (move robot (location plant))\n"
              "    (water robot plant)\n"
              "    (water robot plant)))", "<console>")


def mission(index, out, program: str, room: str, upper: str, domain, advise: bool = True):
    command = parse_mission(f'["robot", "{program}", "plant", "{room}", (0,{upper})]')
    return run_mission(MissionSetup(command, domain, index, (ROBOT,), out, advise=advise),
                       Stage.EXECUTION)


def succeeded(run) -> bool:
    return run.feasible and run.execution is not None and run.execution.succeeded


def suggested(run) -> tuple[Relaxation, ...]:
    """What the explanation tells the user to change: the conflict's relaxations when the plan
    is infeasible, else the advice's (the plan met the deadline; a later stage did not)."""
    if run.plan.conflict is not None:
        return run.plan.conflict.relaxations
    return tuple(run.advice.worded(r) for r in run.advice.relaxations)


@pytest.mark.slow
@pytest.mark.parametrize("program, room, upper, domain", [
    ("move-and-water", "hallway", "30", DOMAIN),
    ("move-and-water", "hallway", "45", DOMAIN),
    ("move-and-water", "hallway", "60", DOMAIN),
    ("move-and-water-twice", "office", "12", DOMAIN + (TYPED,)),
], ids=["office-30", "office-45", "office-60", "typed-two-plants-12"])
def test_every_suggested_relaxation_runs_the_mission_and_one_percent_less_does_not(
        coarse_office_index, tmp_path, program, room, upper, domain):
    advised = mission(coarse_office_index, tmp_path / "advised", program, room, upper, domain)
    assert not succeeded(advised)
    advice = advised.advice
    assert advice is not None and advice.verified, advice
    relaxations = suggested(advised)
    assert relaxations
    for number, relaxation in enumerate(relaxations):
        # The deadline of main.rmpl, from what the command said to what the stage needs.
        assert relaxation.source.startswith(f"{advised.files['main.rmpl']}:")
        assert relaxation.old == Fraction(upper) and relaxation.new > relaxation.old
        assert relaxation.text.endswith(f"{advice.setter.value} needs "
                                        f"{bound_text(relaxation.new)} s")
        applied = mission(coarse_office_index, tmp_path / f"applied-{number}", program, room,
                          bound_text(relaxation.new), domain, advise=False)
        assert succeeded(applied), (applied.trajectory, applied.execution)
        less = bound_text(Fraction(relaxation.new) * Fraction(99, 100))
        short = mission(coarse_office_index, tmp_path / f"short-{number}", program, room, less,
                        domain, advise=False)
        assert not succeeded(short)


@pytest.mark.slow
def test_the_planners_own_figure_falls_short_so_the_advice_names_a_later_stage(
        coarse_office_index, tmp_path):
    advised = mission(coarse_office_index, tmp_path / "advised", "move-and-water", "hallway",
                      "30", DOMAIN, advise=False)
    planners = advised.plan.conflict.relaxation
    at_planners = mission(coarse_office_index, tmp_path / "planners", "move-and-water",
                          "hallway", bound_text(planners.new), DOMAIN, advise=False)
    assert at_planners.planned and not succeeded(at_planners)
    assert at_planners.trajectory is not None and not at_planners.trajectory.status.solved


# ---------------------------------------------------------------- the rounds, by hand


def _deadline(old: Fraction, new: Fraction) -> Relaxation:
    return Relaxation("main.rmpl:3", f"<= {old}", old, new, f"raise main from {old} to {new}")


class _Mission:
    """A sequence of legs whose planner knows only lower bounds 1 s each; the trajectory needs
    ``flown`` per leg and the execution ``executed``: the least deadline the whole mission
    meets is the sum of the larger of the two, worked out here by hand."""

    def __init__(self, flown: dict[int, Fraction], executed: dict[int, Fraction]) -> None:
        self.flown, self.executed = flown, executed
        self.tried: list[Fraction] = []

    def relax(self, floors) -> tuple[Relaxation, ...]:
        need = sum(max(Fraction(1), floors[k].seconds if k in floors else Fraction(1))
                   for k in self.flown)
        return (_deadline(Fraction(1), need),)

    def trial(self, relaxations) -> Trial:
        deadline = relaxations[0].new
        self.tried.append(deadline)
        if deadline < sum(self.flown.values()):
            return Trial(False, Setter.TRAJECTORY, "late leg",
                         {k: Floor(v, "leg") for k, v in self.flown.items()})
        if deadline < sum(max(self.flown[k], self.executed[k]) for k in self.flown):
            return Trial(False, Setter.EXECUTION, "late event",
                         {k: Floor(v, "executed") for k, v in self.executed.items()})
        return Trial(True)


def test_the_rounds_end_at_the_least_deadline_the_whole_mission_meets_and_name_its_stage():
    world = _Mission({0: Fraction(2), 1: Fraction(3)}, {0: Fraction(5, 2), 1: Fraction(3)})
    advice = advise(Trial(False, Setter.PLAN, "too short"), world.relax, world.trial)
    assert advice.verified and advice.setter is Setter.EXECUTION
    assert [r.new for r in advice.relaxations] == [Fraction(11, 2)]   # 2.5 + 3, by hand
    assert world.tried == [2, 5, Fraction(11, 2)]
    assert advice.worded(advice.relaxations[0]).text.endswith("a nominal execution needs 5.5 s")


def test_a_plan_the_trajectory_alone_sets_is_named_for_the_trajectory():
    world = _Mission({0: Fraction(2), 1: Fraction(3)}, {0: Fraction(1), 1: Fraction(1)})
    advice = advise(Trial(False, Setter.PLAN, "too short"), world.relax, world.trial)
    assert advice.verified and advice.setter is Setter.TRAJECTORY
    assert advice.relaxations[0].new == 5 and world.tried == [2, 5]


def test_a_shortfall_no_bound_helps_gives_unverified_advice_with_the_reason():
    def trial(relaxations):
        return Trial(False, None, "no chain of safe regions joins the start to its target")

    advice = advise(Trial(False, Setter.PLAN, "too short"),
                    lambda floors: (_deadline(Fraction(10), Fraction(12)),), trial)
    assert not advice.verified and "no chain of safe regions" in advice.message
    assert "still fails" in advice.worded(advice.relaxations[0]).text


def test_the_rounds_stop_when_nothing_rises_and_never_exceed_their_bound():
    calls = []

    def stuck(relaxations):
        calls.append(relaxations)
        return Trial(False, Setter.EXECUTION, "late", {0: Floor(Fraction(2), "executed")})

    advice = advise(Trial(False, Setter.PLAN, "too short"),
                    lambda floors: (_deadline(Fraction(10), Fraction(12)),), stuck)
    assert not advice.verified and len(calls) == 2   # the second round measured nothing new

    rising = iter(range(1, 100))

    def creeping(relaxations):
        return Trial(False, Setter.TRAJECTORY, "late",
                     {0: Floor(Fraction(next(rising)), "leg")})

    advice = advise(Trial(False, Setter.PLAN, "too short"),
                    lambda floors: (_deadline(Fraction(10), Fraction(12)),), creeping)
    assert not advice.verified and advice.rounds == MAX_ROUNDS

"""The executive on the coarse office and on random plans, checked by independent validators.

Every execution here is checked by ``schedule_violations``, written from the semantics of a QSP
(each constraint ``lb <= t_to - t_from <= ub``, each planned window, each event once, no event
before one it must follow) and reading only the QSP and the dispatch log, and by
``obstacle_hits``, a shapely check of the executed path against the model's obstacles.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString

import office_case
from engine.planning import stn as stnlib
from engine.execution.dispatch import IncrementalDispatcher, plan_view
from engine.execution.executive import Executive, Settings
from engine.execution.record import ReplanKind, plot_execution
from engine.execution.kinds import ExecutionStatus
from engine.grounding.model import ExecutiveModel
from engine.stage import Stage
from engine.planning.qsp import QSP, EventWindow, PlannedConstraint
from engine.planning.tpn import Episode
from grammar import ast
from engine.session import ExecutionError, Session
from engine.execution.simulation import DisturbanceError, door_blocker
from engine.motion.vehicles import load_vehicles
from engine.scene import worlds

WATER_ALL = office_case.mission()
TIGHT = office_case.mission(upper=120)
CONFERENCE = office_case.mission(room="conference room", upper=600)
SLACK = 1e-6


# ------------------------------------------------------------------ independent checks


def schedule_violations(qsp: QSP, events, *, complete: bool) -> list[str]:
    """What is wrong with a dispatch log against the QSP's own constraints and windows."""
    problems = []
    times: dict[int, float] = {}
    order: dict[int, int] = {}
    by_label = {e.label: e.id for e in qsp.events}   # the log names events as JSON does
    for position, event in enumerate(events):
        key = by_label[event.id]
        if key in times:
            problems.append(f"{event.id} happened twice")
        times[key] = event.time
        order[key] = position
    log_times = [e.time for e in events]
    if any(b < a - SLACK for a, b in zip(log_times, log_times[1:])):
        problems.append("the log goes back in time")
    if complete and set(times) != {e.id for e in qsp.events}:
        problems.append(f"missing events: {sorted({e.id for e in qsp.events} - set(times))}")
    origin = times.get(qsp.start, 0.0)
    for window in qsp.events:
        if window.id in times:
            t = times[window.id] - origin
            if not window.earliest - SLACK <= t <= window.latest + SLACK:
                problems.append(f"{window.id} at {t} outside [{window.earliest}, {window.latest}]")
    for c in qsp.constraints:
        if c.source_event in times and c.target_event in times:
            gap = times[c.target_event] - times[c.source_event]
            if not c.lb - SLACK <= gap <= c.ub + SLACK:
                problems.append(f"{c.source_event}->{c.target_event}: {gap} not in [{c.lb}, {c.ub}]")
            if c.lb >= 0 and order[c.target_event] < order[c.source_event] \
                    and times[c.target_event] < times[c.source_event] - SLACK:
                problems.append(f"{c.target_event} before its predecessor {c.source_event}")
        elif c.target_event in times and c.lb > 0 and c.source_event not in times:
            problems.append(f"{c.target_event} happened, {c.source_event} it follows never did")
    return problems


def obstacle_hits(samples: np.ndarray, obstacles) -> bool:
    path = LineString(samples[:, 1:3])
    return bool(path.intersects(shapely.union_all(list(obstacles))))


def check(run, execution, *, complete: bool) -> None:
    """Each plan's events against that plan (the mission's, then each schedule replan's), and
    the driven path against the obstacles."""
    plans = (run.plan.qsp, *execution.rescheduled)
    for k, qsp in enumerate(plans):
        events = [e for e in execution.events if e.plan == k]
        last = k == len(plans) - 1
        assert schedule_violations(qsp, events, complete=complete and last) == [], k
    assert [e.plan for e in execution.events] == sorted(e.plan for e in execution.events)
    assert not obstacle_hits(execution.samples, run.model.obstacles)


# ------------------------------------------------------------------ the office


@pytest.fixture(scope="module")
def office(coarse_office_file, tmp_path_factory):
    session = Session(coarse_office_file)
    run = session.mission(WATER_ALL, out=tmp_path_factory.mktemp("water-all"))
    assert run.feasible
    return session


@pytest.fixture(scope="module")
def tight_office(coarse_office_file, tmp_path_factory):
    session = Session(coarse_office_file)
    run = session.mission(TIGHT, out=tmp_path_factory.mktemp("tight"))
    assert run.feasible
    return session


def execute(session: Session, seed: int = 0, disturbances=()):
    session.execute(seed, disturbances)
    return session.run_execution()


def test_office_mission_waters_every_plant_inside_the_deadline(office):
    execution = execute(office)
    run = office.last_run
    assert execution.status is ExecutionStatus.SUCCEEDED, execution.reason
    plants = [t.name for t in run.problem.targets]
    assert len(plants) == 6
    assert all(execution.final_state[p]["watered"] is True for p in plants)
    # The robot ends where the last move took it: the model run forward, not the plan copied.
    last_move = [e for e in run.plan.qsp.episodes if e.activity == "move"][-1]
    assert execution.final_state["robot1"]["location"] == last_move.args[1]
    assert max(e.time for e in execution.events) <= run.command.upper
    check(run, execution, complete=True)
    body = min(o.distance(LineString(execution.samples[:, 1:3])) for o in run.model.obstacles)
    assert body >= run.vehicles[0].radius
    # The files: execution.json as documented, executed.csv with one row per sample.
    document = json.loads(run.files["execution.json"].read_text())
    assert document["status"] == "succeeded" and document["seed"] == 0
    assert [e["id"] for e in document["events"]] == [e.id for e in execution.events]
    assert document["final_state"]["plant-1"]["watered"] is True
    rows = run.files["executed.csv"].read_text().splitlines()
    assert rows[0] == "t,x,y,vx,vy,ax,ay,region"
    assert len(rows) == len(execution.samples) + 1
    # Each row's region is a safe region that holds the row's position (shapely's say).
    polygons = {str(r.id): shapely.Polygon(r.vertices).buffer(1e-6)
                for r in run.model.safe_regions}
    named = [(row, region) for row, region in zip(execution.samples, execution.regions) if region]
    assert len(named) > 0.9 * len(execution.samples)
    assert all(polygons[region].contains(shapely.Point(row[1:3])) for row, region in named)
    # The plants are watered from inside their interest regions (to the arrival tolerance).
    standing = {r.name: r.polygon for r in run.model.interest_regions}
    for event in execution.events:
        if event.activity and event.activity.startswith("(water") and "start" in event.name:
            plant = event.activity.split()[-1].rstrip(")")
            row = execution.samples[np.searchsorted(execution.samples[:, 0], event.time)]
            assert standing[plant].distance(shapely.Point(row[1:3])) <= Settings().arrival
    # The path followed is the trajectory stage's: never far from it.
    planned = LineString(run.trajectory.trajectory.positions)
    assert max(planned.distance(shapely.Point(p)) for p in execution.samples[:, 1:3]) < 0.5


def test_the_vehicle_keeps_to_its_bounds(office):
    execution = execute(office, seed=1)
    vehicle = office.last_run.vehicles[0]
    velocity, accel = execution.samples[:, 3:5], execution.samples[:, 5:7]
    assert (velocity >= vehicle.velocity_bounds[:, 0] - 1e-9).all()
    assert (velocity <= vehicle.velocity_bounds[:, 1] + 1e-9).all()
    assert (np.abs(accel) <= np.abs(vehicle.accel_bounds).max() + 1e-6).all()
    # The samples integrate: positions follow from the velocities (trapezoid rule).
    t, p = execution.samples[:, 0], execution.samples[:, 1:3]
    steps = np.diff(t)[:, None] * (velocity[1:] + velocity[:-1]) / 2
    assert np.allclose(np.diff(p, axis=0), steps, atol=1e-9)


def test_a_push_forces_a_trajectory_replan_and_the_mission_still_succeeds(office):
    execution = execute(office, disturbances=("push",))
    assert execution.status is ExecutionStatus.SUCCEEDED, execution.reason
    pushed = [r for r in execution.replans if r.what is ReplanKind.TRAJECTORY]
    assert pushed and "off the path" in pushed[0].reason
    assert pushed[0].time > 0
    check(office.last_run, execution, complete=True)
    document = json.loads(office.last_run.files["execution.json"].read_text())
    assert document["replans"][0]["what"] == "trajectory"
    assert document["disturbances"] == ["push"]


def test_a_slowed_actuator_that_misses_the_deadline_fails_cleanly(tight_office):
    execution = execute(tight_office, disturbances=("slow:0.3",))
    assert execution.status is ExecutionStatus.FAILED
    # The planner, asked for what is left from now, explains why nothing fits.
    assert "actuator delivers" in execution.reason and "finds no plan" in execution.reason
    assert "main needs" not in execution.reason, execution.reason   # each move by its leg
    assert re.search(r"allows at most [\d.]+ s between its start and end \(short by",
                     execution.reason), execution.reason
    # Stopped safely: at rest at the end, nowhere near an obstacle.
    assert np.linalg.norm(execution.samples[-1, 3:5]) < 1e-6
    check(tight_office.last_run, execution, complete=False)
    assert not any(v.get("watered") for v in execution.final_state.values())


def test_a_slowed_actuator_with_time_to_spare_replans_and_succeeds(office):
    execution = execute(office, disturbances=("slow:0.6",))
    assert execution.status is ExecutionStatus.SUCCEEDED, execution.reason
    kinds = [(r.what, r.reason) for r in execution.replans]
    assert kinds[0][0] is ReplanKind.TRAJECTORY and "actuator delivers" in kinds[0][1]
    assert any(what is ReplanKind.PLAN and "the planner planned" in reason
               for what, reason in kinds)
    assert execution.rescheduled and {e.plan for e in execution.events} == {0, 1}
    # Never faster than the weakened actuator allows.
    assert np.abs(execution.samples[:, 3:5]).max() <= 2 * 0.6 + 1e-9
    check(office.last_run, execution, complete=True)


def test_the_tight_mission_succeeds_undisturbed(tight_office):
    execution = execute(tight_office)
    assert execution.status is ExecutionStatus.SUCCEEDED, execution.reason
    check(tight_office.last_run, execution, complete=True)


def test_a_closed_door_is_seen_and_driven_around(office, coarse_office):
    execution = execute(office, disturbances=("block:lobby/hallway-south",))
    assert execution.status is ExecutionStatus.SUCCEEDED, execution.reason
    closed = [r for r in execution.replans if "lobby/hallway-south is closed" in r.reason]
    assert [r.what for r in closed] == [ReplanKind.TRAJECTORY, ReplanKind.PLAN]
    check(office.last_run, execution, complete=True)
    door = door_blocker(coarse_office, "lobby", "hallway-south")
    assert not LineString(execution.samples[:, 1:3]).intersects(door)


def test_closed_doors_that_shut_the_robot_in_fail_with_the_doors_named(office):
    execution = execute(office, disturbances=("block:lobby/hallway-south",
                                              "block:lobby/hallway-north"))
    assert execution.status is ExecutionStatus.FAILED
    assert "no chain of safe regions" in execution.reason
    assert "closed: the door lobby/hallway-north, the door lobby/hallway-south" in \
        execution.reason
    check(office.last_run, execution, complete=False)


def test_a_door_that_does_not_exist_is_bad_input(office):
    with pytest.raises(DisturbanceError, match="no door joins office-1 and kitchen"):
        office.execute(0, ("block:office-1/kitchen",))
    with pytest.raises(DisturbanceError, match="no room 'attic'"):
        office.execute(0, ("block:attic/lobby",))


def test_same_seed_same_run_and_another_seed_another(office):
    first = execute(office, seed=7, disturbances=("noise:0.02",))
    again = execute(office, seed=7, disturbances=("noise:0.02",))
    other = execute(office, seed=8, disturbances=("noise:0.02",))
    assert np.array_equal(first.samples, again.samples)
    assert first.events == again.events and first.replans == again.replans
    assert first.to_json() == again.to_json()
    assert not np.array_equal(first.samples[:len(other.samples)],
                              other.samples[:len(first.samples)])
    for execution in (first, other):
        assert execution.status is ExecutionStatus.SUCCEEDED, execution.reason
        check(office.last_run, execution, complete=True)


def test_stepping_pausing_resuming_and_the_history(office):
    start = office.execute(seed=0)
    assert start.time == 0 and start.status is ExecutionStatus.RUNNING
    first = office.step()
    assert [e.id for e in first.events] == ["e0"] and first.time == 0
    assert first.started == (first.events[0].activity,)
    assert first.started[0].startswith("(move robot1 (location plant-")
    second = office.step()
    assert second.time > 0 and {e.id for e in second.events} == {"e1", "e2"}
    assert second.finished and second.started
    moved = office.step(2)
    assert len(moved.events) >= 2 and moved.time > second.time
    office.pause()
    paused = office.run_execution()
    assert paused.status is ExecutionStatus.RUNNING
    done = office.resume()
    assert done.status is ExecutionStatus.SUCCEEDED
    assert [len(s.events) for s in done.steps[:2]] == [1, 2]
    assert sum(len(s.events) for s in done.steps) == len(done.events) == 24
    check(office.last_run, done, complete=True)
    assert office.step().status is ExecutionStatus.SUCCEEDED   # stepping past the end is harmless
    json.dumps(first.to_json()), json.dumps(done.to_json())


def test_abort_stops_safely(office):
    office.execute()
    office.step(3)
    report = office.abort()
    assert report.status is ExecutionStatus.FAILED and report.reason == "aborted by the operator"
    assert np.linalg.norm(report.state.velocity) < 1e-6
    execution = office.last_run.execution
    assert execution.status is ExecutionStatus.FAILED
    check(office.last_run, execution, complete=False)


def test_execution_needs_a_mission_first(tmp_path):
    session = Session()
    with pytest.raises(ExecutionError, match="run a mission"):
        session.execute()
    with pytest.raises(ExecutionError, match="no execution"):
        session.step()


def test_the_mission_stage_runs_and_writes_the_execution(coarse_office_file, tmp_path,
                                                         monkeypatch):
    import engine.execution.record

    drawn = []

    def recording(axes, execution, **options):
        artists = plot_execution(axes, execution, **options)
        drawn.append((execution, artists))
        return artists

    monkeypatch.setattr(engine.execution.record, "plot_execution", recording)
    seen = []
    run = Session(coarse_office_file).mission(WATER_ALL, out=tmp_path, until=Stage.EXECUTION,
                                              on_step=seen.append)
    assert run.execution.succeeded
    assert sum(len(r.events) for r in seen) == 24
    assert (tmp_path / "execution.json").is_file() and (tmp_path / "executed.csv").is_file()
    assert run.to_json()["execution"]["status"] == "succeeded"
    # map.png is drawn again with the executed path on it.
    (execution, artists), = drawn
    assert execution is run.execution and run.files["map.png"].stat().st_size > 10_000
    assert np.array_equal(artists[0].get_xydata(), execution.samples[:, 1:3])


def test_a_conference_room_mission_through_its_narrow_door_succeeds(coarse_office_file,
                                                                    tmp_path):
    run = Session(coarse_office_file).mission(CONFERENCE, out=tmp_path, until=Stage.EXECUTION)
    execution = run.execution
    assert execution.status is ExecutionStatus.SUCCEEDED, execution.reason
    assert execution.final_state["plant-9"]["watered"] is True
    check(run, execution, complete=True)
    # Into the conference room through its door (a 0.1 m grid of free cells lost it), the body
    # clear of every obstacle all the way.
    radius = run.vehicles[0].radius
    obstacles = shapely.union_all(list(run.model.obstacles))
    clearance = shapely.distance(obstacles, shapely.points(execution.samples[:, 1:3]))
    assert clearance.min() >= radius * 0.99
    (room,) = [outline for name, outline in run.model.rooms if name == "conference-room"]
    assert shapely.contains_xy(room, execution.samples[:, 1], execution.samples[:, 2]).any()


# ------------------------------------------------------------------ random plans


def _vehicle():
    return load_vehicles(worlds.vehicles_path())[0]


def _empty_model() -> ExecutiveModel:
    return ExecutiveModel((_vehicle(),), (), "bounding boxes", (), (0.0, 0.0),
                          (-5.0, -5.0, 5.0, 5.0), 0, 0, 0.5)


@st.composite
def random_plans(draw):
    """A consistent random STN as a QSP: constraints drawn around a hidden schedule, some of
    them activities (a controllable one's duration chosen by the executive, a contingent
    one's drawn by the simulation inside its bounds and its end observed when it comes)."""
    n = draw(st.integers(2, 7))
    times = [0.0] + [draw(st.integers(0, 40)) / 4 for _ in range(n - 1)]
    constraints, episodes = [], []
    for j in range(1, n):
        slack = draw(st.integers(0, 8)) / 4
        constraints.append((0, j, max(0.0, times[j] - slack), times[j] + draw(
            st.integers(0, 8)) / 4, False))
    pairs = draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)),
                          max_size=8))
    used_ends = set()
    for a, b in pairs:
        if a == b:
            continue
        gap = times[b] - times[a]
        low = gap - draw(st.integers(0, 6)) / 4
        high = gap + draw(st.integers(0, 6)) / 4 if draw(st.booleans()) else math.inf
        activity = (low >= 0 and math.isfinite(high) and b not in used_ends
                    and a not in used_ends and draw(st.booleans()))
        if activity:
            used_ends.add(b)
        constraints.append((a, b, low, high, activity))
    network = stnlib.STN(n)
    for a, b, low, high, _ in constraints:
        network.add_interval(a, b, low, high)
    assert network.is_consistent()
    earliest, latest = network.windows(0)
    events = tuple(EventWindow(f"e{i}", f"event {i}", float(earliest[i]), float(latest[i]))
                   for i in range(n))
    for k, (a, b, low, high, activity) in enumerate(constraints):
        if activity:
            episodes.append(Episode(f"ep{k}", "wait", (), f"e{a}", f"e{b}", low, high,
                                    draw(st.booleans()), (), (), ast.NO_SPAN, ast.NO_SPAN, "test"))
    planned = tuple(PlannedConstraint(f"e{a}", f"e{b}", low, high, "program", "test", f"c{k}")
                    for k, (a, b, low, high, _) in enumerate(constraints))
    dispatchable = stnlib.minimal_dispatchable(network) if draw(st.booleans()) else None
    end = max(range(n), key=lambda i: times[i])
    return QSP("random", "e0", f"e{end}", events, tuple(episodes), planned, (), (), 0.0,
               dispatchable), bool(episodes)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_plans(), st.integers(0, 3))
def test_random_plans_never_dispatch_outside_windows_or_before_predecessors(plan, seed):
    qsp, has_activities = plan
    executive = Executive(plan_view(qsp, _vehicle()), _empty_model(), {}, {}, seed=seed,
                          settings=Settings(dt=0.25))
    execution = executive.run()
    assert schedule_violations(qsp, execution.events,
                               complete=execution.succeeded) == [], execution.reason
    if not has_activities:
        # Free events only: a dispatchable plan is always carried out.
        assert execution.succeeded, execution.reason


def test_both_dispatchers_carry_out_the_office_plan_alike(office):
    """Past the size limit the plan has no dispatchable network; the incremental dispatcher
    must then give the same run as fast dispatching does on the small plan."""
    fast = execute(office, seed=2)
    office.execute(seed=2)
    view = office._executive.view
    assert view.dispatchable is not None
    office._executive.dispatcher = IncrementalDispatcher(view.stn(), view.start)
    incremental = office.run_execution()
    assert incremental.status is ExecutionStatus.SUCCEEDED, incremental.reason
    assert [e.id for e in incremental.events] == [e.id for e in fast.events]
    # The same instants, up to where the control steps fall (float rounding shifts them).
    assert np.allclose([e.time for e in incremental.events], [e.time for e in fast.events],
                       atol=2 * Settings().dt)
    check(office.last_run, incremental, complete=True)


def test_a_plan_past_the_dispatchable_size_limit_is_dispatched_incrementally():
    from engine.planning.domain import build_domain
    from engine.planning.planner import plan
    from engine.planning.tpn import expand
    from grammar.parse import parse

    calls = " ".join("(wait)" for _ in range(90))
    text = ("(define-control-program wait () (declare (primitive)"
            " (duration (simple :lower-bound 1 :upper-bound 2))))"
            "(define-control-program main () (with-temporal-constraint"
            f" (simple-temporal :upper-bound 400) (sequence {calls})))")
    result = plan(expand(build_domain([parse(text, "long.rmpl")])))
    qsp = result.qsp
    assert len(qsp.events) > 150 and qsp.dispatchable is None
    executive = Executive(plan_view(qsp, _vehicle()), _empty_model(), {}, {}, seed=4,
                          settings=Settings(dt=0.5))
    assert isinstance(executive.dispatcher, IncrementalDispatcher)
    execution = executive.run()
    assert execution.status is ExecutionStatus.SUCCEEDED, execution.reason
    assert schedule_violations(qsp, execution.events, complete=True) == []
    durations = np.diff([e.time for e in execution.events])[::2]
    assert ((durations >= 1 - 1e-9) & (durations <= 2 + 1e-9)).all()


def test_an_execution_draws_its_planned_and_executed_paths(office):
    import matplotlib

    matplotlib.use("Agg", force=True)
    from matplotlib.figure import Figure


    execution = execute(office, disturbances=("push",))
    axes = Figure().add_subplot()
    artists = plot_execution(axes, execution)
    assert len(artists) == len(execution.planned) + 2
    drawn = artists[-2].get_xydata()
    assert np.array_equal(drawn, execution.samples[:, 1:3])
    # The tour's trajectory, then one path per trajectory replan: the push's, and those it
    # leads to (the vehicle now holds inside its standing area, so it may replan again).
    replanned = [r for r in execution.replans if r.what is ReplanKind.TRAJECTORY]
    assert len(replanned) >= 1 and len(execution.planned) == 1 + len(replanned)


def test_schedule_replans_asked_for_twice_mid_move_still_succeed(office):
    office.execute(seed=5)
    office.step()                                   # the first move begins
    for _ in range(2):
        for _ in range(5):
            office._executive.tick()
        report = office._executive.replan("asked for by the test", schedule=True)
        assert [r.what for r in report.replans][-1] is ReplanKind.PLAN
    execution = office.run_execution()
    assert execution.status is ExecutionStatus.SUCCEEDED, execution.reason
    assert len(execution.rescheduled) == 2 and {e.plan for e in execution.events} == {0, 1, 2}
    check(office.last_run, execution, complete=True)
    assert all(execution.final_state[t.name]["watered"] is True
               for t in office.last_run.problem.targets)
